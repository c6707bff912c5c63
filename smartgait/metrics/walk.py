"""Metrics of a walk, from the controller's logs (simulation and robot alike) and, in
simulation, the ground truth: phases, safety modes, WBC solves, the gait, the estimator.

Keys are documented in the README ("Metrics").
"""

from __future__ import annotations

import dataclasses

import numpy as np

from smartgait.control.supervisor import ControllerMode, ModeCause
from smartgait.messages import (
    LINEAR_VELOCITY,
    POSITION,
    RHYTHM_COUNTERS,
    STATION_STATUS_FIELDS,
    AdaptorStatus,
    BodyState,
    StandUpStatus,
    StationStatus,
    SupervisorStatus,
    WbcStatus,
    column,
    columns,
    rhythm_vector_view,
)
from smartgait.metrics.ground_truth import RunRecord, body_trajectory, compute_metrics
from smartgait.metrics.terrain import trench_metrics
from smartgait.scenario import Adaptive, Scenario, variant_name


@dataclasses.dataclass(frozen=True)
class Phases:
    """When a walk's phases began, from the supervisor's logged mode (simulation or
    robot time, s; None if the phase never came)."""

    standup_held: float | None
    """The stand-up first reported holding its stance."""
    handover: float | None
    """The walking controller first took the joints (STAND_STILL after the stand-up)."""
    walk_start: float | None
    """Walking first began (WALKING)."""

    @staticmethod
    def from_logs(logs: dict) -> Phases:
        times, status = logs["supervisor_status"]
        modes = column(status, SupervisorStatus, "mode").astype(int)
        standup_times, standup = logs["standup_status"]
        holding = column(standup, StandUpStatus, "holding") > 0.5

        def first(mask, at):
            return float(at[np.argmax(mask)]) if np.any(mask) else None

        return Phases(
            standup_held=first(holding, standup_times),
            handover=first(modes == ControllerMode.STAND_STILL, times),
            walk_start=first(modes == ControllerMode.WALKING, times),
        )

    def window_start(self, settle_time: float, end: float) -> float:
        """The metrics window opens ``settle_time`` after walking starts (at the run's
        last sample if it never did)."""
        if self.walk_start is None:
            return end
        return min(self.walk_start + settle_time, end)


def default_settle_time(scenario: Scenario, leg_names, logs: dict, phases: Phases) -> float:
    """How long after walking starts the metrics window opens: time for the command to
    reach its first target, plus one gait period (the one in force when walking began,
    from the logged rhythm)."""
    first = np.abs(scenario.command.first_target())
    ramp = float(np.max(first / np.asarray(scenario.command.max_acceleration, float)))
    times, rhythm = logs["rhythm_vector"]
    periods = column(rhythm, rhythm_vector_view(leg_names), "period")
    start = phases.walk_start if phases.walk_start is not None else np.inf
    walking = np.flatnonzero(times >= start)
    period = float(periods[walking[0]]) if len(walking) else 0.0
    return ramp + period


def swing_mask(logs: dict, leg_names, samples: int | None = None) -> np.ndarray:
    """(samples, legs) booleans from the logged ``rhythm_vector``: True while a leg swings."""
    view = rhythm_vector_view(leg_names)
    rhythm = logs["rhythm_vector"][1][:samples]
    return columns(rhythm, view, [f"swinging_{leg}" for leg in leg_names]) > 0.5


