"""The body's walking height beside known forbidden ground (CrossingHeight): lowered so the
legs stride across it, the same height in the body planner, the scheduler's foothold rule
and the Gait Adaptor."""

import math
import re
import shutil

import numpy as np
import pytest
from pydrake.math import RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from smartgait.adaptor.gait_adaptor import reach_table
from smartgait.control.body_planner import BodyTrajectoryPlanner
from smartgait.gait.crossing_height import LOWERING_DISTANCE, MAX_HEIGHT_RATE, CrossingHeight
from smartgait.gait.foothold_map import LANDING_CLEARANCE, FootholdMap
from smartgait.gait.foothold_planner import WORKSPACE_MARGIN, FootholdPlanner
from smartgait.messages import BodyState
from smartgait.robot.description import RobotDescription, models_directory
from smartgait.robot.parameters import ParameterError, load_robot_parameters
from smartgait.scenario import Terrain, Trench

TRENCH_AT = 1.5  # [m] the test trench's centre, along x


def trench_map(width=0.30, margin=0.05):
    terrain = Terrain(trench=Trench(center=[TRENCH_AT, 0.0], width=width, known=True))
    return FootholdMap.from_terrain(terrain, margin)


def test_the_map_gives_the_distance_to_forbidden_ground():
    footholds = trench_map()  # forbidden: x in (1.30, 1.70), |y| < 10 m
    assert footholds.distance(1.0, 0.3) == pytest.approx(0.30)
    assert footholds.distance(2.0, -4.0) == pytest.approx(0.30)
    assert footholds.distance(1.5, 0.0) == 0.0
    assert footholds.distance(1.5, 13.0) == pytest.approx(3.0)  # beyond the platforms' ends
    assert FootholdMap().distance(0.0, 0.0) == math.inf
    assert footholds.distance(math.nan, 0.0) == math.inf


def test_the_body_is_lowered_beside_forbidden_ground_and_nominal_elsewhere(robot):
    standing = robot.params.standing
    assert standing.crossing_height < standing.body_height
    crossing = CrossingHeight(robot, trench_map())
    edge = TRENCH_AT - 0.20  # the strip's near edge
    assert crossing.height(edge - crossing.far - 0.01, 0.0) == standing.body_height
    assert crossing.height(edge - crossing.near, 0.0) == pytest.approx(standing.crossing_height)
    assert crossing.height(TRENCH_AT, 0.0) == standing.crossing_height
    # In between, a linear blend over LOWERING_DISTANCE, the same on the far side.
    assert crossing.far - crossing.near == pytest.approx(LOWERING_DISTANCE)
    middle = edge - 0.5 * (crossing.near + crossing.far)
    blend = 0.5 * (standing.body_height + standing.crossing_height)
    assert crossing.height(middle, 0.0) == pytest.approx(blend)
    assert crossing.height(2 * TRENCH_AT - middle, 0.0) == pytest.approx(blend)
    heights = [crossing.height(x, 0.0) for x in np.linspace(-1.0, TRENCH_AT, 200)]
    assert all(
        b <= a for a, b in zip(heights, heights[1:], strict=False)
    )  # lowering all the way in
    # No map, or a position that is not finite: the nominal height.
    assert not CrossingHeight(robot)
    assert CrossingHeight(robot).height(TRENCH_AT, 0.0) == standing.body_height
    assert crossing.height(math.nan, 0.0) == standing.body_height


def test_the_crossing_height_lets_a_stride_span_a_030_m_trench_and_its_margins(robot):
    """The reason for the crouch, in the legs' kinematics: at the nominal height no leg's
    foot reaches across the 0.40 m strip of a 0.30 m trench with its margins (1 cm inside
    the workspace, the foothold rule's margin); at the crossing height every leg's does,
    with 5 cm to spare."""
    standing = robot.params.standing

    def span(leg, height):
        kin = robot.legs[leg]
        hx, hy, hz = robot.hip_positions[leg]
        fx, fy = standing.footprint[leg]
        z = robot.params.foot_radius - height - hz
        xs = [
            x
            for x in np.arange(-0.5, 0.5, 0.002)
            if kin.in_workspace((fx + x - hx, fy - hy, z), WORKSPACE_MARGIN)
        ]
        return max(xs) - min(xs)

    strip = 0.30 + 2 * 0.05
    for leg in robot.leg_names:
        assert span(leg, standing.body_height) < strip - 0.05, leg
        assert span(leg, standing.crossing_height) > strip + 0.05, leg
    # The adaptor's reach polygons at the crossing height are the longer ones.
    lowered = reach_table(robot, body_height=standing.crossing_height)
    assert (lowered >= reach_table(robot) - 1e-9).all()
    assert lowered.max() > reach_table(robot).max() + 0.05


