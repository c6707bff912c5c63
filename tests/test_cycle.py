"""Module B: the force-distribution QP, the walking cost maps and the stored table."""

import sys
from pathlib import Path

import numpy as np
import pytest

from smartgait.cycle.force_distribution import ForceDistribution
from smartgait.cycle.period_duty_schedule import PeriodDutySchedule
from smartgait.cycle.table import PeriodDutyGrid, PeriodDutyTable, StaleTableError
from smartgait.cycle.walking_cost import WalkingCost
from smartgait.swing.library import SwingLibrary

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "diagrams"))
from build_period_duty_table import build  # noqa: E402

ROBOT = "package://smartgait_models/littlestrong"


@pytest.fixture(scope="module")
def support(robot):
    return ForceDistribution(robot)


def random_stance_configuration(robot, rng):
    q = robot.standing_joint_positions()
    for leg in robot.leg_names:
        p = robot.standing_feet_lcs()[leg] + rng.uniform(-0.04, 0.04, 3) * [1, 1, 0.5]
        q[robot.leg_slice(leg)] = robot.legs[leg].inverse(p)
    return q


@pytest.mark.parametrize("stance_legs", ["all", "A", "B", "four"])
def test_support_forces_balance_the_weight_within_limits(robot, support, stance_legs):
    rng = np.random.default_rng(4)
    legs = {
        "all": robot.leg_names,
        "A": robot.tripod("A"),
        "B": robot.tripod("B"),
        "four": ("BR", "BL", "FL", "FR"),
    }[stance_legs]
    stance = {leg: leg in legs for leg in robot.leg_names}
    for _ in range(3):
        q = random_stance_configuration(robot, rng)
        solution = support.solve(q, stance)
        assert solution.success
        weight = support.weight
        net = sum(solution.forces.values())
        np.testing.assert_allclose(net, [0, 0, weight], atol=1e-3 * weight)
        feet = robot.feet_bcs(q)
        moment = sum(np.cross(feet[leg], f) for leg, f in solution.forces.items())
        np.testing.assert_allclose(moment, 0, atol=1e-3 * weight)
        for leg in robot.leg_names:
            f, tau = solution.forces[leg], solution.torques[leg]
            assert np.all(np.abs(tau) <= robot.effort_limits[robot.leg_slice(leg)] + 1e-6)
            if stance[leg]:
                assert f[2] >= -1e-6
                assert np.hypot(f[0], f[1]) <= np.sqrt(2) * support.mu * f[2] + 1e-6
                assert abs(f[0]) <= support.mu * f[2] + 1e-5
                assert abs(f[1]) <= support.mu * f[2] + 1e-5
            else:
                np.testing.assert_allclose(f, 0, atol=1e-9)  # a leg in swing carries nothing


@pytest.fixture(scope="module")
def walking_cost(robot):
    return WalkingCost(robot, SwingLibrary.load(robot))


def test_cost_map_optimum_is_feasible_and_beats_the_fixed_pair(walking_cost):
    grid = PeriodDutyGrid()
    costs = np.array(
        [
            [walking_cost.evaluate((0.3, 0.0), t, d).cost_rate for d in grid.duties]
            for t in grid.periods
        ]
    )
    feasible = np.isfinite(costs)
    assert feasible.any() and not feasible.all()  # the map has an infeasible region
    i, j = np.unravel_index(np.argmin(np.where(feasible, costs, np.inf)), costs.shape)
    fixed = walking_cost.evaluate((0.3, 0.0), 0.7, 0.52)
    assert fixed.feasible
    assert costs[i, j] < fixed.cost_rate
    # Inside: the optimum's neighbours on the grid are evaluated (not all cut off).
    assert np.isfinite(costs[max(i - 1, 0), j]) or np.isfinite(costs[min(i + 1, len(costs) - 1), j])


def test_stored_table_regenerates_one_speed(robot):
    stored = PeriodDutyTable.load(robot)
    grid = stored.data["metadata"]["grid"]
    speed = 0.3
    rebuilt = build(
        ROBOT,
        PeriodDutyGrid(
            speeds=(speed,),
            lateral_speeds=(speed,),
            periods=tuple(grid["periods"]),
            duties=tuple(grid["duties"]),
        ),
        workers=2,
        show_progress=False,
    )
    for key in ("speeds", "lateral"):
        new = rebuilt[key][0]["optimum"]
        old = next(s for s in stored.data[key] if abs(s["speed"] - speed) < 1e-9)["optimum"]
        assert new["period"] == pytest.approx(old["period"], abs=1e-4)
        assert new["duty"] == pytest.approx(old["duty"], abs=1e-4)
        assert new["cost_rate"] == pytest.approx(old["cost_rate"], rel=1e-6)


def test_table_for_another_library_is_refused(robot, tmp_path):
    import json

    data = json.loads(PeriodDutyTable.default_path(robot).read_text())
    data["metadata"]["swing_library"] = "0000000000000000"
    (tmp_path / "table.json").write_text(json.dumps(data))
    with pytest.raises(StaleTableError, match="built on another swing library"):
        PeriodDutyTable.load(robot, tmp_path / "table.json")


def test_schedule_reads_the_table_at_the_commanded_speed(robot):
    table = PeriodDutyTable.load(robot)
    schedule = PeriodDutySchedule(robot, table)
    context = schedule.CreateDefaultContext()
    port = schedule.GetInputPort("command")
    target = schedule.GetInputPort("target")
    port.FixValue(context, [0.3, 0.0, 0.0])
    target.FixValue(context, [0.3, 0.0, 0.0])
    period, duty = schedule.GetOutputPort("period_duty").Eval(context)
    expected = table.at_speed(0.3)
    assert (period, duty) == pytest.approx(expected[:2])
    target.FixValue(context, [0.5, 0.0, 0.0])  # speeding up: the pair for 0.5 m/s
    assert tuple(schedule.GetOutputPort("period_duty").Eval(context)) == pytest.approx(
        table.at_speed(0.5)[:2]
    )
    target.FixValue(context, [0.0, 0.0, 0.0])  # slowing down: the current speed's pair
    assert tuple(schedule.GetOutputPort("period_duty").Eval(context)) == pytest.approx(expected[:2])
    target.FixValue(context, [0.0, 0.2, 0.0])  # sideways: the lateral pair
    port.FixValue(context, [0.0, 0.2, 0.0])
    assert tuple(schedule.GetOutputPort("period_duty").Eval(context)) == pytest.approx(
        table.at(0.2, 1.0)[:2]
    )
    target.FixValue(context, [0.0, 0.0, 0.0])
    port.FixValue(context, [0.0, 0.0, 0.0])  # standing still: the slowest entry, flagged
    assert schedule.GetOutputPort("clamped").Eval(context)[0] == 1.0
