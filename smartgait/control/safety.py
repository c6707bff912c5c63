"""The controller's safety mode: stand still, then damping, on a fault; resume when healthy."""

from __future__ import annotations

import enum

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from smartgait.scenario import SafetyConfig

HOLD_BEFORE_RESUME = 0.2
"""After a re-stand, the stand-up holds the stance, with the body still, this long before
the walking controller takes the joints again [s]..."""
STILL_RATE = 0.3
"""...still: the gyroscope reads less than this [rad/s] (the IMU, not leg odometry, which
means nothing until the estimator starts again)."""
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
    command source brings the command to zero and the scheduler sets the legs down). When
    the station has been at fault for ``damping_delay`` (counted leakily: healthy time
    drains it, so an intermittent fault adds up) that turns into DAMPING (the link itself
    already sends damping while its state is stale). Once everything has been healthy
    for ``resume_delay``: from STAND_STILL, walking resumes; from DAMPING, the stand-up
    runs again from the current joints (RECOVERING, ``standup_restart`` counts up) and
    walking resumes when it has held the stance, the body still, for HOLD_BEFORE_RESUME,
    after ``walking_reset`` has counted up to start the estimator (and through it the
    body planner and scheduler) again from the stance.

    ::

                                    +------------------+
        station_fault (1) --------->|                  |--> joint_torque_commanded (n)
        command_fresh (1) --------->|                  |--> walk_enable (1)
        joint_velocity (n) -------->| SafetySupervisor |--> stand (1)
        torque (n) ---------------->|                  |--> wbc_active (1)
        standup_torque (n) -------->|                  |--> standup_restart (1)
        standup_status (4) -------->|                  |--> walking_reset (1)
        imu_angular_velocity (3) -->|                  |--> safety_status (4)
                                    +------------------+

    ``stand`` is ``1 - walk_enable``, for the gait scheduler; ``wbc_active`` is 0 while
    the whole-body controller's torques are not used (DAMPING, RECOVERING). ``torque`` is
    the controller's normal output (stand-up, then walking); ``standup_torque`` and
    ``standup_status`` come straight from the StandUpController.
    """

    def __init__(
        self,
        effort_limits: np.ndarray,
        period: float,
        config: SafetyConfig,
        damping_gain: float,
    ):
        super().__init__()
        self.set_name("safety_supervisor")
        self._limits = np.asarray(effort_limits, float)
        num_joints = len(self._limits)
        self._config = config
        self._kd = damping_gain
        self._fault = self.DeclareVectorInputPort("station_fault", 1)
        self._fresh = self.DeclareVectorInputPort("command_fresh", 1)
        self._v = self.DeclareVectorInputPort("joint_velocity", num_joints)
        self._torque = self.DeclareVectorInputPort("torque", num_joints)
        self._standup_torque = self.DeclareVectorInputPort("standup_torque", num_joints)
        self._standup_status = self.DeclareVectorInputPort("standup_status", 4)
        self._gyro = self.DeclareVectorInputPort("imu_angular_velocity", 3)
        self._period = period
        # [mode, mode since, events, cause, station fault time, healthy since, restarts,
        #  holding since, walking resets]
        self._state = self.DeclareDiscreteState(
            np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, np.nan, 0.0])
        )
        self.DeclareVectorOutputPort(
            "joint_torque_commanded", BasicVector(num_joints), self._calc_torque
        )
        # Outputs from the state only, never the inputs: no loop through the command source.
        flags = {
            "walk_enable": lambda x: [1.0 if x[0] == SafetyMode.NORMAL else 0.0],
            "stand": lambda x: [0.0 if x[0] == SafetyMode.NORMAL else 1.0],
            "wbc_active": lambda x: [
                1.0 if x[0] in (SafetyMode.NORMAL, SafetyMode.STAND_STILL) else 0.0
            ],
            "standup_restart": lambda x: [x[6]],
            "walking_reset": lambda x: [x[8]],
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
        mode, since, events, cause, fault_time, healthy, restarts, holding, resets = (
            context.get_discrete_state(self._state).get_value()
        )
        mode = SafetyMode(int(mode))
        fault = float(self._fault.Eval(context)[0])
        fresh = float(self._fresh.Eval(context)[0]) > 0.5
        station_ok = fault == 0.0
        if station_ok and fresh:
            healthy = healthy if np.isfinite(healthy) else t
        else:
            healthy = np.nan
        healthy_for = t - healthy if np.isfinite(healthy) else -1.0
        # Station fault time, leaky: it grows while the station is at fault and drains as
        # fast while it is healthy, so a fault that comes and goes (a noisy line) still
        # adds up to damping, while one short fault does not.
        dt = self._period
        fault_time = max(fault_time + (-dt if station_ok else dt), 0.0)
        new = mode
        if mode == SafetyMode.NORMAL and not (station_ok and fresh):
            new = SafetyMode.STAND_STILL
            events += 1
            cause = fault if not station_ok else -1.0
        elif mode == SafetyMode.STAND_STILL:
            if fault_time >= self._config.damping_delay - 1e-9:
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
            elif self._standup_status.Eval(context)[2] > 0.5 and self._still(context):
                holding = holding if np.isfinite(holding) else t
                if t - holding >= HOLD_BEFORE_RESUME:
                    # Back to the walking controller, standing still until the command is
                    # fresh (it is, or RECOVERING would not have begun) for resume_delay.
                    new = SafetyMode.STAND_STILL
                    healthy = t
                    resets += 1  # the estimator starts again: odometry meant nothing
            else:
                # The old plan's hold, the new plan still rising, or the body still moving.
                holding = np.nan
        if new != mode:
            since = t
        discrete_state.set_value(
            self._state,
            np.array(
                [float(new), since, events, cause, fault_time, healthy, restarts, holding, resets]
            ),
        )

    def _still(self, context) -> bool:
        w = self._gyro.Eval(context)
        return bool(np.all(np.isfinite(w)) and np.linalg.norm(w) < STILL_RATE)

    def _calc_torque(self, context, output) -> None:
        mode = self._mode(context)
        if mode == SafetyMode.DAMPING:
            v = np.nan_to_num(self._v.Eval(context))
            # A falling robot's joints can be fast: the drivers' limit holds for damping too.
            output.SetFromVector(np.clip(-self._kd * v, -self._limits, self._limits))
        elif mode == SafetyMode.RECOVERING:
            output.SetFromVector(self._standup_torque.Eval(context))
        else:
            output.SetFromVector(self._torque.Eval(context))

    def _calc_status(self, context, output) -> None:
        mode, since, events, cause = context.get_discrete_state(self._state).get_value()[:4]
        output.SetFromVector([mode, context.get_time() - since, events, cause])
