"""Ground-truth run metrics: what a person checks after a simulated run, as a JSON-ready dict.

Keys are documented in the README ("Metrics"). All figures over an evaluation window
``[window_start, end]`` of the run, from the sim-only ground truth and the torques the
drivers applied.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RollPitchYaw
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Diagram, DiagramBuilder, TriggerType
from pydrake.systems.primitives import LogVectorOutput, VectorLogSink

from smartgait.geometry import STANDARD_GRAVITY
from smartgait.robot.description import RobotDescription

FALL_HEIGHT_FRACTION = 0.6
"""The robot has fallen when its body drops below this share of the nominal height..."""
FALL_TILT = 0.3
"""...or its roll or pitch exceeds this [rad]."""
CONTACT_FORCE = 1.0
"""A foot is on the ground while the ground pushes it up with more than this [N]."""


@dataclasses.dataclass
class RunLoggers:
    """Vector loggers a run's metrics are computed from."""

    state: VectorLogSink
    torque: VectorLogSink
    foot_forces: VectorLogSink
    period: float

    @staticmethod
    def add(
        builder: DiagramBuilder, station, ports, period: float, forced: bool = False
    ) -> RunLoggers:
        """Loggers on a station's ground-truth state and foot forces and its torques,
        sampling every ``period``; with ``forced``, only at each ``record`` instead (for
        a run that steps the station tick by tick and samples once the tick's command is
        in: smartgait.runs.cosimulation)."""

        def log(name):
            port = station.GetOutputPort(name)
            if forced:
                return LogVectorOutput(port, builder, {TriggerType.kForced})
            return LogVectorOutput(port, builder, period)

        return RunLoggers(
            state=log(ports.state_ground_truth),
            torque=log(ports.joint_torque_measured),
            foot_forces=log(ports.foot_forces_ground_truth),
            period=period,
        )

    def record(self, root_context) -> None:
        """One sample of each logger now (loggers added with ``forced``)."""
        for sink in (self.state, self.torque, self.foot_forces):
            sink.ForcedPublish(sink.GetMyContextFromRoot(root_context))


@dataclasses.dataclass
class RunRecord:
    """The logged samples of a run, as arrays (time along axis 0)."""

    time: np.ndarray
    state: np.ndarray  # (n, nq + nv) plant state of the robot
    torque: np.ndarray  # (n, 18) applied joint torques
    foot_forces: np.ndarray  # (n, 3 x legs) contact force on each foot, WCS

    @staticmethod
    def from_loggers(loggers: RunLoggers, diagram: Diagram, root_context) -> RunRecord:
        state_log = loggers.state.FindLog(root_context)
        torque_log = loggers.torque.FindLog(root_context)
        force_log = loggers.foot_forces.FindLog(root_context)
        n = min(state_log.num_samples(), torque_log.num_samples(), force_log.num_samples())
        return RunRecord(
            time=state_log.sample_times()[:n].copy(),
            state=state_log.data()[:, :n].T.copy(),
            torque=torque_log.data()[:, :n].T.copy(),
            foot_forces=force_log.data()[:, :n].T.copy(),
        )

    def until(self, end: float) -> RunRecord:
        """The samples up to time ``end`` [s]."""
        return _select(self, self.time <= end + 1e-9)


def _roll_pitch_yaw(quaternion_wxyz: np.ndarray) -> np.ndarray:
    q = np.asarray(quaternion_wxyz, float)
    return RollPitchYaw(Quaternion(q / np.linalg.norm(q))).vector()


def _time_mean(t: np.ndarray, values: np.ndarray) -> float:
    """The time average of samples at times ``t`` (trapezoidal; one sample: itself)."""
    if len(t) < 2 or t[-1] - t[0] < 1e-9:
        return float(np.mean(values))
    area = np.sum(0.5 * (values[1:] + values[:-1]) * np.diff(t))  # numpy 1.x too
    return float(area / (t[-1] - t[0]))


def body_trajectory(record: RunRecord) -> dict[str, np.ndarray]:
    """Body position, roll/pitch/yaw and velocities from the ground-truth state."""
    state = record.state
    rpy = np.array([_roll_pitch_yaw(x[:4]) for x in state])
    nq = 7 + (state.shape[1] - 13) // 2
    return {
        "position": state[:, 4:7],
        "rpy": rpy,
        "angular_velocity": state[:, nq : nq + 3],
        "linear_velocity": state[:, nq + 3 : nq + 6],
        "joint_velocity": state[:, nq + 6 :],
    }


def contact_slip(
    plant: MultibodyPlant, robot: RobotDescription, record: RunRecord
) -> tuple[float, dict[str, float]]:
    """Largest slip of a foot during one stretch of ground contact [m], and per leg.

    Slip is the distance the shank's material point at the ground contact travels
    horizontally: a foot sphere that rolls (its centre moving while that point stays put)
    does not slip. A foot is in contact while the ground pushes it up by more than
    CONTACT_FORCE.
    """
    instance = plant.GetModelInstanceByName(robot.name)
    context = plant.CreateDefaultContext()
    frames = {leg: plant.GetFrameByName(f"{leg}_foot", instance) for leg in robot.leg_names}
    radius = robot.params.foot_radius
    down = np.array([0.0, 0.0, -radius])
    dt = np.diff(record.time, prepend=record.time[0])
    travel = {leg: 0.0 for leg in robot.leg_names}
    worst = {leg: 0.0 for leg in robot.leg_names}
    for k, x in enumerate(record.state):
        plant.SetPositionsAndVelocities(context, instance, x)
        for i, (leg, frame) in enumerate(frames.items()):
            if record.foot_forces[k, 3 * i + 2] <= CONTACT_FORCE:
                travel[leg] = 0.0
                continue
            V = frame.CalcSpatialVelocityInWorld(context)
            v_point = V.translational() + np.cross(V.rotational(), down)
            travel[leg] += float(np.linalg.norm(v_point[:2])) * dt[k]
            worst[leg] = max(worst[leg], travel[leg])
    return max(worst.values()), worst


