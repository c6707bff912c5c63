"""The controller's terrain knowledge: the foothold map, and the scheduler planning around it."""

import numpy as np
import pytest
from pydrake.math import RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from smartgait.adaptor import leg_lift
from smartgait.gait.foothold_map import (
    EDGE_CLEARANCE,
    EXIT_CLEARANCES,
    LANDING_CLEARANCE,
    FootholdMap,
    ForbiddenStrip,
)
from smartgait.gait.foothold_planner import FootholdPlanner
from smartgait.gait.scheduler import PRECISE_LANDING_DISTANCE, GaitScheduler
from smartgait.messages import BodyState, rhythm_vector_view
from smartgait.scenario import ScenarioError, Terrain, Trench, load_scenario


def trench_map(known=True, margin=0.05, heading=0.0):
    terrain = Terrain(trench=Trench(center=[1.0, 0.0], width=0.25, heading=heading, known=known))
    return FootholdMap.from_terrain(terrain, margin)


def test_a_known_trench_forbids_its_gap_and_the_margins():
    footholds = trench_map()
    # The gap is 0.25 m, widened by 0.05 m each side: x in (0.825, 1.175) is forbidden.
    for x, allowed in ((0.80, True), (0.83, False), (1.0, False), (1.17, False), (1.18, True)):
        assert footholds.allowed(x, 0.3) is allowed, x
    assert footholds.allowed(1.0, 11.0)  # beyond the platforms' length (extent 20 m)
    assert not trench_map(known=False)  # only the simulated robot knows it: an empty map
    assert trench_map(known=False).allowed(1.0, 0.0)


def test_the_batch_test_agrees_with_the_scalar_one():
    footholds = trench_map(heading=0.7)
    points = np.random.default_rng(3).uniform([0.0, -1.0], [2.0, 1.0], size=(500, 2))
    batch = footholds.allowed_xy(points)
    assert batch.shape == (500,)
    assert list(batch) == [footholds.allowed(x, y) for x, y in points]
    assert 50 < np.sum(~batch) < 450  # the sample covers both sides of the question
    assert FootholdMap().allowed_xy(points.reshape(50, 10, 2)).all()


def test_a_forbidden_point_exits_straight_across_the_nearer_edge_first():
    footholds = trench_map()
    for clearance in EXIT_CLEARANCES:
        exits = footholds.nearest_allowed(0.9, 0.2, clearance)
        assert exits[0] == pytest.approx((0.825 - clearance, 0.2))
        assert exits[1] == pytest.approx((1.175 + clearance, 0.2))
        assert all(footholds.allowed(*p) for p in exits)
    assert footholds.nearest_allowed(0.5, 0.2) == [(0.5, 0.2)]


def test_the_adaptors_exit_clearances_are_the_schedulers():
    # leg_lift stays free of the rest of the package: its copy must agree.
    assert leg_lift.EXIT_CLEARANCES == EXIT_CLEARANCES
    assert EXIT_CLEARANCES[0] > EXIT_CLEARANCES[-1] == EDGE_CLEARANCE > 0


@pytest.mark.parametrize(
    "text, field",
    [
        ("gait: {foothold_margin: -0.01}", "gait.foothold_margin"),
        ("gait: {foothold_margin: .nan}", "gait.foothold_margin"),
        ("gait: {foothold_margin: 0.5}", "gait.foothold_margin"),
    ],
)
def test_bad_margins_are_clear_errors(text, field):
    with pytest.raises(ScenarioError, match=field):
        load_scenario(None, text=text)


def test_bad_strips_are_clear_errors():
    with pytest.raises(ValueError, match="half_width"):
        ForbiddenStrip(center=(0.0, 0.0), heading=0.0, half_width=-1.0, half_length=1.0)
    with pytest.raises(ValueError, match="center"):
        ForbiddenStrip(center=(0.0, np.nan), heading=0.0, half_width=1.0, half_length=1.0)


def standing_body():
    return BodyState(np.array([0, 0, 0.33]), RotationMatrix(), np.zeros(3), np.zeros(3))


def widest(clear, narrow: float, wide: float, steps: int) -> float:
    """By bisection on [narrow, wide], ``clear(width)`` true at narrow and false at wide:
    the least width found where it is false."""
    for _ in range(steps):
        width = 0.5 * (narrow + wide)
        narrow, wide = (width, wide) if clear(width) else (narrow, width)
    return wide


