"""The State Estimator: body pose and twist from the IMU and stance-leg kinematics."""

from __future__ import annotations

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.common.value import AbstractValue
from pydrake.math import RotationMatrix

from smartgait.geometry import GRAVITY, cross_rows, finite_or_zero
from smartgait.messages import BODY_STATE_SIZE, GaitRhythm
from smartgait.robot.all_legs import AllLegsKinematics
from smartgait.robot.description import RobotDescription
from smartgait.timing import TimedLeafSystem

ACCEL_NOISE = 1.0  # process noise of the accelerometer-driven prediction [m/s^2]
VELOCITY_NOISE = 0.08  # leg-odometry velocity measurement, per axis [m/s]
HEIGHT_NOISE = 0.005  # stance-foot height measurement [m]


class StateEstimator(TimedLeafSystem):
    """Orientation and angular velocity from the IMU; body position and velocity from a
    Kalman filter that predicts with the accelerometer and corrects with the stance legs.

    The filter state is [position, velocity] (WCS, 6). Prediction integrates the world
    acceleration R a_imu + g. Each stance leg (per the gait rhythm) gives two
    measurements. Velocity: the shank's material point at the ground contact is at rest
    (the foot sphere rolls, so its centre is not), which gives
    v = -w x (R r_c) - R v_c(q, q_dot), r_c the contact point and v_c its velocity relative
    to the body. Height: the foot centre stands at the foot radius above flat ground,
    so p_z = r_foot - (R r)_z; terrain that is not flat needs a terrain height here.
    Horizontal position is the integral of the velocity (odometry): it drifts, slowly;
    height and velocity do not.

    The estimate's frame is the start-up odometry frame: yaw from the IMU, x = y = 0 where
    the robot started. No ground truth enters. When the optional ``reset`` counter goes
    up (the safety supervisor, after a re-stand: the legs' odometry meant nothing while
    the robot lay in damping) the filter starts again as at start-up, at rest, keeping
    its horizontal position; ``resets`` counts the resets done, for the systems that
    must re-anchor on the new estimate.

    ::

                                 +----------------+
        imu_orientation (4) ---->|                |
        imu_angular_velocity (3)>|                |
        imu_acceleration (3) --->| StateEstimator |--> body_state (13)
        joint_position (18) ---->|                |    [p, quat wxyz, v, w], WCS
        joint_velocity (18) ---->|                |
        rhythm ----------------->|                |--> resets (1)
        reset (1, optional) ---->|                |
                                 +----------------+
    """

    def __init__(self, robot: RobotDescription, period: float):
        super().__init__()
        self.set_name("state_estimator")
        self.robot = robot
        self._dt = period
        n_legs = len(robot.leg_names)
        self._kinematics = AllLegsKinematics(robot)
        self._all_legs = np.ones(n_legs, bool)
        self._down = np.array([0.0, 0.0, -robot.params.foot_radius])
        # The filter's constant matrices: transition, process noise, measurement model
        # (velocity rows, then height) and one leg's measurement noise.
        self._F = np.eye(6)
        self._F[:3, 3:] = np.eye(3) * period
        G = np.vstack([0.5 * period * period * np.eye(3), period * np.eye(3)])
        self._Q = G @ G.T * ACCEL_NOISE**2
        self._H = np.zeros((4, 6))
        self._H[:3, 3:] = np.eye(3)
        self._H[3, 2] = 1.0
        self._R = np.diag([VELOCITY_NOISE**2] * 3 + [HEIGHT_NOISE**2])
        self._orientation = self.DeclareVectorInputPort("imu_orientation", 4)
        self._gyro = self.DeclareVectorInputPort("imu_angular_velocity", 3)
        self._accel = self.DeclareVectorInputPort("imu_acceleration", 3)
        self._q = self.DeclareVectorInputPort("joint_position", robot.num_joints)
        self._v = self.DeclareVectorInputPort("joint_velocity", robot.num_joints)
        self._rhythm = self.DeclareAbstractInputPort("rhythm", AbstractValue.Make(GaitRhythm()))
        self._estimate = self.DeclareDiscreteState(BODY_STATE_SIZE)
        # Filter covariance (6x6) and footholds (3 per leg, the foot centre at touch-down)
        # with stance flags (1 per leg).
        self._covariance = self.DeclareDiscreteState(36)
        self._footholds = self.DeclareDiscreteState(4 * n_legs)
        self._reset = self.DeclareVectorInputPort("reset", 1)
        self._resets = self.DeclareDiscreteState(1)
        self.DeclareStateOutputPort("body_state", self._estimate)
        self.DeclareStateOutputPort("resets", self._resets)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    def _rotation(self, context) -> RotationMatrix:
        q = np.asarray(self._orientation.Eval(context), float)
        norm = np.linalg.norm(q)
        if not np.isfinite(norm) or norm < 1e-6:
            return RotationMatrix()
        return RotationMatrix(Quaternion(q / norm))

    def _initialize(self, context, discrete_state, xy=None) -> None:
        """Start-up (``xy`` None: at the origin) or a reset (at ``xy``)."""
        R = self._rotation(context)
        feet = self.robot.feet_bcs(np.nan_to_num(self._q.Eval(context)))
        heights = [self.robot.params.foot_radius - (R @ r)[2] for r in feet.values()]
        if xy is None:
            # Start on flat ground, maybe lying with legs lifted: the lowest foot stands
            # at the foot radius.
            position = np.array([0.0, 0.0, max(heights)])
        else:
            # After a re-stand every foot is down: the height every stance leg will
            # measure (their median, in case one is not quite down), so the first
            # corrections find nothing to correct and no velocity appears from nothing.
            position = np.array([*xy, float(np.median(heights))])
        estimate = np.concatenate([position, R.ToQuaternion().wxyz(), np.zeros(6)])
        discrete_state.set_value(self._estimate, estimate)
        discrete_state.set_value(self._covariance, (np.eye(6) * 1e-4).flatten())
        holds = []
        for leg in self.robot.leg_names:
            foothold = position + R @ feet[leg]
            foothold[2] = self.robot.params.foot_radius
            holds += [*foothold, 1.0]
        discrete_state.set_value(self._footholds, np.array(holds))

    def _update(self, context, discrete_state) -> None:
        robot = self.robot
        x_prev = context.get_discrete_state(self._estimate).get_value()
        resets = context.get_discrete_state(self._resets).get_value()[0]
        if self._reset.HasValue(context) and self._reset.Eval(context)[0] > resets:
            self._initialize(context, discrete_state, xy=x_prev[:2])
            discrete_state.set_value(self._resets, [resets + 1.0])
            return
        P = context.get_discrete_state(self._covariance).get_value().reshape(6, 6)
        holds = context.get_discrete_state(self._footholds).get_value().reshape(-1, 4).copy()
        R = self._rotation(context)
        Rm = R.matrix()
        omega = Rm @ finite_or_zero(self._gyro.Eval(context))
        accel = finite_or_zero(self._accel.Eval(context))
        q = self._q.Eval(context)
        qd = self._v.Eval(context)
        rhythm: GaitRhythm = self._rhythm.Eval(context)
        dt = self._dt

        # Predict.
        x = x_prev[[0, 1, 2, 7, 8, 9]].copy()
        a_world = Rm @ accel + GRAVITY
        x = self._F @ x + np.concatenate([0.5 * dt * dt * a_world, dt * a_world])
        P = self._F @ P @ self._F.T + self._Q

        # Correct with the stance legs, if every reading is finite. Each stance leg
        # measures the body velocity (3) and height (1) with the same model and noise, so
        # their mean with the noise divided by their number is the same update as all of
        # them stacked (the information adds up), at a 4x4 solve instead of 24x24.
        if np.all(np.isfinite(q)) and np.all(np.isfinite(qd)):
            stance = rhythm.stance_mask(robot.leg_names) if rhythm.legs else self._all_legs
            r_world = self._kinematics.feet_bcs(q) @ Rm.T
            touched = stance & (holds[:, 3] < 0.5)  # touched down: record the foothold
            holds[touched, :2] = x[:2] + r_world[touched, :2]
            holds[touched, 2] = robot.params.foot_radius  # flat ground: see the docstring
            holds[:, 3] = stance
            count = int(np.count_nonzero(stance))
            if count:
                # The foot sphere rolls: the shank's point at the ground contact is the
                # one at rest, not the sphere's centre.
                v_rel = self._kinematics.rolling_point_velocities(q, qd, Rm.T @ self._down)
                v_legs = -cross_rows(omega, r_world + self._down) - v_rel @ Rm.T
                z = np.empty(4)
                z[:3] = v_legs[stance].mean(axis=0)
                z[3] = np.mean(holds[stance, 2] - r_world[stance, 2])
                H = self._H
                S = H @ P @ H.T + self._R / count
                K = np.linalg.solve(S, H @ P).T
                x = x + K @ (z - H @ x)
                P = (np.eye(6) - K @ H) @ P
        P = 0.5 * (P + P.T)
        estimate = np.concatenate([x[:3], R.ToQuaternion().wxyz(), x[3:], omega])
        discrete_state.set_value(self._estimate, estimate)
        discrete_state.set_value(self._covariance, P.flatten())
        discrete_state.set_value(self._footholds, holds.flatten())