def test_the_foothold_rule_plans_with_the_reach_at_the_crossing_height(robot):
    """A front foot whose nominal foothold lies 0.13 m before the far edge of a 0.40 m
    strip: the foothold rule lands it 2 cm past that edge, in the leg's workspace at the
    crossing height (where the body planner has the body there) and beyond it at the
    nominal height."""
    footholds = trench_map()  # forbidden: x in (1.30, 1.70)
    fx, _ = robot.params.standing.footprint["FL"]
    crossing = robot.params.standing.crossing_height
    position = np.array([1.70 - 0.13 - fx, 0.0, crossing])
    planner = FootholdPlanner(robot, footholds, short_steps=True)
    assert planner.crossing.height(*position[:2]) == crossing
    foothold, _, allowed = planner.plan("FL", position, 0.0, np.zeros(3), np.zeros(3), 0.0, 0.3)
    assert allowed and foothold[0] == pytest.approx(1.70 + LANDING_CLEARANCE)
    hx, hy, hz = robot.hip_positions["FL"]
    local = (foothold[0] - position[0] - hx, foothold[1] - position[1] - hy)
    kin = robot.legs["FL"]
    at = robot.params.foot_radius - hz
    assert kin.in_workspace((*local, at - crossing), WORKSPACE_MARGIN)
    assert not kin.in_workspace((*local, at - robot.params.standing.body_height), 0.0)
    # With the body planner's target still at the nominal height and the touch-down now,
    # the body will not be down by then: no exit is in reach.
    nominal = robot.params.standing.body_height
    assert not planner.plan("FL", position, 0.0, np.zeros(3), np.zeros(3), 0.0, 0.3, nominal)[2]
    assert planner.plan("FL", position, 0.0, np.zeros(3), np.zeros(3), 0.0, 0.3, crossing)[2]


def test_the_planned_height_follows_the_body_planners_target_at_its_rate(robot):
    crossing = CrossingHeight(robot, trench_map())
    standing = robot.params.standing
    # Beside the trench from a target still at the nominal height: down at the rate.
    down = crossing.planned(1.0, 0.0, standing.body_height, 0.2)
    assert down == pytest.approx(standing.body_height - MAX_HEIGHT_RATE * 0.2)
    assert crossing.planned(1.0, 0.0, standing.body_height, 5.0) == standing.crossing_height
    assert crossing.planned(-5.0, 0.0, standing.crossing_height, 0.1) == pytest.approx(
        standing.crossing_height + MAX_HEIGHT_RATE * 0.1
    )
    # No target yet (None, not finite, or the planner's state before its first update):
    # the height there.
    for now in (None, math.nan, 0.0):
        assert crossing.planned(1.0, 0.0, now, 0.2) == standing.crossing_height
    assert crossing.share_of(standing.crossing_height) == 1.0
    assert crossing.share_of(standing.body_height) == 0.0
    assert crossing.share_of(0.1) == 1.0 and crossing.share_of(math.nan) == 0.0
    assert CrossingHeight(robot).share_of(standing.crossing_height) == 0.0


def run_planner(robot, footholds, command, duration, start_x=0.0):
    dt = 0.002
    builder = DiagramBuilder()
    planner = builder.AddSystem(
        BodyTrajectoryPlanner(
            robot.params.standing.body_height, 0.1, dt, CrossingHeight(robot, footholds)
        )
    )
    body = BodyState(np.array([start_x, 0.0, 0.33]), RotationMatrix(), np.zeros(3), np.zeros(3))
    for name, value in (("command", command), ("body_state", body.to_vector())):
        source = builder.AddSystem(ConstantVectorSource(np.asarray(value, float)))
        builder.Connect(source.get_output_port(), planner.GetInputPort(name))
    log = LogVectorOutput(planner.GetOutputPort("body_reference"), builder, dt)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(duration)
    return log.FindLog(simulator.get_context()).data().T


