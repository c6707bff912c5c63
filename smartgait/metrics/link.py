"""What the robot side saw of the link (smartgait-bridge's ``link`` metrics)."""

from __future__ import annotations

import numpy as np

from smartgait.scenario import HardwareConfig


def _percentiles(values, scale=1e3) -> dict:
    if not values:
        return {"count": 0, "median": None, "p99": None, "max": None}
    array = np.asarray(values) * scale
    return {
        "count": len(values),
        "median": float(np.median(array)),
        "p99": float(np.percentile(array, 99)),
        "max": float(array.max()),
    }


def link_metrics(log, config: HardwareConfig, control_period: float) -> dict:
    """The link figures of a bridge's LinkLog (milliseconds, wall clock); jitter against
    ``control_period`` (robot clock)."""
    period = control_period / config.real_time_rate
    jitter = [abs(dt - period) for dt in log.command_intervals]
    freeze = log.first_damping_after_freeze
    return {
        "real_time_rate": config.real_time_rate,
        "loop_latency_ms": _percentiles(log.latencies),
        "command_interval_ms": _percentiles(log.command_intervals),
        "command_jitter_ms": _percentiles(jitter),
        "commands_by_mode": dict(log.commands_by_mode),
        "damping_before_control": log.damping_before_control,
        "commands_rejected": log.commands_rejected,
        "nonfinite_torques": log.nonfinite_torques,
        "robot_side_damping_ticks": log.robot_side_damping_ticks,
        "states_sent": log.states_sent,
        "states_dropped": log.states_dropped,
        "garbage_sent": log.garbage_sent,
        "nan_sent": log.nan_sent,
        "freeze_started_s": log.freeze_started_robot,
        "damping_after_freeze_wall_ms": None if freeze is None else 1e3 * freeze[0],
        "damping_after_freeze_robot_ms": None if freeze is None else 1e3 * freeze[1],
    }