def simulated_walk_metrics(
    robot,
    plant,
    record: RunRecord,
    logs: dict,
    scenario: Scenario,
    wall_time_s: float,
    settle_time: float | None = None,
) -> tuple[dict, Phases]:
    """A simulated walk's metrics: the ground-truth figures (compute_metrics) over the
    window from ``settle_time`` after walking starts (default: default_settle_time), plus
    ``walk``, ``wbc``, ``safety``, ``gait_events`` and ``estimator``; over a trench,
    ``trench`` (trench_metrics)."""
    phases = Phases.from_logs(logs)
    n = len(record.time)
    swinging = swing_mask(logs, robot.leg_names, n)
    if settle_time is None:
        settle_time = default_settle_time(scenario, robot.leg_names, logs, phases)
    window_start = phases.window_start(settle_time, float(record.time[-1]))
    window = record.time >= window_start
    mean_command = logs["command"][1][:n][window].mean(axis=0)
    metrics = compute_metrics(
        robot,
        plant,
        record,
        window_start=window_start,
        wall_time_s=wall_time_s,
        command=tuple(mean_command),
        swing_mask=swinging,
    )
    rhythm_times, rhythm = logs["rhythm_vector"]
    view = rhythm_vector_view(robot.leg_names)
    walk_start = phases.walk_start if phases.walk_start is not None else np.inf
    walking_samples = rhythm_times >= walk_start
    metrics["walk"] = {
        **phases_metrics(phases),
        # Who timed the lifts: the Gait Adaptor, or the clock of a pattern.
        "gait": (
            "adaptive"
            if isinstance(scenario.gait.mode, Adaptive)
            else "custom"
            if scenario.gait.offsets
            else scenario.gait.pattern
        ),
        "period_duty": variant_name(scenario.gait.period_duty),
        # Period and duty in force while walking (the table's change with speed).
        "period_s": _range(column(rhythm, view, "period")[walking_samples]),
        "duty": _range(column(rhythm, view, "duty")[walking_samples]),
        "swing_trajectory": variant_name(scenario.gait.swing_trajectory),
        # The scheduler's event counts over the run (RHYTHM_COUNTERS).
        **{name: int(column(rhythm, view, name)[-1]) for name in RHYTHM_COUNTERS},
        # Share of swinging samples that the swing library did not cover (cycloid used).
        "library_fallback_share": float(
            np.sum(logs["library_fallback"][1][:n] > 0.5) / max(np.sum(swinging), 1)
        ),
    }
    metrics["wbc"] = wbc_metrics(logs, phases)
    metrics["safety"] = safety_metrics(*logs["supervisor_status"])
    metrics["gait_events"] = gait_events(robot.leg_names, record.time, swinging)
    metrics["estimator"] = estimator_errors(record, logs["body_state_estimate"][1][:n], window)
    # What the estimator read: the sensors' model (its figures: the robot's parameters).
    metrics["estimator"]["sensors"] = dataclasses.asdict(scenario.sensors)
    metrics["walk"]["tracking_rms"] = tracking_rms(record, logs["command"][1][:n], window)
    if "adaptor_status" in logs:
        metrics["adaptor"] = adaptor_metrics(*logs["adaptor_status"])
    if scenario.terrain.trench is not None:
        metrics["trench"] = trench_metrics(
            plant, robot, record, scenario.terrain.trench, scenario.gait.foothold_margin
        )
    return metrics, phases


def tracking_rms(record: RunRecord, command: np.ndarray, window: np.ndarray) -> dict:
    """RMS over the window of the body's velocity (ground truth, heading frame) less the
    command: horizontal [m/s] and yaw rate [rad/s]."""
    body = body_trajectory(record)
    yaw = body["rpy"][:, 2]
    c, s = np.cos(yaw), np.sin(yaw)
    v = body["linear_velocity"]
    forward, left = c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1]
    error = np.stack([forward - command[:, 0], left - command[:, 1]], axis=1)[window]
    yaw_error = (body["angular_velocity"][:, 2] - command[:, 2])[window]
    if not len(error):
        return {"linear_mps": None, "yaw_rate_radps": None}
    return {
        "linear_mps": float(np.sqrt(np.mean(np.sum(error**2, axis=1)))),
        "yaw_rate_radps": float(np.sqrt(np.mean(yaw_error**2))),
    }


