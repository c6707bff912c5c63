"""The status vectors of the controller systems, by name (Drake ``namedview``).

A system that outputs one of these builds it with the view, and a system (or a metric,
or a test) that reads it reads the fields by name, never by index: ``WbcStatus(x).solved``,
not ``x[0]``. Each view's fields are its vector's layout, in order.
"""

from __future__ import annotations

from pydrake.common.containers import namedview

WbcStatus = namedview(
    "WbcStatus",
    [
        "solved",
        # 1.0 when the last tick's QP solve succeeded (its torques are the output), else 0.0
        # (the output holds the last good torques).
        "failed_solves",
        # failed solves so far
        "consecutive_failures",
        # failed solves since the last success
        "solve_time_s",
        # time the last tick's QP took [s]; 0 while inactive
        "slipping_feet",
        # stance feet the last tick found slipping and held instead of taking them as
        # rigid contacts (smartgait.control.wbc.SLIP_SPEED)
    ],
)
"""The whole-body controller's ``status`` output."""

StandUpStatus = namedview(
    "StandUpStatus",
    [
        "segment",
        # index of the plan segment under way (the number of segments once holding; -1
        # while a joint measurement is NaN)
        "progress",
        # progress in the segment, 0..1
        "holding",
        # 1.0 while the stand-up's last stage is done and its stance holds, the body
        # level (IMU roll and pitch within LEVEL_TOLERANCE) and still (gyroscope under
        # HOLD_STILL_RATE, every joint under JOINT_STILL_RATE); the supervisor hands over
        # to walking on this
        "clipped_joints",
        # joints whose PD torque would pass the actuator limit this tick
        "restarts_answered",
        # the ``restart`` count its plan answers (a restart is under way once it is up)
        "plan",
        # the stand-up's plan: PLAN_KINDS index (0 full, 1 direct)
        "stage",
        # index of the stage under way (0: the first plan; each touch-down or levelling
        # stage after it adds one)
        "levelling_stages",
        # levelling stages begun
        "roll",
        # body roll by the IMU [rad] (NaN while the IMU reads bad)
        "pitch",
        # body pitch by the IMU [rad] (NaN while the IMU reads bad)
        "stance_height",
        # the height it stands at above the mean foot contact [m]: nominal, or lower
        # where the downhill legs reach no higher
        "failed",
        # 1.0 once it cannot level the body (ground too steep for the legs, no ground
        # under a foot within reach, still tilted after the last levelling stage): it
        # holds the stance it has and never reports holding
    ],
)
"""The stand-up controller's ``status`` output."""

SupervisorStatus = namedview(
    "SupervisorStatus",
    [
        "mode",
        # ControllerMode (smartgait.control.supervisor)
        "time_in_mode_s",
        # time since the mode began, at the supervisor's last tick [s]
        "safety_events",
        # entries into a safe mode so far (STAND_STILL from walking, WBC_FALLBACK, DAMPING)
        "cause",
        # ModeCause of the last change of mode
        "fault_code",
        # the station's fault code (LinkFault) when the last safe mode began (0: none)
        "nonfinite_torques",
        # ticks whose chosen torque was not finite (damping went out instead)
        "restands",
        # stand-ups started again after damping
    ],
)
"""The supervisor's ``status`` output."""


AdaptorStatus = namedview(
    "AdaptorStatus",
    [
        "candidates",
        # leg-stage combinations the last decision evaluated (the allowable set, eq. 22)
        "best_code",
        # s*_c of eq. (23) as an integer: bit i set when leg i (robot's leg order) swings
        "lifts",
        # legs the last decision lifted (0 when it held: eq. 24 chose to wait)
        "cost",
        # J_s(s*_c), eq. (21) (NaN when holding was the only choice: nothing scored)
        "cost_wait",
        # J+_s(s*_c): the same lifts one prediction step later (eq. 24); = cost when s*_c
        # lifts nothing; NaN when holding was the only choice (nothing scored)
        "decision_time_s",
        # compute time the last decision took [s], summed over its ticks
        "decisions",
        # decisions so far
        "swing_cost_clamped",
        # decisions whose swing-cost query left the swing library's grid (clamped to it)
        "invalid_inputs",
        # decisions skipped (held) because an input was not finite
        "decision_ticks",
        # control ticks from the last decision's sample to its publication, both counted
    ],
)
"""The Gait Adaptor's ``status`` output."""


def column(samples, view, field: str):
    """One field of a logged vector by name: ``samples`` is (time, entries), e.g. a
    logger's data transposed; ``view`` the vector's namedview."""
    return samples[:, view.get_fields().index(field)]


def columns(samples, view, fields):
    """Several fields of a logged vector by name, as (time, len(fields)) columns."""
    names = view.get_fields()
    return samples[:, [names.index(field) for field in fields]]
