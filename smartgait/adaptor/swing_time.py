"""Per-leg swing times from the body's balance: eqs. (17)-(20) of the paper.

    T*_sw,i = T_sw - dt*_i,                dt*_i = clip(dt_i, 0, dt_max)        (17)
    B w_dot = K_P R^T log(R_d R^T) + K_D (B w_d - B w)                          (18)
    B n     = [B v_x / |v|, B v_y / |v|, 1]^T                                    (19)
    dt_i    = (B l_i x B n) . B w_dot                                            (20)

T_sw is module B's benchmark, (1 - duty) T for the period and duty in force. When the
body tips to one side (or lags its attitude target), the attitude correction w_dot of
the PD law (18) points to right it, and the legs whose lever l_i x n lines up with it
(the legs on the side it tips to) get a shorter swing: they land early and push back.
Legs on the other side would get a negative dt_i, clipped to 0: a swing is never made
longer than the benchmark, since a late foot helps no one.

Beyond the paper, a floor: a swing is shortened only as far as its foot's mean speed
over the step stays within MAX_SWING_SPEED (``speed_limited``). A long step shortened by
eq. (20), across a trench's strip, was a foot driven at 2.5 m/s: it landed up to 7 cm
short of its foothold, and its leg's reaction took the torques the stance legs needed.

Pure numpy on small arrays, no Drake: the Gait Adaptor calls it every decision.
"""

from __future__ import annotations

import math

import numpy as np

DEFAULT_KP = (4.0, 4.0, 1.0)
"""K_P of eq. (18) [s / (m rad)], roll, pitch, yaw (BCS). The paper gives no values. The
product with the lever (about 0.2 m for LittleStrong's feet) is the time a swing is
shortened per radian of attitude error: 4 x 0.2 = 0.8 s/rad, so 0.1 rad of roll takes
0.08 s off the swing (about 0.4 of a 0.2 s swing, the default cap). Yaw errors do not
topple the body; they count for a quarter."""
DEFAULT_KD = (0.8, 0.8, 0.2)
"""K_D of eq. (18) [s^2 / (m rad)]: K_D / K_P = 0.2 s, so a tipping rate counts as the
attitude error it would make in 0.2 s (about one swing): the swing lands before it."""
DEFAULT_MAX_SHORTENING = 0.4
"""dt_max of eq. (17) as a share of the benchmark T_sw: a swing keeps at least 60% of
its time, so the swing curves (built for T_sw) are not driven far faster than planned.
A share rather than seconds keeps one value right for every period and speed."""
MAX_SWING_SPEED = 1.5
"""[m/s] The fastest mean foot speed over a step that eq. (20)'s shortening may ask for:
a 0.25 m step at 0.4 m/s takes 0.17 s (the benchmark swing is 0.21 s, so walking on
flat ground keeps most of its shortening), a 0.4 m step across a trench's strip keeps
its full benchmark swing."""
DEFAULT_DIRECTION_SPEED = 0.05
"""[m/s] Below this commanded speed the horizontal part of eq. (19)'s n fades out."""


def rotation_log(R: np.ndarray) -> np.ndarray:
    """The rotation vector (axis x angle, angle in [0, pi]) of a 3x3 rotation matrix:
    the log of eq. (18) mapping SO(3) to R^3."""
    cos_angle = min(max(0.5 * (float(R[0, 0] + R[1, 1] + R[2, 2]) - 1.0), -1.0), 1.0)
    angle = math.acos(cos_angle)
    skew = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if angle < 1e-6:
        return 0.5 * skew  # angle / (2 sin angle) -> 1/2
    if math.pi - angle > 1e-4:
        return skew * (angle / (2.0 * math.sin(angle)))
    # Near pi the skew part vanishes: the axis from the diagonal of
    # R = cos(angle) I + sin(angle) [a]x + (1 - cos(angle)) a a^T, its signs from row k of
    # the symmetric part (R + R^T)_k ~ 2 (1 - cos(angle)) a_k a, the overall sign from
    # the skew part (2 sin(angle) a).
    axis = np.sqrt(np.maximum((np.diag(R) - cos_angle) / (1.0 - cos_angle), 0.0))
    k = int(np.argmax(axis))
    signs = np.where(R[k] + R[:, k] < 0.0, -1.0, 1.0)
    signs[k] = 1.0
    axis = axis * signs
    if float(skew @ axis) < 0.0:
        axis = -axis
    return angle * axis


def _positive_triple(value, name: str) -> np.ndarray:
    array = np.asarray(value, float)
    if array.shape != (3,) or not np.all(np.isfinite(array)) or np.any(array <= 0):
        raise ValueError(
            f"{name} = {value!r}: must be 3 finite numbers > 0 (the diagonal of a "
            "positive definite matrix, eq. 18)"
        )
    return array


