"""Gait diagrams in the style of the paper's Fig. 6: legs against time, stance coloured
by tripod group, swing left white."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from smartgait.robot.description import RobotDescription  # noqa: E402


def stance_intervals(times: np.ndarray, swinging: np.ndarray) -> list[tuple[float, float]]:
    """(start, duration) of each stretch where ``swinging`` is False."""
    intervals, start = [], None
    for t, swing in zip(times, swinging, strict=True):
        if not swing and start is None:
            start = t
        elif swing and start is not None:
            intervals.append((start, t - start))
            start = None
    if start is not None:
        intervals.append((start, times[-1] - start))
    return intervals


def plot_gait(
    robot: RobotDescription,
    times: np.ndarray,
    swing_mask: np.ndarray,
    path: str | Path,
    *,
    title: str = "Gait diagram",
    start: float | None = None,
    end: float | None = None,
) -> Path:
    """Writes the gait diagram of ``swing_mask`` (samples x legs) to ``path`` (PNG)."""
    keep = np.ones(len(times), bool)
    if start is not None:
        keep &= times >= start
    if end is not None:
        keep &= times <= end
    times, swing_mask = times[keep], swing_mask[keep]
    fig, ax = plt.subplots(figsize=(10, 0.45 * len(robot.leg_names) + 1.2))
    for row, leg in enumerate(robot.leg_names):
        color = robot.params.tripod_colors.get(robot.params.tripod_of(leg), [0.5, 0.5, 0.5, 1])
        bars = stance_intervals(times, swing_mask[:, row])
        ax.broken_barh(bars, (row - 0.4, 0.8), facecolors=color[:3], edgecolor="none")
    ax.set_yticks(range(len(robot.leg_names)), robot.leg_names)
    ax.set_ylim(-0.6, len(robot.leg_names) - 0.4)
    ax.invert_yaxis()
    if len(times):
        ax.set_xlim(times[0], times[-1])
    ax.set_xlabel("time [s]")
    ax.set_title(f"{title} (coloured: stance by tripod group; white: swing)")
    fig.tight_layout()
    return save_figure(fig, path)


def save_figure(fig, path: str | Path, dpi: int = 110) -> Path:
    """Writes a matplotlib figure (making its folder) and closes it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
