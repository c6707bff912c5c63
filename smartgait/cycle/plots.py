"""Figures of module B: cost maps over (T, duty) per speed (Fig. 7) and the optimum with
its 1% adjustment region against speed (Fig. 8)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import LogNorm  # noqa: E402

from smartgait.visualization.gait_plot import save_figure  # noqa: E402


def plot_cost_maps(table: dict, path: Path, key: str = "speeds") -> Path:
    """One map per speed of ``key`` (``speeds``: forward, ``lateral``: sideways)."""
    grid = table["metadata"]["grid"]
    periods, duties = np.asarray(grid["periods"]), np.asarray(grid["duties"])
    rows = table[key]
    columns = 5
    fig, axes = plt.subplots(
        int(np.ceil(len(rows) / columns)),
        columns,
        figsize=(3.2 * columns, 3.0 * np.ceil(len(rows) / columns)),
        squeeze=False,
    )
    finite = [c for r in rows for line in r["costs"] for c in line if c is not None]
    norm = LogNorm(vmin=min(finite), vmax=max(finite)) if finite else None
    for ax, row in zip(axes.flat, rows, strict=False):
        costs = np.array([[np.nan if c is None else c for c in line] for line in row["costs"]])
        ax.set_facecolor((0.85, 0.85, 0.85))  # grey: infeasible (stroke, library, balance)
        mesh = ax.pcolormesh(
            duties,
            periods,
            np.ma.masked_invalid(costs),
            norm=norm,
            cmap="viridis",
            shading="nearest",
        )
        if "optimum" in row:
            o = row["optimum"]
            ax.plot(o["duty"], o["period"], "r*", markersize=10)
        ax.set_title(f"{row['speed']:.1f} m/s" + (" sideways" if key == "lateral" else ""))
        ax.set_xlabel("duty")
        ax.set_ylabel("period [s]")
    for ax in list(axes.flat)[len(rows) :]:
        ax.axis("off")
    fig.subplots_adjust(hspace=0.45, wspace=0.35)
    if finite:
        fig.colorbar(
            mesh, ax=axes, shrink=0.8, label="cost rate J_st / T (log scale; grey: infeasible)"
        )
    return save_figure(fig, path, dpi=100)


def plot_optimum_vs_speed(table: dict, path: Path) -> Path:
    rows = [r for r in table["speeds"] if "optimum" in r]
    speed = np.array([r["speed"] for r in rows])
    fig, (ax_t, ax_d) = plt.subplots(1, 2, figsize=(10, 4))
    for ax, key, label in ((ax_t, "period", "period [s]"), (ax_d, "duty", "duty")):
        value = np.array([r["optimum"][key] for r in rows])
        low = np.array([r["optimum"]["region"][key][0] for r in rows])
        high = np.array([r["optimum"]["region"][key][1] for r in rows])
        ax.fill_between(speed, low, high, alpha=0.3, label="within 1% of the optimum")
        ax.plot(speed, value, "o-", label="optimum")
        ax.set_xlabel("speed [m/s]")
        ax.set_ylabel(label)
        ax.legend()
    fig.suptitle("Optimal period and duty against speed (tripod)")
    fig.tight_layout()
    return save_figure(fig, path, dpi=100)
