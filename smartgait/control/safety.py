"""The controller's safety mode: stand still, then damping, on a fault; resume when healthy."""

from __future__ import annotations

import enum

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from smartgait.scenario import SafetyConfig

HOLD_BEFORE_RESUME = 0.1
"""After a re-stand, the stand-up holds the stance this long before walking resumes [s]."""
SAFETY_STATUS_SIZE = 4
"""safety_status = [mode (SafetyMode), seconds in the mode, safety events so far (entries
into a safe mode), the station fault code that caused the last one (-1: a stale command)]."""


class SafetyMode(enum.IntEnum):
    NORMAL = 0
    STAND_STILL = 1
    """Walking stops: the command goes to zero and the legs come down; the joints are
    still controlled."""
    DAMPING = 2
    """Every joint gets damping only: the link cannot be trusted for control."""
    RECOVERING = 3
    """Healthy again after damping: the stand-up brings the robot back to its stance."""


class SafetySupervisor(LeafSystem):
    """Decides, every ``period``, whether the controller's torques go to the robot.

    A station fault (``station_fault`` > 0) or a stale velocity command
    (``command_fresh`` < 0.5) stops walking (STAND_STILL: ``walk_enable`` goes to 0, the
    command source brings the command to zero and the scheduler sets the legs down). A
    station fault that lasts ``damping_delay`` turns that into DAMPING (the link itself
    already sends damping while its state is stale). Once everything has been healthy
    for ``resume_delay``: from STAND_STILL, walking resumes; from DAMPING, the stand-up
    runs again from the current joints (RECOVERING, ``standup_restart`` counts up) and
    walking resumes when it has held the stance for HOLD_BEFORE_RESUME.

    ::

                                    +------------------+
        station_fault (1) --------->|                  |--> joint_torque_commanded (n)
        command_fresh (1) --------->|                  |--> walk_enable (1)
        joint_velocity (n) -------->| SafetySupervisor |--> stand (1)
        torque (n) ---------------->|                  |--> standup_restart (1)
        standup_torque (n) -------->|                  |--> safety_status (4)
        standup_status (4) -------->|                  |
                                    +------------------+

    ``stand`` is ``1 - walk_enable``, for the gait scheduler. ``torque`` is the
    controller's normal output (stand-up, then walking);
    ``standup_torque`` and ``standup_status`` come straight from the StandUpController.
    """

    def __init__(self, num_joints: int, period: float, config: SafetyConfig, damping_gain: float):
        super().__init__()
        self.set_name("safety_supervisor")
        self._config = config
        self._kd = damping_gain
        self._fault = self.DeclareVectorInputPort("station_fault", 1)
        self._fresh = self.DeclareVectorInputPort("command_fresh", 1)
        self._v = self.DeclareVectorInputPort("joint_velocity", num_joints)
        self._torque = self.DeclareVectorInputPort("torque", num_joints)
        self._standup_torque = self.DeclareVectorInputPort("standup_torque", num_joints)
        self._standup_status = self.DeclareVectorInputPort("standup_status", 4)
        # [mode, mode since, events, cause, unhealthy since, healthy since, restarts,
        #  holding since]
        self._state = self.DeclareDiscreteState(
            np.array([0.0, 0.0, 0.0, 0.0, np.nan, 0.0, 0.0, np.nan])
        )
        self.DeclareVectorOutputPort(
            "joint_torque_commanded", BasicVector(num_joints), self._calc_torque
        )
        # Outputs from the state only, never the inputs: no loop through the command source.
        flags = {
            "walk_enable": lambda x: [1.0 if x[0] == SafetyMode.NORMAL else 0.0],
            "stand": lambda x: [0.0 if x[0] == SafetyMode.NORMAL else 1.0],
            "standup_restart": lambda x: [x[6]],
        }
        for name, read in flags.items():
            self.DeclareVectorOutputPort(
                name,
                BasicVector(1),
                lambda context, output, read=read: output.SetFromVector(
                    read(context.get_discrete_state(self._state).get_value())
                ),
                prerequisites_of_calc={self.xd_ticket()},
            )
        self.DeclareVectorOutputPort(
            "safety_status",
            BasicVector(SAFETY_STATUS_SIZE),
            self._calc_status,
            prerequisites_of_calc={self.xd_ticket(), self.time_ticket()},
        )
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    def _mode(self, context) -> SafetyMode:
        return SafetyMode(int(context.get_discrete_state(self._state).get_value()[0]))

    def _update(self, context, discrete_state) -> None:
        t = context.get_time()
        mode, since, events, cause, unhealthy, healthy, restarts, holding = (
            context.get_discrete_state(self._state).get_value()
        )
        mode = SafetyMode(int(mode))
        fault = float(self._fault.Eval(context)[0])
        fresh = float(self._fresh.Eval(context)[0]) > 0.5
        station_ok = fault == 0.0
        if station_ok and fresh:
            unhealthy = np.nan
            healthy = healthy if np.isfinite(healthy) else t
        else:
            healthy = np.nan
            if station_ok:
                unhealthy = np.nan  # a stale command alone never leads to damping
            else:
                unhealthy = unhealthy if np.isfinite(unhealthy) else t
        healthy_for = t - healthy if np.isfinite(healthy) else -1.0
        new = mode
        if mode == SafetyMode.NORMAL and not (station_ok and fresh):
            new = SafetyMode.STAND_STILL
            events += 1
            cause = fault if not station_ok else -1.0
        elif mode == SafetyMode.STAND_STILL:
            if np.isfinite(unhealthy) and t - unhealthy >= self._config.damping_delay:
                new = SafetyMode.DAMPING
                cause = fault
            elif healthy_for >= self._config.resume_delay:
                new = SafetyMode.NORMAL
        elif mode == SafetyMode.DAMPING:
            if healthy_for >= self._config.resume_delay:
                new = SafetyMode.RECOVERING
                restarts += 1
                holding = np.nan
        elif mode == SafetyMode.RECOVERING:
            if not station_ok:
                new = SafetyMode.DAMPING
                events += 1
                cause = fault
            elif self._standup_status.Eval(context)[2] > 0.5:
                holding = holding if np.isfinite(holding) else t
                if t - holding >= HOLD_BEFORE_RESUME:
                    # Back to the walking controller, standing still until the command is
                    # fresh (it is, or RECOVERING would not have begun) for resume_delay.
                    new = SafetyMode.STAND_STILL
                    healthy = t
            else:
                holding = np.nan  # the old plan's hold, or the new plan still rising
        if new != mode:
            since = t
        discrete_state.set_value(
            self._state,
            np.array([float(new), since, events, cause, unhealthy, healthy, restarts, holding]),
        )

    def _calc_torque(self, context, output) -> None:
        mode = self._mode(context)
        if mode == SafetyMode.DAMPING:
            v = np.nan_to_num(self._v.Eval(context))
            output.SetFromVector(-self._kd * v)
        elif mode == SafetyMode.RECOVERING:
            output.SetFromVector(self._standup_torque.Eval(context))
        else:
            output.SetFromVector(self._torque.Eval(context))

    def _calc_status(self, context, output) -> None:
        mode, since, events, cause = context.get_discrete_state(self._state).get_value()[:4]
        output.SetFromVector([mode, context.get_time() - since, events, cause])
