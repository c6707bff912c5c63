"""The State Estimator: body pose and twist from the IMU and stance-leg kinematics."""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RotationMatrix

from smartgait.geometry import GRAVITY, finite_or_zero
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

    The filter state is [position, velocity] (WCS, 6). Nothing couples the axes (the
    prediction and each measurement act on one axis, with independent noise), so it
    runs as three two-state filters [p_i, v_i] on scalars. Prediction integrates the world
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
        # Each axis's process noise: the acceleration noise through [dt^2 / 2, dt].
        self._q_pp = (0.5 * period * period * ACCEL_NOISE) ** 2
        self._q_pv = 0.5 * period**3 * ACCEL_NOISE**2
        self._q_vv = (period * ACCEL_NOISE) ** 2
        self._orientation = self.DeclareVectorInputPort("imu_orientation", 4)
        self._gyro = self.DeclareVectorInputPort("imu_angular_velocity", 3)
        self._accel = self.DeclareVectorInputPort("imu_acceleration", 3)
        self._q = self.DeclareVectorInputPort("joint_position", robot.num_joints)
        self._v = self.DeclareVectorInputPort("joint_velocity", robot.num_joints)
        self._rhythm = self.DeclareAbstractInputPort("rhythm", AbstractValue.Make(GaitRhythm()))
        self._estimate = self.DeclareDiscreteState(BODY_STATE_SIZE)
        # Filter covariance per axis [P_pp, P_pv, P_vv] (x, y, z), and footholds (3 per
        # leg, the foot centre at touch-down) with stance flags (1 per leg).
        self._covariance = self.DeclareDiscreteState(9)
        self._footholds = self.DeclareDiscreteState(4 * n_legs)
        self._reset = self.DeclareVectorInputPort("reset", 1)
        self._resets = self.DeclareDiscreteState(1)
        self.DeclareStateOutputPort("body_state", self._estimate)
        self.DeclareStateOutputPort("resets", self._resets)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    def _rotation(self, context) -> RotationMatrix:
        return RotationMatrix(self._attitude(context)[0])

    def _attitude(self, context) -> tuple[np.ndarray, list]:
        """(R 3x3, unit quaternion [w, x, y, z] with w >= 0) of the IMU's orientation,
        the identity if it is not a usable quaternion; on scalars (every tick)."""
        w, x, y, z = self._orientation.Eval(context).tolist()
        norm = math.sqrt(w * w + x * x + y * y + z * z)
        if not math.isfinite(norm) or norm < 1e-6:
            return np.eye(3), [1.0, 0.0, 0.0, 0.0]
        if w < 0:  # the same rotation, with Drake's canonical sign
            norm = -norm
        w, x, y, z = w / norm, x / norm, y / norm, z / norm
        R = np.array(
            (
                1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
                2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
            )
        ).reshape(3, 3)  # fmt: skip
        return R, [w, x, y, z]

    @staticmethod
    def _correct(x: list, P: list, axis: int, of_position: bool, z: float, r: float):
        """Kalman update, in place, of axis ``axis``'s [p, v] (``x[axis]``,
        ``x[3 + axis]``; covariance row ``P[axis]`` = [P_pp, P_pv, P_vv]) by a measurement
        ``z`` of its position (``of_position``) or its velocity, noise variance ``r``."""
        pp, pv, vv = P[axis]
        if of_position:  # H = [1, 0]
            s = pp + r
            k_p, k_v = pp / s, pv / s
            innovation = z - x[axis]
            P[axis] = [pp - k_p * pp, pv - k_p * pv, vv - k_v * pv]
        else:  # H = [0, 1]
            s = vv + r
            k_p, k_v = pv / s, vv / s
            innovation = z - x[3 + axis]
            P[axis] = [pp - k_p * pv, pv - k_p * vv, vv - k_v * vv]
        x[axis] += k_p * innovation
        x[3 + axis] += k_v * innovation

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
        discrete_state.set_value(self._covariance, np.tile([1e-4, 0.0, 1e-4], 3))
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
        # Per axis [P_pp, P_pv, P_vv], as lists: the filter runs on Python floats.
        covariance = context.get_discrete_state(self._covariance).get_value().reshape(3, 3).tolist()
        holds = context.get_discrete_state(self._footholds).get_value().reshape(-1, 4).copy()
        Rm, wxyz = self._attitude(context)
        gyro, accel = self._gyro.Eval(context), self._accel.Eval(context)
        q = self._q.Eval(context)
        qd = self._v.Eval(context)
        # One finiteness check of everything read (a NaN or an infinity stays in a sum).
        imu_finite = math.isfinite(gyro.sum() + accel.sum())
        legs_finite = math.isfinite(q.sum() + qd.sum())
        if not imu_finite:
            gyro, accel = finite_or_zero(gyro), finite_or_zero(accel)
        omega = Rm @ gyro
        rhythm: GaitRhythm = self._rhythm.Eval(context)
        dt = self._dt

        # Predict, axis by axis: x = [p_x, p_y, p_z, v_x, v_y, v_z].
        a_world = (Rm @ accel + GRAVITY).tolist()
        x = x_prev[[0, 1, 2, 7, 8, 9]].tolist()
        for axis in range(3):
            a = a_world[axis]
            x[axis] += x[3 + axis] * dt + 0.5 * a * dt * dt
            x[3 + axis] += a * dt
            pp, pv, vv = covariance[axis]
            covariance[axis] = [
                pp + 2 * dt * pv + dt * dt * vv + self._q_pp,
                pv + dt * vv + self._q_pv,
                vv + self._q_vv,
            ]

        # Correct with the stance legs, if every reading is finite. Each stance leg
        # measures the body velocity (3) and height (1) with the same model and noise, so
        # their mean with the noise divided by their number is the same update as all of
        # them one by one (the information adds up).
        if legs_finite:
            stance = rhythm.stance_mask(robot.leg_names) if rhythm.legs else self._all_legs
            feet, v_rel = self._kinematics.feet_and_rolling_velocities(q, qd, Rm.T @ self._down)
            r_world = feet @ Rm.T
            touched = stance & (holds[:, 3] < 0.5)  # touched down: record the foothold
            if touched.any():
                holds[touched, 0] = x[0] + r_world[touched, 0]
                holds[touched, 1] = x[1] + r_world[touched, 1]
                holds[touched, 2] = robot.params.foot_radius  # flat ground: see the docstring
            holds[:, 3] = stance
            count = int(stance.sum())
            if count:
                # The foot sphere rolls: the shank's point at the ground contact is the
                # one at rest, not the sphere's centre: v = -w x (R r_c) - R v_c. The
                # stance legs' mean as one weighted sum: w x r for every row is r @ W^T
                # with W the cross-product matrix of w.
                wx, wy, wz = omega.tolist()
                W_T = np.array((0.0, wz, -wy, -wz, 0.0, wx, wy, -wx, 0.0)).reshape(3, 3)
                mean = stance / count
                velocity = (-(mean @ (r_world + self._down)) @ W_T - (mean @ v_rel) @ Rm.T).tolist()
                height = float(mean @ (holds[:, 2] - r_world[:, 2]))
                for axis in range(3):
                    self._correct(
                        x, covariance, axis, False, velocity[axis], VELOCITY_NOISE**2 / count
                    )
                self._correct(x, covariance, 2, True, height, HEIGHT_NOISE**2 / count)
        estimate = np.array([*x[:3], *wxyz, *x[3:], *omega])
        discrete_state.set_value(self._estimate, estimate)
        discrete_state.set_value(self._covariance, [*covariance[0], *covariance[1], *covariance[2]])
        discrete_state.set_value(self._footholds, holds.ravel())
