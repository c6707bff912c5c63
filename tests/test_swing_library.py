"""The stored swing library: regenerated cells match, stale libraries are refused,
lookups interpolate and mirror, and a Dask cluster builds the same cells."""

import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

from smartgait.robot.description import RobotDescription
from smartgait.robot.model_generator import main as generate_model
from smartgait.swing.library import (
    LibraryGrid,
    LibrarySettings,
    StaleLibraryError,
    SwingLibrary,
    cell_tasks,
    save_library,
    solve_cell,
)

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "diagrams"))
from build_swing_library import build  # noqa: E402

ROBOT = "package://smartgait_models/littlestrong"
TINY = LibraryGrid(vx=(0.2, 0.3), vy=(-0.1, 0.1), swing_time=(0.3, 0.35), duty=(0.5, 0.6))


@pytest.fixture(scope="module")
def library(robot):
    return SwingLibrary.load(robot)


def test_stored_library_regenerates(library, robot):
    settings = LibrarySettings(
        **{k: v for k, v in library.metadata["settings"].items() if k != "weights"}
    )
    tasks = cell_tasks(ROBOT, robot, library.grid, settings)
    # A few converged cells spread over the grid and the solved legs.
    converged = [
        t for t in tasks if library.success[(library.metadata["solved_legs"].index(t[1]), *t[2])]
    ]
    picks = [converged[i] for i in np.linspace(0, len(converged) - 1, 4).astype(int)]
    for task in picks:
        result = solve_cell(task)
        key = (library.metadata["solved_legs"].index(task[1]), *task[2])
        assert result["success"]
        assert result["cost"] == pytest.approx(library.cost[key], rel=1e-4, abs=1e-6)
        np.testing.assert_allclose(result["nodes"], library.nodes[key], atol=2e-4)


def test_library_covers_the_walking_gaits(library):
    nodes, why = library.lookup("BR", 0.3, 0.0, 0.315, 0.55)
    assert nodes is not None, why


def test_lookup_interpolates_continuously_and_mirrors(library):
    a, _ = library.lookup("FR", 0.3, 0.05, 0.3, 0.55)
    b, _ = library.lookup("FR", 0.3 + 1e-6, 0.05, 0.3, 0.55)
    np.testing.assert_allclose(a, b, atol=1e-4)
    left, _ = library.lookup("FL", 0.3, -0.05, 0.3, 0.55)
    np.testing.assert_allclose(left, a * np.array([1, -1, 1]), atol=1e-12)
    none, why = library.lookup("BR", 1.5, 0.0, 0.3, 0.55)
    assert none is None and "vx = 1.500 outside the library's [-1.0, 1.0]" in why


@pytest.fixture(scope="module")
def other_robot(tmp_path_factory):
    """LittleStrong with a heavier shank: same legs, other parameters."""
    root = tmp_path_factory.mktemp("models")
    shutil.copy(ROOT / "models" / "package.xml", root / "package.xml")
    directory = root / "littlestrong"
    shutil.copytree(
        ROOT / "models" / "littlestrong", directory, ignore=shutil.ignore_patterns("*.npz")
    )
    text = (directory / "robot.yaml").read_text()
    (directory / "robot.yaml").write_text(
        text.replace("shank: {length: 0.18, mass: 0.3", "shank: {length: 0.18, mass: 0.45")
    )
    assert generate_model([str(directory)]) == 0
    return str(directory)


def test_a_library_for_other_parameters_is_refused(other_robot, robot, tmp_path):
    data = build(other_robot, TINY, LibrarySettings(), legs=["BR"], workers=1, show_progress=False)
    path = save_library(tmp_path / "other.npz", data)
    with pytest.raises(StaleLibraryError, match="built for another model of leg BR"):
        SwingLibrary.load(robot, path)
    # ...and the stored one is refused for the changed robot.
    with pytest.raises(StaleLibraryError, match="rebuild it with"):
        SwingLibrary.load(RobotDescription.load(other_robot), SwingLibrary.default_path(robot))
    with pytest.raises(FileNotFoundError, match="build it with"):
        SwingLibrary.load(robot, tmp_path / "missing.npz")


def test_dask_cluster_builds_the_same_cells(robot):
    distributed = pytest.importorskip("distributed")
    grid = LibraryGrid(vx=(0.2, 0.3), vy=(-0.1, 0.1), swing_time=(0.3, 0.35), duty=(0.5, 0.6))
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        remote = build(
            ROBOT,
            grid,
            LibrarySettings(),
            legs=["MR"],
            dask_scheduler=cluster.scheduler_address,
            show_progress=False,
        )
    assert "Dask cluster" in remote["metadata"]["executor"]
    local = build(ROBOT, grid, LibrarySettings(), legs=["MR"], workers=1, show_progress=False)
    np.testing.assert_array_equal(remote["success"], local["success"])
    np.testing.assert_allclose(remote["cost"], local["cost"], rtol=1e-9)