def test_the_body_planner_lowers_the_body_target_at_most_max_height_rate(robot):
    """A walk that starts right beside forbidden ground (the body standing at the nominal
    height where the crossing height applies): the height target goes down at
    MAX_HEIGHT_RATE, not in one step, and then stays at the crossing height."""
    standing = robot.params.standing
    # The body held at x = 1.0 (the estimate does not move here; the target stays
    # within 0.1 m of it), 0.2 m from the strip: the crossing height applies.
    # (The first sample is the state before the first update.)
    heights = run_planner(robot, trench_map(), [0.0, 0.0, 0.0], 1.0, start_x=1.0)[1:, 2]
    assert heights[0] == pytest.approx(standing.body_height, abs=MAX_HEIGHT_RATE * 0.002 + 1e-12)
    assert np.max(np.abs(np.diff(heights))) <= MAX_HEIGHT_RATE * 0.002 + 1e-12
    drop = standing.body_height - standing.crossing_height
    settled = int(np.ceil(drop / (MAX_HEIGHT_RATE * 0.002))) + 2
    assert np.allclose(heights[settled:], standing.crossing_height)
    # Without forbidden ground: the nominal height throughout.
    flat = run_planner(robot, FootholdMap(), [0.3, 0.0, 0.0], 0.5)[1:, 2]
    assert np.all(flat == standing.body_height)
    # The target's vertical velocity is its rate of change.
    reference = run_planner(robot, trench_map(), [0.0, 0.0, 0.0], 0.3, start_x=1.0)[1:]
    assert np.allclose(reference[1:, 8], np.diff(reference[:, 2]) / 0.002)
    assert reference[5, 8] == pytest.approx(-MAX_HEIGHT_RATE)


def test_the_body_planner_refuses_a_height_the_crossing_height_disagrees_with(robot):
    with pytest.raises(ValueError, match="body_height = 0.3 m.*0.33 m"):
        BodyTrajectoryPlanner(0.3, 0.1, 0.002, CrossingHeight(robot, trench_map()))


def test_a_crossing_height_above_the_standing_height_is_a_clear_error(tmp_path):
    source = (models_directory() / "littlestrong" / "robot.yaml").read_text()
    assert "crossing_height: 0.26" in source
    variants = {
        "bad": source.replace("crossing_height: 0.26", "crossing_height: 0.40"),
        "missing": source.replace("crossing_height: 0.26", ""),
        "no_height": source.replace("    body_height: 0.33\n", ""),
        "no_clearance": re.sub(r"\n( *)clearance: [^\n]*", "", source, count=1),
    }
    assert variants["no_height"] != source and variants["no_clearance"] != source
    for name, text in variants.items():
        (tmp_path / name).mkdir()
        (tmp_path / name / "robot.yaml").write_text(text)
    with pytest.raises(ParameterError, match="crossing_height = 0.4.*body_height = 0.33"):
        load_robot_parameters(tmp_path / "bad")
    with pytest.raises(ParameterError, match="poses.standing: missing field 'body_height'"):
        load_robot_parameters(tmp_path / "no_height")
    with pytest.raises(ParameterError, match="poses.hanging: missing field 'clearance'"):
        load_robot_parameters(tmp_path / "no_clearance")
    params = load_robot_parameters(tmp_path / "missing")
    assert params.standing.crossing_height == params.standing.body_height  # never lowered
    # A height the legs cannot stand at is named where the height is first used.
    low = tmp_path / "low"
    shutil.copytree(models_directory() / "littlestrong", low)
    (low / "robot.yaml").write_text(
        source.replace("crossing_height: 0.26", "crossing_height: 0.08")
    )
    with pytest.raises(
        ValueError, match="crossing_height = 0.08 m: the nominal footholds of .*ML.* out of reach"
    ):
        CrossingHeight(RobotDescription.load(str(low)), trench_map())