class SwingTimeAdjuster:
    """Eqs. (17)-(20): the attitude correction and each leg's swing time.

    Args:
        kp: diagonal of K_P (roll, pitch, yaw, BCS) [s / (m rad)], each > 0.
        kd: diagonal of K_D [s^2 / (m rad)], each > 0.
        max_shortening: dt_max as a share of T_sw, in [0, 1).
        direction_speed: [m/s] > 0; the zero-speed rule of eq. (19), see ``direction``.

    Raises:
        ValueError: an argument outside the ranges above, naming it and its limit.
    """

    def __init__(
        self,
        kp=DEFAULT_KP,
        kd=DEFAULT_KD,
        max_shortening: float = DEFAULT_MAX_SHORTENING,
        direction_speed: float = DEFAULT_DIRECTION_SPEED,
    ):
        self.kp = _positive_triple(kp, "kp")
        self.kd = _positive_triple(kd, "kd")
        if not (math.isfinite(max_shortening) and 0.0 <= max_shortening < 1.0):
            raise ValueError(
                f"max_shortening = {max_shortening!r}: must be in [0, 1) (a share of T_sw; "
                "1 would allow a swing of zero time)"
            )
        if not (math.isfinite(direction_speed) and direction_speed > 0.0):
            raise ValueError(f"direction_speed = {direction_speed!r} m/s: must be > 0")
        self.max_shortening = float(max_shortening)
        self.direction_speed = float(direction_speed)

    def correction(
        self,
        R: np.ndarray,
        omega: np.ndarray,
        R_desired: np.ndarray,
        omega_desired: np.ndarray,
    ) -> np.ndarray:
        """Eq. (18): the attitude correction vector B w_dot (BCS).

        Args:
            R, R_desired: the estimated and target body orientations (3x3, BCS to WCS).
            omega, omega_desired: the estimated and target angular velocities, WCS
                [rad/s] (as the estimator and the body planner give them).
        """
        R = np.asarray(R, float)
        error_wcs = rotation_log(np.asarray(R_desired, float) @ R.T)  # log(R_d R^T)
        rate_error_bcs = R.T @ (np.asarray(omega_desired, float) - np.asarray(omega, float))
        return self.kp * (R.T @ error_wcs) + self.kd * rate_error_bcs

    def direction(self, velocity_bcs) -> np.ndarray:
        """Eq. (19): the generalized target velocity direction B n.

        Eq. (19) divides by |v| and is undefined at rest. Here the horizontal part is
        v_xy / max(|v_xy|, direction_speed): eq. (19) itself at or above that speed, and
        below it shrinking linearly to zero, so n is continuous through rest and
        n = [0, 0, 1] there. Then l_i x n = [l_y, -l_x, 0] and eq. (20) is the feet's
        plain roll/pitch lever: standing still, a body tipping to the right shortens the
        right legs' swings, a body pitching nose down the front legs'.
        """
        vx, vy = float(velocity_bcs[0]), float(velocity_bcs[1])
        scale = 1.0 / max(math.hypot(vx, vy), self.direction_speed)
        return np.array([vx * scale, vy * scale, 1.0])

    def adjustments(
        self, feet_bcs: np.ndarray, correction: np.ndarray, direction: np.ndarray, swing_time
    ) -> np.ndarray:
        """Eqs. (20) and (17): dt*_i for every leg [s], clipped to [0, dt_max].

        Args:
            feet_bcs: (legs, 3) leg tips B l_i [m].
            correction: B w_dot of eq. (18).
            direction: B n of eq. (19).
            swing_time: the benchmark T_sw [s] (dt_max = max_shortening T_sw).
        """
        # (l x n) . w_dot = l . (n x w_dot): one cross product of two 3-vectors, not six.
        n, w = direction, correction
        n_cross_w = np.array(
            [n[1] * w[2] - n[2] * w[1], n[2] * w[0] - n[0] * w[2], n[0] * w[1] - n[1] * w[0]]
        )
        dt = np.asarray(feet_bcs, float) @ n_cross_w
        return np.clip(dt, 0.0, self.max_shortening * float(swing_time))

    def swing_times(
        self,
        swing_time: float,
        feet_bcs: np.ndarray,
        R: np.ndarray,
        omega: np.ndarray,
        R_desired: np.ndarray,
        omega_desired: np.ndarray,
        velocity_bcs,
    ) -> np.ndarray:
        """Eq. (17): T*_sw,i for every leg [s] (legs,)."""
        correction = self.correction(R, omega, R_desired, omega_desired)
        dt = self.adjustments(feet_bcs, correction, self.direction(velocity_bcs), swing_time)
        return float(swing_time) - dt


def speed_limited(
    swing_times: np.ndarray,
    steps: np.ndarray,
    benchmark: float,
    max_speed: float = MAX_SWING_SPEED,
) -> np.ndarray:
    """T*_sw,i no shorter than the step over ``max_speed`` [m/s] (the foot's mean speed
    within it), and never longer than the ``benchmark`` T_sw: a shortening eq. (20)
    asked for is undone only as far as the foot needs; a swing at T_sw stays.

    Args:
        swing_times: (legs,) T*_sw,i of eq. (17) [s].
        steps: (legs,) horizontal length of each leg's step, lift-off to touch-down [m]
            (NaN: unknown, the swing time stands).
        benchmark: T_sw [s].
        max_speed: [m/s], > 0.
    """
    if not (math.isfinite(max_speed) and max_speed > 0):
        raise ValueError(f"max_speed = {max_speed!r} m/s: must be finite and > 0")
    floor = np.minimum(np.asarray(steps, float) / max_speed, float(benchmark))
    times = np.asarray(swing_times, float)
    return np.where(np.isfinite(floor), np.maximum(times, floor), times)
