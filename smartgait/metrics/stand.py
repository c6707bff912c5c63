"""Metrics of the standing job: when the stand-up held its stance (level and still), the
plan and stages it took, and how high and level the body ended."""

from __future__ import annotations

import numpy as np

from smartgait.control.standup import PLAN_KINDS
from smartgait.messages import StandUpStatus, column
from smartgait.metrics.ground_truth import RunRecord, body_trajectory
from smartgait.robot.description import RobotDescription
from smartgait.scenario import Scenario
from smartgait.station.terrain import terrain_height


def held_at(standup_status: tuple[np.ndarray, np.ndarray]) -> float | None:
    """When the logged stand-up status first reported its stance held [s] (None: never)."""
    times, status = standup_status
    holding = column(status, StandUpStatus, "holding") > 0.5
    return float(times[np.argmax(holding)]) if np.any(holding) else None


def standup_metrics(
    robot: RobotDescription,
    scenario: Scenario,
    plant,
    record: RunRecord,
    standup_status: tuple[np.ndarray, np.ndarray],
    failure: str | None,
) -> dict:
    """``standup``: the start pose, the plan and stages the controller chose, when its
    stance held, the failure it reported (None: none), and the body at the end: its
    height above the feet against the planned stance height, its tilt and speed."""
    _, status = standup_status
    held = held_at(standup_status)
    first, last = StandUpStatus(status[0]), StandUpStatus(status[-1])
    nominal = robot.params.standing.body_height
    above = height_above_feet(robot, plant, scenario, record.state[-1])
    end = RunRecord(
        record.time[-1:], record.state[-1:], record.torque[-1:], record.foot_forces[-1:]
    )
    body = body_trajectory(end)
    return {
        "start_pose": scenario.initial_pose.kind,
        "plan": PLAN_KINDS[int(first.plan)],
        "duration_s": held,
        "completed": held is not None,
        "stages": int(last.stage) + 1,
        "levelling_stages": int(last.levelling_stages),
        "failure": failure,
        "stance_height_m": float(last.stance_height),
        "height_above_feet_m": above,
        "height_error_m": above - float(last.stance_height),
        "below_nominal_m": nominal - float(last.stance_height),
        "final_tilt_rad": {"roll": float(body["rpy"][-1, 0]), "pitch": float(body["rpy"][-1, 1])},
        "final_speed": {
            "linear_mps": float(np.linalg.norm(body["linear_velocity"][-1])),
            "angular_radps": float(np.linalg.norm(body["angular_velocity"][-1])),
        },
    }


def height_above_feet(robot: RobotDescription, plant, scenario: Scenario, x: np.ndarray) -> float:
    """The body centre's height above the mean terrain height (ground truth) under the
    six feet [m], for the plant state ``x``: the stance height on any terrain; on flat
    ground, the body centre's height."""
    context = plant.CreateDefaultContext()
    instance = plant.GetModelInstanceByName(robot.name)
    plant.SetPositionsAndVelocities(context, instance, x)
    ground = [
        terrain_height(
            scenario.terrain,
            *plant.GetFrameByName(f"{leg}_foot", instance)
            .CalcPoseInWorld(context)
            .translation()[:2],
        )
        for leg in robot.leg_names
    ]
    return float(x[6] - np.mean(ground))


def _last(record: RunRecord) -> RunRecord:
    return RunRecord(
        record.time[-1:], record.state[-1:], record.torque[-1:], record.foot_forces[-1:]
    )
