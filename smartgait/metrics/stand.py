"""Metrics of the standing job: the stand-up plan and how close it ended to the stance."""

from __future__ import annotations

from smartgait.control.standup_plan import StandUpPlan
from smartgait.robot.description import RobotDescription
from smartgait.robot.poses import named_pose
from smartgait.scenario import Scenario


def standup_metrics(
    robot: RobotDescription, scenario: Scenario, plan: StandUpPlan, ground_truth: dict
) -> dict:
    """``standup``: the start pose, the plan the controller chose and its duration,
    whether the run outlasted it, and the final body height's error against the nominal
    stance (from the ground-truth metrics ``ground_truth``)."""
    nominal = named_pose(robot, "standing").body_height
    return {
        "start_pose": scenario.initial_pose.kind,
        "plan": plan.kind,
        "duration_s": plan.duration,
        "completed": scenario.duration >= plan.duration,
        "height_error_m": ground_truth["body_height"]["final_m"] - nominal,
    }