def _select(record: RunRecord, mask: np.ndarray) -> RunRecord:
    return RunRecord(
        record.time[mask], record.state[mask], record.torque[mask], record.foot_forces[mask]
    )


def compute_metrics(
    robot: RobotDescription,
    plant: MultibodyPlant,
    record: RunRecord,
    *,
    window_start: float,
    wall_time_s: float,
    command: tuple[float, float, float] = (0.0, 0.0, 0.0),
    swing_mask: np.ndarray | None = None,
) -> dict:
    """The run's metrics over ``[window_start, end]``.

    Args:
        swing_mask: (n, legs) booleans, True where a leg swings; without it there is no
            swing-torque figure (a standing robot swings no leg).
    """
    t = record.time
    sim_time = float(t[-1]) if len(t) else 0.0
    window = t >= window_start - 1e-9
    if not np.any(window):
        raise ValueError(f"window_start = {window_start} s is after the run's end {sim_time} s")
    body = body_trajectory(record)
    height = body["position"][:, 2]
    rpy = body["rpy"]
    nominal = robot.params.standing.body_height
    fall_height = FALL_HEIGHT_FRACTION * nominal
    fell = bool(np.any(height[window] < fall_height) or np.any(np.abs(rpy[window, :2]) > FALL_TILT))
    tw = t[window]
    duration = max(float(tw[-1] - tw[0]), 1e-9)
    position = body["position"][window]
    yaw = np.unwrap(rpy[window, 2])
    # Mean velocity in the body's heading frame (what a velocity command means): each
    # sample's velocity in the heading frame of its moment, averaged over time. (The
    # displacement in the window's first heading frame is that only for a straight
    # walk: turning while walking, it rotates and shortens with the turn.)
    velocity = body["linear_velocity"][window]
    c, s = np.cos(yaw), np.sin(yaw)
    forward = c * velocity[:, 0] + s * velocity[:, 1]
    left = -s * velocity[:, 0] + c * velocity[:, 1]
    mean_velocity = [
        float(_time_mean(tw, forward)),
        float(_time_mean(tw, left)),
        float((yaw[-1] - yaw[0]) / duration),
    ]
    torque = record.torque[window]
    joint_velocity = body["joint_velocity"][window]
    power = torque * joint_velocity
    slip, slip_per_leg = contact_slip(plant, robot, _select(record, window))
    weight = robot.total_mass * STANDARD_GRAVITY
    distance = float(np.sum(np.linalg.norm(np.diff(position[:, :2], axis=0), axis=1)))
    positive_work = float(np.sum(np.maximum(power, 0.0)) * (tw[1] - tw[0])) if len(tw) > 1 else 0
    metrics = {
        "sim_time_s": sim_time,
        "wall_time_s": float(wall_time_s),
        "realtime_factor": sim_time / wall_time_s if wall_time_s > 0 else None,
        "window_start_s": float(window_start),
        "fell": fell,
        "fall_criteria": {"min_body_height_m": fall_height, "max_tilt_rad": FALL_TILT},
        "command": [float(v) for v in command],
        "mean_velocity_mps": mean_velocity,
        "body_height": {
            "min_m": float(height[window].min()),
            "mean_m": float(height[window].mean()),
            "final_m": float(height[-1]),
            "nominal_m": nominal,
        },
        "max_tilt_rad": {
            "roll": float(np.abs(rpy[window, 0]).max()),
            "pitch": float(np.abs(rpy[window, 1]).max()),
        },
        "slip": {"max_m": slip, "per_leg_m": slip_per_leg},
        "energy": {
            "mean_sq_torque": float(np.mean(np.sum(torque**2, axis=1))),
            "mean_abs_torque": float(np.mean(np.abs(torque))),
            "mean_abs_torque_swing": None,
            "mean_mech_power_w": float(np.mean(np.sum(np.maximum(power, 0.0), axis=1))),
            "cost_of_transport": positive_work / (weight * distance) if distance > 0.05 else None,
        },
        "gait_events": {leg: {"lift_off_s": [], "touch_down_s": []} for leg in robot.leg_names},
        "joints": {
            name: {
                "mean_abs_torque_nm": float(np.mean(np.abs(torque[:, j]))),
                "rms_velocity_radps": float(np.sqrt(np.mean(joint_velocity[:, j] ** 2))),
                "mean_positive_power_w": float(np.mean(np.maximum(power[:, j], 0.0))),
                "mean_power_w": float(np.mean(power[:, j])),
            }
            for j, name in enumerate(robot.joint_names)
        },
    }
    if swing_mask is not None:
        mask = np.asarray(swing_mask, bool)[window]
        joint_mask = np.repeat(mask, 3, axis=1)
        if np.any(joint_mask):
            metrics["energy"]["mean_abs_torque_swing"] = float(np.abs(torque[joint_mask]).mean())
        per_leg = {}
        for i, leg in enumerate(robot.leg_names):
            leg_torque = torque[mask[:, i], 3 * i : 3 * i + 3]
            per_leg[leg] = float(np.abs(leg_torque).mean()) if len(leg_torque) else None
        metrics["energy"]["mean_abs_torque_swing_per_leg"] = per_leg
    return metrics


def write_metrics(metrics: dict, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(metrics, indent=2, sort_keys=False) + "\n")
    return path