def test_a_forbidden_foothold_moves_across_the_strip_2_cm_past_its_edge_where_in_reach(robot):
    free = GaitScheduler(robot, robot.params.gaits["tripod"], 0.002)
    command = np.array([0.3, 0.0, 0.0])
    nominal, _, allowed = free.plan_foothold("FL", standing_body(), command, 0.15, 0.2)
    assert allowed
    # A narrow strip across the nominal foothold: the foot lands just before or after it.
    strip = ForbiddenStrip(center=tuple(nominal[:2]), heading=0.0, half_width=0.03, half_length=1)
    mapped = GaitScheduler(robot, robot.params.gaits["tripod"], 0.002, FootholdMap((strip,)))
    moved, _, allowed = mapped.plan_foothold("FL", standing_body(), command, 0.15, 0.2)
    assert allowed and not strip.contains(*moved[:2])
    assert abs(moved[0] - nominal[0]) == pytest.approx(0.03 + LANDING_CLEARANCE)
    assert moved[1] == pytest.approx(nominal[1]) and moved[2] == nominal[2]
    # Where the landing clearance is out of reach on both sides, the foot lands as far
    # past an edge as it reaches, of EXIT_CLEARANCES: on the edge only where no other is
    # in reach. The strip's width, found by bisection: the widest the leg gets across
    # with the landing clearance.

    def clear(width):
        trial = ForbiddenStrip(center=strip.center, heading=0.0, half_width=width, half_length=1)
        planner = GaitScheduler(robot, robot.params.gaits["tripod"], 0.002, FootholdMap((trial,)))
        moved, _, allowed = planner.plan_foothold("FL", standing_body(), command, 0.15, 0.2)
        return allowed and abs(abs(moved[0] - nominal[0]) - width - LANDING_CLEARANCE) < 1e-9

    wide = widest(clear, 0.03, 0.3, 30)
    for clearance in EXIT_CLEARANCES[1:]:
        # Half a millimetre short of the reach at this clearance, beyond it at the last.
        half_width = wide + LANDING_CLEARANCE - clearance - 5e-4
        edge = ForbiddenStrip(
            center=strip.center, heading=0.0, half_width=half_width, half_length=1
        )
        planner = GaitScheduler(robot, robot.params.gaits["tripod"], 0.002, FootholdMap((edge,)))
        moved, _, allowed = planner.plan_foothold("FL", standing_body(), command, 0.15, 0.2)
        assert allowed and abs(moved[0] - nominal[0]) == pytest.approx(half_width + clearance)
    assert clearance == EDGE_CLEARANCE
    # A strip wider than the leg's reach: there is no allowed foothold.
    wide = ForbiddenStrip(center=tuple(nominal[:2]), heading=0.0, half_width=0.5, half_length=1)
    blocked = GaitScheduler(robot, robot.params.gaits["tripod"], 0.002, FootholdMap((wide,)))
    assert not blocked.plan_foothold("FL", standing_body(), command, 0.15, 0.2)[2]


def test_a_short_step_at_a_clearance_comes_before_a_smaller_clearance(robot):
    """FootholdPlanner with short steps (the adaptive gait's): every share of the stance
    at one clearance before the next. A strip just too wide for a 2 cm exit over the
    whole stance, where a 1.5 cm exit holds the whole stance: with short steps the foot
    lands 2 cm past (for part of the stance), without them 1.5 cm past."""
    position, velocity = np.array([0.0, 0.0, 0.33]), np.zeros(3)
    command = np.array([0.3, 0.0, 0.0])
    free = FootholdPlanner(robot)
    nominal, _, _ = free.plan("FL", position, 0.0, velocity, command, 0.15, 0.2)

    def landed(planner_of, half_width):
        strip = ForbiddenStrip(
            center=tuple(nominal[:2]), heading=0.0, half_width=half_width, half_length=1
        )
        moved, _, allowed = planner_of(FootholdMap((strip,))).plan(
            "FL", position, 0.0, velocity, command, 0.15, 0.2
        )
        return abs(moved[0] - nominal[0]) - half_width if allowed else np.nan

    def widest_clear(planner_of):
        return widest(
            lambda width: abs(landed(planner_of, width) - LANDING_CLEARANCE) < 1e-9, 0.0, 0.3, 40
        )

    def whole(footholds):
        return FootholdPlanner(robot, footholds)

    def short(footholds):
        return FootholdPlanner(robot, footholds, short_steps=True)

    w_whole = widest_clear(whole)
    assert widest_clear(short) > w_whole + 0.002
    assert landed(whole, w_whole + 0.001) == pytest.approx(EXIT_CLEARANCES[1])
    assert landed(short, w_whole + 0.001) == pytest.approx(LANDING_CLEARANCE)


def tripod_on_a_standing_robot(robot, dt: float, foothold_map: FootholdMap):
    """(builder, scheduler): the tripod's scheduler with ``foothold_map``, fed a standing
    robot, a zero command and T = 0.7 s, duty 0.55, in a builder not yet built."""
    builder = DiagramBuilder()
    scheduler = builder.AddSystem(
        GaitScheduler(robot, robot.params.gaits["tripod"], dt, foothold_map)
    )
    for name, value in (
        ("command", np.zeros(3)),
        ("body_state", standing_body().to_vector()),
        ("joint_position", robot.standing_joint_positions()),
        ("lift_request", np.zeros(6)),
        ("swing_time", np.zeros(6)),
        ("period_duty", np.array([0.7, 0.55])),
    ):
        source = builder.AddSystem(ConstantVectorSource(value))
        builder.Connect(source.get_output_port(), scheduler.GetInputPort(name))
    return builder, scheduler


