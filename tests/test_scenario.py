"""Scenario loading: defaults, files, overrides, and errors that name the field."""

from pathlib import Path

import pytest

from smartgait.scenario import ScenarioError, load_scenario
from smartgait.station import MakeStation

SCENARIOS = Path(__file__).resolve().parents[1] / "diagrams" / "scenarios"


def test_defaults_are_the_documented_physics():
    scenario = load_scenario()
    assert scenario.plant_config.time_step == 0.001
    assert scenario.plant_config.discrete_contact_approximation == "sap"
    assert scenario.terrain.friction == 0.8


@pytest.mark.parametrize("path", sorted(SCENARIOS.glob("*.yaml")), ids=lambda p: p.name)
def test_every_shipped_scenario_loads(path):
    load_scenario(filename=path)


def test_text_overrides_the_file():
    scenario = load_scenario(
        filename=SCENARIOS / "stand_kick.yaml",
        text="duration: 2.5\ndisturbances: {body_kicks: [{time: 0.5, impulse: 3.0}]}",
    )
    assert scenario.duration == 2.5
    assert scenario.disturbances.body_kicks[0].impulse == 3.0
    assert scenario.initial_pose.kind == "standing"  # from the file, untouched


@pytest.mark.parametrize(
    "text, message",
    [
        ("durration: 2", "scenario: unknown field 'durration'"),
        ("terrain: {trench: {widht: 0.3}}", "terrain.trench: unknown field 'widht'"),
        ("duration: fast", "duration: expected a number, got 'fast'"),
        ("terrain: {boxes: [{size: [1, 1]}]}", r"terrain.boxes\[0\].size = \[1.0, 1.0\]"),
        ("terrain: {trench: {width: -0.25}}", "terrain.trench.width = -0.25: must be > 0"),
        ("initial_pose: {kind: sitting}", "initial_pose.kind = 'sitting'"),
        ("plant_config: {time_step: oops}", "plant_config.time_step: expected a number"),
        (
            "disturbances: {body_kicks: [{duration: 0.0001}]}",
            "duration = 0.0001: must be at least the plant time step",
        ),
        (
            "disturbances: {foot_drags: [{start: 2.0, end: 1.0}]}",
            r"foot_drags\[0\].end = 1.0: must be after start = 2.0",
        ),
        ("terrain: {slope: {angle: 1.6}}", r"terrain.slope.angle = 1.6: must be in \[0, 1.5708\)"),
        ("terrain: {slope: {angle: -0.1}}", r"terrain.slope.angle = -0.1: must be in \[0, "),
        ("terrain: {slope: {angel: 0.2}}", "terrain.slope: unknown field 'angel'"),
        ("terrain: {slope: {origin: [1.0]}}", r"terrain.slope.origin = \[1.0\]: must have 2"),
        (
            "terrain: {slope: {}, trench: {}}",
            "terrain.slope: cannot be combined with terrain.trench",
        ),
    ],
)
def test_bad_values_are_rejected_naming_the_field(text, message):
    with pytest.raises(ScenarioError, match=message):
        load_scenario(text=text)


def test_unknown_leg_is_rejected_by_the_station():
    scenario = load_scenario(text="disturbances: {foot_drags: [{leg: XR}]}")
    with pytest.raises(ScenarioError, match=r"foot_drags\[0\].leg = 'XR': not a leg.*BR, BL"):
        MakeStation(scenario)


def test_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(ScenarioError, match="does not exist"):
        load_scenario(filename=tmp_path / "nope.yaml")