def adaptor_metrics(times: np.ndarray, status: np.ndarray) -> dict:
    """The Gait Adaptor's figures from its logged status: decisions, the decision time
    (median and p99 over the decisions [ms], summed over a decision's ticks), the
    control ticks from a decision's sample to its publication (median, max), the
    candidates scored per decision (median, max), lifts it asked for, invalid inputs."""
    decisions = column(status, AdaptorStatus, "decisions")
    # The status holds between decisions: a decision is a sample where the count rose.
    new = np.flatnonzero(np.diff(decisions, prepend=0.0) > 0)
    decision_ms = 1e3 * column(status, AdaptorStatus, "decision_time_s")[new]
    lifts = column(status, AdaptorStatus, "lifts")[new]
    candidates = column(status, AdaptorStatus, "candidates")[new]
    ticks = column(status, AdaptorStatus, "decision_ticks")[new]
    return {
        "decisions": int(decisions[-1]) if len(decisions) else 0,
        "decision_ms": {
            "median": float(np.median(decision_ms)) if len(new) else None,
            "p99": float(np.percentile(decision_ms, 99)) if len(new) else None,
        },
        "candidates": {
            "median": float(np.median(candidates)) if len(new) else None,
            "max": int(np.max(candidates)) if len(new) else None,
        },
        "decision_ticks": {
            "median": float(np.median(ticks)) if len(new) else None,
            "max": int(np.max(ticks)) if len(new) else None,
        },
        "lift_requests": int(np.sum(lifts)),
        "invalid_inputs": int(column(status, AdaptorStatus, "invalid_inputs")[-1]),
    }


def controller_side_metrics(
    logs: dict,
    scenario: Scenario,
    leg_names,
    wall_time_s: float,
    fault_log: list,
    response_times: np.ndarray | None = None,
) -> tuple[dict, Phases]:
    """A walk's figures from what the controller side knows (a hardware run: no ground
    truth): phases, the estimated velocity over the window, safety, the station's link
    status and ``fault_log`` (FaultRecord.as_dict of each), WBC solves, and the
    controller's ``response_ms`` (median, p99, max of ``response_times``: robot-clock
    seconds from reading each state to sending its command, RobotLink.response_times)."""
    phases = Phases.from_logs(logs)
    times, estimate = logs["body_state_estimate"]
    settle_time = default_settle_time(scenario, leg_names, logs, phases)
    window = times >= phases.window_start(settle_time, times[-1])
    _, station_status = logs["station_status"]
    lag = column(station_status, StationStatus, "clock_lag")
    metrics = {
        "wall_time_s": wall_time_s,
        "sim_time_s": float(times[-1]),
        "realtime_factor": float(times[-1]) / wall_time_s if wall_time_s > 0 else None,
        **phases_metrics(phases),
        "window_start_s": float(times[window][0]),
        "estimated_velocity_mps": estimate[window, LINEAR_VELOCITY].mean(axis=0).tolist(),
        "estimated_travel_m": float(
            np.linalg.norm(estimate[-1, POSITION][:2] - estimate[0, POSITION][:2])
        ),
        "command": logs["command"][1][window].mean(axis=0).tolist(),
        "safety": safety_metrics(*logs["supervisor_status"]),
        "station": {
            **{
                name: float(v)
                for name, v in zip(STATION_STATUS_FIELDS, station_status[-1], strict=True)
            },
            "max_clock_lag_s": float(np.max(lag)),
            "fault_codes_seen": sorted({int(v) for v in logs["station_fault"][1][:, 0]}),
            "fault_log": list(fault_log),
            "response_ms": response_statistics(response_times),
        },
        "wbc": wbc_metrics(logs, phases),
    }
    return metrics, phases


def response_statistics(response_times: np.ndarray | None) -> dict:
    """Median, 99th percentile and largest response time [ms] and their count."""
    ms = np.asarray(response_times if response_times is not None else [], float) * 1e3
    if not ms.size:
        return {"count": 0, "median": None, "p99": None, "max": None}
    return {
        "count": int(ms.size),
        "median": float(np.median(ms)),
        "p99": float(np.percentile(ms, 99)),
        "max": float(ms.max()),
    }


def phases_metrics(phases: Phases) -> dict:
    return {
        "standup_end_s": phases.standup_held,
        "handover_s": phases.handover,
        "walk_start_s": phases.walk_start,
    }


