"""diagrams/stand.py as a user runs it: replay and metrics files, and the replay opened
in headless Chromium."""

import io
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from smartgait.testing.browser import find_chromium, render_page

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def stand_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("stand")
    result = subprocess.run(
        [
            sys.executable,
            str(ROOT / "diagrams" / "stand.py"),
            "--scenario-text",
            "initial_pose: {kind: hanging}\nduration: 2.5",
            "--replay",
            str(out / "stand.html"),
            "--metrics",
            str(out / "stand.json"),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    return out, result.stdout


def test_stand_script_writes_metrics_with_the_documented_keys(stand_run):
    out, stdout = stand_run
    metrics = json.loads((out / "stand.json").read_text())
    for key in (
        "sim_time_s",
        "wall_time_s",
        "realtime_factor",
        "fell",
        "mean_velocity_mps",
        "command",
        "energy",
        "gait_events",
        "body_height",
        "slip",
        "standup",
    ):
        assert key in metrics, key
    assert "mean_sq_torque" in metrics["energy"]
    assert "mean_abs_torque_swing" in metrics["energy"]
    assert metrics["sim_time_s"] == pytest.approx(2.5)
    assert metrics["fell"] is False
    assert "stood up" in stdout


def test_bad_scenario_exits_with_a_message():
    result = subprocess.run(
        [
            sys.executable,
            str(ROOT / "diagrams" / "stand.py"),
            "--scenario-text",
            "terrain: {trench: {width: -1}}",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2
    assert "terrain.trench.width = -1" in result.stderr


@pytest.mark.skipif(find_chromium() is None, reason="no Chromium on this machine")
def test_replay_renders_in_a_browser(stand_run, tmp_path):
    from matplotlib import image

    out, _ = stand_run
    report = render_page(out / "stand.html")
    (tmp_path / "replay.png").write_bytes(report.screenshot_png)
    assert report.errors == [], report.errors
    pixels = image.imread(io.BytesIO(report.screenshot_png), format="png")[..., :3]
    assert pixels.std() > 0.05, "blank screenshot"
    r, g, b = pixels[..., 0], pixels[..., 1], pixels[..., 2]
    # The legs are drawn in their tripod colours (orange and blue): the robot rendered.
    orange = np.count_nonzero((r > 0.5) & (g < 0.5) & (b < 0.3) & (r - b > 0.35))
    blue = np.count_nonzero((b > 0.45) & (r < 0.25) & (b - r > 0.3))
    assert orange > 100 and blue > 100, (orange, blue)


def test_walk_script_writes_metrics_and_gait_plot(tmp_path):
    from matplotlib import image

    result = subprocess.run(
        [
            sys.executable,
            str(ROOT / "diagrams" / "walk.py"),
            "--scenario",
            str(ROOT / "diagrams" / "scenarios" / "walk_turn.yaml"),
            "--scenario-text",
            "duration: 3.0",
            "--metrics",
            str(tmp_path / "walk.json"),
            "--gait-plot",
            str(tmp_path / "gait.png"),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    metrics = json.loads((tmp_path / "walk.json").read_text())
    for key in ("walk", "wbc", "estimator", "joints", "gait_events"):
        assert key in metrics, key
    assert len(metrics["gait_events"]["BR"]["lift_off_s"]) >= 2
    assert metrics["energy"]["mean_abs_torque_swing"] > 0
    picture = image.imread(str(tmp_path / "gait.png"))
    assert picture.shape[0] > 200 and picture.std() > 0.1