def test_a_leg_with_no_allowed_foothold_in_reach_does_not_lift(robot):
    """The tripod on a standing robot, with the front-left foot's ground forbidden all
    around: that leg never lifts (each refusal counted), the others step as usual."""
    dt = 0.002
    fx, fy = robot.params.standing.footprint["FL"]
    # From 0.335 m behind the foot to 0.325 m ahead along x: out of its reach even at the
    # crossing height the body planner lowers to beside it; 5 cm either side of y 0.15,
    # clear of the middle leg's foot (y 0.22).
    strip = ForbiddenStrip(
        center=(fx - 0.005, 0.15), heading=0.0, half_width=0.33, half_length=0.05
    )
    assert FootholdMap((strip,)).allowed_xy(
        np.array([robot.params.standing.footprint[leg] for leg in robot.leg_names])
    ).tolist() == [leg != "FL" for leg in robot.leg_names]
    builder, scheduler = tripod_on_a_standing_robot(robot, dt, FootholdMap((strip,)))
    log = LogVectorOutput(scheduler.GetOutputPort("rhythm_vector"), builder, dt)
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(2.0)
    data = log.FindLog(simulator.get_context()).data().T
    view = rhythm_vector_view(robot.leg_names)
    fields = view.get_fields()
    swinging = {leg: data[:, fields.index(f"swinging_{leg}")] > 0.5 for leg in robot.leg_names}
    assert not swinging["FL"].any()
    assert all(swinging[leg].any() for leg in robot.leg_names if leg != "FL")
    final = view(data[-1])
    assert final.blocked_lifts >= 2  # FL's turn came at least twice in 2 s (T = 0.7 s)


def test_a_swing_landing_beside_forbidden_ground_is_a_precise_landing(robot):
    """The tripod on a standing robot with small strips ahead of the front feet's ground,
    1 cm nearer than PRECISE_LANDING_DISTANCE to the front-left foothold and 1 cm further
    from the front-right one: the front-left leg's swings are marked ``precise_landing``
    at lift-off, the others' are not; with no map, none is."""
    dt = 0.002
    strips = []
    for leg, gap in (
        ("FL", PRECISE_LANDING_DISTANCE - 0.01),
        ("FR", PRECISE_LANDING_DISTANCE + 0.01),
    ):
        fx, fy = robot.params.standing.footprint[leg]
        strips.append(
            ForbiddenStrip(
                center=(fx + gap + 0.02, fy), heading=0.0, half_width=0.02, half_length=0.02
            )
        )
    for foothold_map, precise_legs in (
        (FootholdMap(tuple(strips)), {"FL"}),
        (FootholdMap(), set()),
    ):
        builder, scheduler = tripod_on_a_standing_robot(robot, dt, foothold_map)
        simulator = Simulator(builder.Build())
        context = scheduler.GetMyContextFromRoot(simulator.get_context())
        marked = {leg: set() for leg in robot.leg_names}
        for k in range(1, 71):  # 1.4 s: two periods, every leg swings twice
            simulator.AdvanceTo(0.02 * k)
            rhythm = scheduler.GetOutputPort("rhythm").Eval(context)
            for leg, leg_rhythm in rhythm.legs.items():
                if leg_rhythm.swinging:
                    marked[leg].add(leg_rhythm.precise_landing)
        assert all(marked[leg] for leg in robot.leg_names)  # every leg swung
        for leg in robot.leg_names:
            assert marked[leg] == {leg in precise_legs}, leg


def test_a_non_finite_foothold_is_never_allowed(robot):
    footholds = trench_map()
    assert not footholds.allowed(np.nan, 0.3) and not FootholdMap().allowed(0.3, np.inf)
    assert not footholds.allowed_xy(np.array([[np.nan, 0.3], [0.5, 0.3]]))[0]
    assert footholds.nearest_allowed(np.nan, 0.0) == []
    scheduler = GaitScheduler(robot, robot.params.gaits["tripod"], 0.002)
    body = BodyState(np.array([np.nan, 0, 0.33]), RotationMatrix(), np.zeros(3), np.zeros(3))
    assert not scheduler.plan_foothold("FL", body, np.zeros(3), 0.15, 0.2)[2]


def test_offsets_with_the_adaptive_gait_are_a_clear_error():
    offsets = "{BR: 0.0, BL: 0.5, ML: 0.0, FL: 0.5, FR: 0.0, MR: 0.5}"
    with pytest.raises(ScenarioError, match="gait.offsets: not used with gait.mode !Adaptive"):
        load_scenario(None, text=f"gait: {{mode: !Adaptive {{}}, offsets: {offsets}}}")