def wbc_metrics(logs: dict, phases: Phases) -> dict:
    """Failed solves, control ticks the stand-up's hold drove after the hand-over, and
    logged samples in which the WBC held a slipping foot."""
    _, wbc = logs["wbc_status"]
    times, status = logs["supervisor_status"]
    modes = column(status, SupervisorStatus, "mode").astype(int)
    after = times >= (phases.handover if phases.handover is not None else np.inf)
    return {
        "failed_solves": int(WbcStatus(wbc[-1]).failed_solves) if len(wbc) else 0,
        "fallback_ticks": int(np.count_nonzero(after & (modes == ControllerMode.WBC_FALLBACK))),
        "slipping_samples": int(np.count_nonzero(column(wbc, WbcStatus, "slipping_feet") > 0))
        if len(wbc)
        else 0,
    }


def safety_metrics(times: np.ndarray, supervisor_status: np.ndarray) -> dict:
    """The supervisor's modes over a run, from its logged ``status``: safety events,
    the final mode, time in and first entry into each mode, and every change of mode
    (time, mode, cause)."""
    modes = column(supervisor_status, SupervisorStatus, "mode").astype(int)
    causes = column(supervisor_status, SupervisorStatus, "cause").astype(int)
    dt = np.diff(times, append=times[-1])
    changes = np.flatnonzero(np.diff(modes, prepend=-1) != 0)
    last = SupervisorStatus(supervisor_status[-1])
    return {
        "events": int(last.safety_events),
        "final_mode": ControllerMode(modes[-1]).name,
        "seconds_in_mode": {m.name: float(np.sum(dt[modes == m])) for m in ControllerMode},
        "first_entry_s": {
            m.name: float(times[np.argmax(modes == m)]) if np.any(modes == m) else None
            for m in ControllerMode
        },
        "transitions": [
            {
                "t": float(times[k]),
                "mode": ControllerMode(modes[k]).name,
                "cause": ModeCause(causes[k]).name,
            }
            for k in changes
        ],
        "nonfinite_torques": int(last.nonfinite_torques),
        "restands": int(last.restands),
    }


def _range(values: np.ndarray) -> dict:
    values = np.asarray(values, float)
    if not len(values):
        return {"mean": None, "min": None, "max": None}
    return {"mean": float(values.mean()), "min": float(values.min()), "max": float(values.max())}


def gait_events(leg_names, times, swing_mask) -> dict:
    """Lift-off and touch-down times per leg from the logged swing flags."""
    events = {}
    for i, leg in enumerate(leg_names):
        flags = swing_mask[:, i].astype(int)
        change = np.diff(flags)
        events[leg] = {
            "lift_off_s": [float(times[k + 1]) for k in np.flatnonzero(change == 1)],
            "touch_down_s": [float(times[k + 1]) for k in np.flatnonzero(change == -1)],
        }
    return events


def estimator_errors(record: RunRecord, estimate: np.ndarray, window: np.ndarray) -> dict:
    """RMS errors of the estimated body velocity, height and tilt against ground truth,
    and how far the estimate's horizontal travel over the window is off the body's."""
    truth = [BodyState.from_plant_state(x) for x in record.state[window]]
    est = [BodyState.from_vector(x) for x in estimate[window]]
    v_err = np.array(
        [e.linear_velocity - t.linear_velocity for e, t in zip(est, truth, strict=True)]
    )
    z_err = np.array([e.position[2] - t.position[2] for e, t in zip(est, truth, strict=True)])
    w_err = np.array(
        [e.angular_velocity - t.angular_velocity for e, t in zip(est, truth, strict=True)]
    )
    # The odometry's drift: the estimate's travel over the window less the body's (the
    # estimate's frame is its start-up one, so positions themselves do not compare).
    travel = (est[-1].position - est[0].position) - (truth[-1].position - truth[0].position)
    return {
        "velocity_rms_mps": float(np.sqrt(np.mean(np.sum(v_err[:, :2] ** 2, axis=1)))),
        "velocity_rms_per_axis_mps": np.sqrt(np.mean(v_err**2, axis=0)).tolist(),
        "height_rms_m": float(np.sqrt(np.mean(z_err**2))),
        "angular_velocity_rms_radps": float(np.sqrt(np.mean(np.sum(w_err**2, axis=1)))),
        "travel_error_m": float(np.hypot(travel[0], travel[1])),
    }
