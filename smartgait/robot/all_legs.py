"""Every leg's kinematics in one vectorized pass: the controller's per-tick hot path.

LegKinematics works on one leg; the estimator needs all six every 2 ms, and
six passes of small NumPy expressions cost more than the arithmetic itself (each NumPy
call on a scalar is about a microsecond). Here the same formulas act on (legs,) arrays;
tests check them against LegKinematics. FloatingBaseFeet: the whole-body controller's
contact points on the floating base (Jacobians, bias accelerations), checked against
Drake's.
"""

from __future__ import annotations

import numpy as np
from pydrake.symbolic import Polynomial, Variable, Variables

from smartgait.geometry import cross3
from smartgait.robot.description import RobotDescription


class AllLegsKinematics:
    """Forward kinematics, Jacobians and rolling-point velocities of all legs at once.

    Joint vectors are the description's 18-vectors (legs in ``robot.leg_names`` order,
    hip/thigh/shank each); positions are (legs, 3) arrays, in the BCS where named so.
    """

    def __init__(self, robot: RobotDescription):
        legs = [robot.legs[leg] for leg in robot.leg_names]
        self.leg_names = tuple(robot.leg_names)
        self.l1 = np.array([leg.thigh_length for leg in legs])
        self.l2 = np.array([leg.shank_length for leg in legs])
        self.d = np.array([leg.lateral_offset for leg in legs])
        self.hips = np.array([robot.hip_positions[leg] for leg in robot.leg_names])

    def _angles(self, q: np.ndarray):
        q = np.asarray(q, float).reshape(-1, 3)
        q1, q2, q23 = q[:, 0], q[:, 1], q[:, 1] + q[:, 2]
        return np.sin(q1), np.cos(q1), np.sin(q2), np.cos(q2), np.sin(q23), np.cos(q23)

    def feet_lcs(self, q: np.ndarray) -> np.ndarray:
        """Foot centres in each leg's LCS (BCS axes at the hip), (legs, 3)."""
        s1, c1, s2, c2, s23, c23 = self._angles(q)
        xs = -self.l1 * s2 - self.l2 * s23
        zs = -self.l1 * c2 - self.l2 * c23
        return np.stack([xs, c1 * self.d - s1 * zs, s1 * self.d + c1 * zs], axis=1)

    def feet_bcs(self, q: np.ndarray) -> np.ndarray:
        """Foot centres in the BCS, (legs, 3)."""
        return self.hips + self.feet_lcs(q)

    def jacobians(self, q: np.ndarray) -> np.ndarray:
        """d(foot in LCS)/d(leg joints), (legs, 3, 3)."""
        s1, c1, s2, c2, s23, c23 = self._angles(q)
        zs = -self.l1 * c2 - self.l2 * c23
        dxs2, dxs3 = -self.l1 * c2 - self.l2 * c23, -self.l2 * c23
        dzs2, dzs3 = self.l1 * s2 + self.l2 * s23, self.l2 * s23
        J = np.zeros((len(self.l1), 3, 3))
        J[:, 0, 1], J[:, 0, 2] = dxs2, dxs3
        J[:, 1, 0], J[:, 1, 1], J[:, 1, 2] = -s1 * self.d - c1 * zs, -s1 * dzs2, -s1 * dzs3
        J[:, 2, 0], J[:, 2, 1], J[:, 2, 2] = c1 * self.d - s1 * zs, c1 * dzs2, c1 * dzs3
        return J

    def feet_and_rolling_velocities(
        self, q: np.ndarray, qdot: np.ndarray, offset_bcs: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(feet_bcs(q), the velocity relative to the body (BCS axes) of each shank's
        material point at ``offset_bcs`` (3,) from its foot centre: LegKinematics'
        rolling_point_velocity for every leg), with one set of sines and cosines and the
        Jacobian-velocity products written out (the estimator's pass, every tick)."""
        q = np.asarray(q, float)
        qd = np.asarray(qdot, float)
        s1, c1, s2, c2, s23, c23 = self._angles(q)
        l1, l2, d = self.l1, self.l2, self.d
        qd1, qd2, qd3 = qd[0::3], qd[1::3], qd[2::3]
        xs = -l1 * s2 - l2 * s23
        zs = -l1 * c2 - l2 * c23
        feet = np.empty((len(l1), 3))
        feet[:, 0] = xs
        feet[:, 1] = c1 * d - s1 * zs
        feet[:, 2] = s1 * d + c1 * zs
        feet += self.hips
        pitch = qd2 + qd3
        dxs = zs * qd2 - l2 * c23 * qd3  # d xs/dt (d xs/d q2 = zs)
        dzs = -xs * qd2 + l2 * s23 * qd3  # d zs/dt (d zs/d q2 = -xs)
        # The foot in the LCS is rotated by the hip angle: y = c1 d - s1 zs, z = s1 d + c1 zs.
        velocity = np.empty((len(l1), 3))
        velocity[:, 0] = dxs
        velocity[:, 1] = -(s1 * d + c1 * zs) * qd1 - s1 * dzs
        velocity[:, 2] = (c1 * d - s1 * zs) * qd1 + c1 * dzs
        # Plus the shank's rotation (qd1 about x; the thigh and knee pitch about the
        # hip-rotated y axis) carrying the offset point.
        wx, wy, wz = qd1, c1 * pitch, s1 * pitch
        ox, oy, oz = float(offset_bcs[0]), float(offset_bcs[1]), float(offset_bcs[2])
        velocity[:, 0] += wy * oz - wz * oy
        velocity[:, 1] += wz * ox - wx * oz
        velocity[:, 2] += wx * oy - wy * ox
        return feet, velocity


class FloatingBaseFeet:
    """Every leg's contact point on the floating base, all legs in one vectorized pass: its
    translational Jacobian w.r.t. the generalized velocities, its velocity, its bias
    acceleration, and the foot centres, all in the WCS. The whole-body controller's, every
    tick, in place of three Drake calls per leg (tests check every quantity against
    Drake's).

    The state is the control plant's, written into ``state`` before each ``update``:
    x = [quaternion wxyz (unit, body to world), position, joint angles; v] with the
    generalized velocities ``v = [w_WB, v_WB, qdot]``, the body's angular velocity and its
    frame origin's velocity (both WCS: Drake's quaternion floating joint), then the joint
    rates in the description's order (the position is not read: the results are relative
    to the body frame's origin).

    Leg i's point is its foot centre plus ``offset_scale[i] * offset`` (``offset`` in the
    WCS, given at construction; the scales to each ``update``), as a point fixed in the
    shank at this instant: what Drake's CalcJacobianTranslationalVelocity and
    CalcBiasTranslationalAcceleration compute for a point fixed in the foot frame (a
    rolling foot's contact point: ``offset`` down by the foot radius; scale 0: the centre).

    The chain is the one RobotDescription checks the model for: the hip about the body's
    x axis at the hip position, the lateral offset d, then the thigh and the shank about
    the hip-rotated y axis, L1 and L2 hanging down at zero angles. In the hip frame H (BCS
    axes turned by the hip angle q1 about x, origin at the hip) thigh and shank move in a
    plane, and each vector needed (the point, the foot centre, the point's velocity and
    bias acceleration relative to the body, its three Jacobian columns) is linear in the
    leg's geometry there,

        phi = [knee (z, x), knee to foot centre (z, x), offset in H (x, y, z), d],

    with coefficients that are polynomials of degree two at most in the leg's joint rates
    qd (``_hip_frame_vectors``). Turned into the BCS, Rx(q1) = cos q1 E_c + sin q1 E_s +
    E_1, each is linear in the features

        [p, qd (x) p, qd (x) qd (x) p] with p = [cos q1, sin q1, 1] (x) phi,  and the hip,

    so one product with a constant coefficient matrix (read off the formulas once,
    symbolically) gives them all, for all legs, and one more turns them into the WCS.
    Some fifteen NumPy calls on small arrays instead of 18 Drake calls and the NumPy
    around them: the cost is in the number of calls from Python, not in the arithmetic.

    Results are arrays kept here and overwritten by each ``update`` (one instance must
    not be updated from two threads at once).
    """

    # The vectors per leg: the foot centre, the point, its velocity and bias acceleration
    # relative to the body, its Jacobian columns of the hip, thigh and shank rates.
    # Centre and point are adjacent (the hip position is added to both), point, velocity
    # and bias too (the point's velocity and bias are read from them as one 9-vector).
    _CENTRE, _POINT, _VELOCITY, _BIAS, _HIP, _THIGH, _SHANK = range(7)
    _N_GEOMETRY = 8  # len(phi)

    def __init__(
        self,
        robot: RobotDescription,
        offset: np.ndarray,
        jacobian: np.ndarray | None = None,
        motion: np.ndarray | None = None,
    ):
        """``offset``: the points' offset from the foot centres (WCS, 3). ``jacobian``: the
        (3 n_legs, 6 + joints) array to keep the Jacobian in (its constant entries are
        written here, the others by each ``update``); ``motion``: an (n_legs, 6) array
        (rows may be strided) to keep each point's velocity and bias in (``velocity`` and
        ``bias`` are its halves). New ones by default."""
        legs = [robot.legs[leg] for leg in robot.leg_names]
        n = self.n_legs = len(legs)
        self.nv = nv = 6 + 3 * n
        g = self._N_GEOMETRY
        self._offset = tuple(float(value) for value in offset)
        self.state = np.zeros(7 + 3 * n + nv)
        """The state to compute at, written by the caller (see above)."""
        self._quaternion = self.state[0:4]  # views of it
        self._joint_positions = self.state[7 : 7 + 3 * n].reshape(n, 3)
        self._angular_velocity = self.state[7 + 3 * n : 10 + 3 * n]
        self._linear_velocity = self.state[10 + 3 * n : 13 + 3 * n]
        self._joint_rates = self.state[13 + 3 * n :].reshape(n, 3, 1)

        if jacobian is None:
            jacobian = np.zeros((3 * n, nv))
        if jacobian.shape != (3 * n, nv) or jacobian.dtype != np.float64:
            raise ValueError(f"FloatingBaseFeet: the Jacobian must be {3 * n} x {nv} floats")
        self.jacobian = jacobian
        """Rows 3i..3i+3: d(leg i's point velocity, WCS)/dv."""
        if motion is None:
            motion = np.zeros((n, 6))
        if motion.shape != (n, 6) or motion.dtype != np.float64:
            raise ValueError(f"FloatingBaseFeet: the motion must be {n} x 6 floats")
        self._motion = motion
        self.velocity = motion[:, :3]
        """Each point's velocity (WCS), ``jacobian @ v``, (n_legs, 3)."""
        self.bias = motion[:, 3:]
        """Each point's acceleration at zero generalized acceleration, Jdot v (WCS), (n_legs,
        3)."""

        # The Jacobian's constant part: the base's linear velocity moves every point with
        # it; a leg's joints move no other leg's point.
        rows = jacobian.reshape(n, 3, nv)
        rows[:] = 0.0
        rows[:, :, 3:6] = np.eye(3)
        # Views of the parts that change: leg i's rows of the base's angular velocity
        # columns, and its own three joint columns (the blocks of a block diagonal).
        row, column = jacobian.strides
        self._angular_columns = rows[:, :, 0:3]
        self._joint_blocks = np.lib.stride_tricks.as_strided(
            jacobian[:, 6:], shape=(n, 3, 3), strides=(3 * row + 3 * column, row, column)
        )
        # -[r]x = [[0, z, -y], [-z, 0, x], [y, -x, 0]], entries row by row, = r @ this.
        x, y, z = np.eye(3)  # the components of r, as linear forms
        zero = np.zeros(3)
        self._negative_cross = np.array([zero, z, -y, -z, zero, x, y, -x, zero]).T

        # Joint angles (q1, q2, q3) per leg -> [q2 + pi/2, q2, q2 + q3 + pi/2, q2 + q3,
        # q1 + pi/2, q1], whose sines are (cos, sin) of q2, of q2 + q3 and of q1: one np.sin
        # for all (sin(a + pi/2) = cos a); then a column of ones.
        self._angle_map = np.array(
            [[0, 0, 0, 0, 1, 1], [1, 1, 1, 1, 0, 0], [0, 0, 1, 1, 0, 0]], float
        )
        self._phase = np.array([0.5, 0.0, 0.5, 0.0, 0.5, 0.0]) * np.pi
        self._angles = np.zeros((n, 6))
        trig = np.ones((n, 7))  # [c2, s2, c23, s23, c1, s1, 1]
        self._sines = trig[:, :6]
        self._trig = trig[:, :4]
        self._hip_trig = trig[:, 4:7]  # [cos q1, sin q1, 1]
        self._lengths = -np.array([[leg.thigh_length] * 2 + [leg.shank_length] * 2 for leg in legs])
        self._scaled_trig = np.zeros((n, 3))

        # phi per leg, and the features [p, qd (x) p, qd (x) qd (x) p, hip] (p as
        # above; (x) flattened with the left factor slowest) with views of each part.
        geometry = self._geometry = np.zeros((n, g))
        geometry[:, g - 1] = [leg.lateral_offset for leg in legs]
        p, pq = 3 * g, 3 * 3 * g  # sizes of p and of qd (x) p
        features = self._features = np.zeros((n, p + pq + 3 * pq + 3))
        features[:, -3:] = [robot.hip_positions[leg] for leg in robot.leg_names]
        self._turned = features[:, :p].reshape(n, 3, g)
        self._turned_row = features[:, None, :p]
        self._linear = features[:, p : p + pq].reshape(n, 3, p)
        self._linear_row = features[:, None, p : p + pq]
        self._quadratic = features[:, p + pq : -3].reshape(n, 3, pq)
        self._hip_trig_column = self._hip_trig[:, :, None]
        self._geometry_row = geometry[:, None, :]
        self._coefficients = _body_frame_coefficients(*_hip_frame_coefficients())
        # This tick's small matrices, filled from Python floats in one assignment (the
        # first 54 entries): R_WB^T, the offset's map into H (see update) and the base's
        # terms of the points' motion, whose last three rows never change.
        self._tick = np.zeros(9 + 9 + 54)
        self._R_BW = self._tick[0:9].reshape(3, 3)
        self._offset_map = self._tick[9:18].reshape(3, 3)
        self._base_terms = self._tick[18:72].reshape(9, 6)
        self._base_terms[6:9, 3:6] = np.eye(3)
        self._body = np.zeros((n, 7, 3))
        self._world = np.zeros((n, 7, 3))
        self._cross_entries = np.zeros((n, 9))
        self.centres = self._world[:, self._CENTRE]
        """Each foot centre relative to the body frame's origin (WCS), (n_legs, 3)."""

    def update(self, offset_scale: np.ndarray) -> None:
        """Computes every result at ``state``, for the points ``offset_scale`` (n_legs
        numbers, or booleans) x the offset from the foot centres."""
        n, geometry, R_BW = self.n_legs, self._geometry, self._R_BW
        w, x, y, z = self._quaternion.tolist()
        wx, wy, wz = self._angular_velocity.tolist()
        # R_WB of the unit quaternion, transposed (row i: the body's axis i in the WCS).
        r00, r01, r02 = 1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z), 2.0 * (x * z - w * y)
        r10, r11, r12 = 2.0 * (x * y - w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z + w * x)
        r20, r21, r22 = 2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)
        ox, oy, oz = self._offset
        bx, by, bz = (  # b = R_WB^T offset
            r00 * ox + r01 * oy + r02 * oz,
            r10 * ox + r11 * oy + r12 * oz,
            r20 * ox + r21 * oy + r22 * oz,
        )
        spin = wx * wx + wy * wy + wz * wz
        self._tick[:54] = (
            *(r00, r01, r02, r10, r11, r12, r20, r21, r22),
            # The offset in H is Rx(q1)^T b = (b_x, c1 b_y + s1 b_z, c1 b_z - s1 b_y):
            # [cos q1, sin q1, 1] @ this.
            *(0.0, by, bz, 0.0, bz, -by, bx, 0.0, 0.0),
            # Rows of r: [w]x^T, [w]x^2 = w w^T - |w|^2 I (symmetric). Rows of v_rel: I,
            # 2 [w]x^T (see the points' motion below).
            *(0.0, wz, -wy, wx * wx - spin, wx * wy, wx * wz),
            *(-wz, 0.0, wx, wy * wx, wy * wy - spin, wy * wz),
            *(wy, -wx, 0.0, wz * wx, wz * wy, wz * wz - spin),
            *(1.0, 0.0, 0.0, 0.0, 2.0 * wz, -2.0 * wy),
            *(0.0, 1.0, 0.0, -2.0 * wz, 0.0, 2.0 * wx),
            *(0.0, 0.0, 1.0, 2.0 * wy, -2.0 * wx, 0.0),
        )
        np.dot(self._joint_positions, self._angle_map, out=self._angles)
        self._angles += self._phase
        np.sin(self._angles, out=self._sines)

        # phi: the knee at -L1 (cos q2, sin q2) from the thigh joint and the foot centre
        # -L2 (cos, sin)(q2 + q3) from the knee, (z, x) in H; the offset in H, scaled.
        np.multiply(self._trig, self._lengths, out=geometry[:, :4])
        np.multiply(self._hip_trig, offset_scale[:, None], out=self._scaled_trig)
        np.matmul(self._scaled_trig, self._offset_map, out=geometry[:, 4:7])
        # The features, and with them every vector of every leg in the BCS (hip added).
        qd = self._joint_rates
        np.multiply(self._hip_trig_column, self._geometry_row, out=self._turned)
        np.multiply(qd, self._turned_row, out=self._linear)
        np.multiply(qd, self._linear_row, out=self._quadratic)
        body, world = self._body, self._world
        np.dot(self._features, self._coefficients, out=body.reshape(n, -1))
        # ... and in the WCS: v_W^T = v_B^T R_WB^T, all at once.
        np.dot(body.reshape(-1, 3), R_BW, out=world.reshape(-1, 3))
        r = world[:, self._POINT]  # the point relative to the body frame's origin

        # J = [-[r]x, I, R_WB J_leg]: the base's rotation moves the point by w x r.
        np.dot(r, self._negative_cross, out=self._cross_entries)
        np.copyto(self._angular_columns, self._cross_entries.reshape(n, 3, 3))
        np.copyto(self._joint_blocks, world[:, self._HIP :].transpose(0, 2, 1))

        # The point's velocity is v_WB + w x r + v_rel and, with vdot = 0 (the base neither
        # accelerates nor turns faster), its acceleration w x (w x r) + 2 w x v_rel + a_rel
        # (v_rel, a_rel: its velocity and bias relative to the body, WCS): row by row,
        # [r, v_rel, a_rel] @ the base terms = [J v - v_WB, Jdot v].
        relative = world[:, self._POINT : self._BIAS + 1].reshape(n, 9)
        np.matmul(relative, self._base_terms, out=self._motion)
        self.velocity += self._linear_velocity


def _hip_frame_vectors(knee_xz, shank_xz, offset, lateral_offset, rates):
    """FloatingBaseFeet's seven vectors of one leg (centre, point, velocity, bias, hip,
    thigh and shank columns) in the hip frame, hip at the origin: from the knee (x, z)
    relative to the thigh joint, the knee-to-foot-centre vector (x, z), the offset, d and
    the rates (qd1, qd2, qd3); for pydrake.symbolic expressions."""
    qd1, qd2, qd3 = rates
    e_x, e_y = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    # The knee relative to the thigh joint (0, d, 0): a turn about y does not see y.
    knee = np.array([knee_xz[0], 0.0, knee_xz[1]])
    centre = np.array([knee_xz[0] + shank_xz[0], lateral_offset, knee_xz[1] + shank_xz[1]])
    point = centre + offset
    hip = cross3(e_x, point)  # the hip turns about x through H's origin
    thigh = cross3(e_y, point)  # the thigh about y through the thigh joint
    shank_column = cross3(e_y, point - knee)  # the shank about y through the knee
    # In H the thigh turns at qd2 about y, the shank at qd2 + qd3; with no joint
    # acceleration the knee and the point only circle: a = w x (w x lever) for each.
    thigh_rate, shank_rate = qd2 * e_y, (qd2 + qd3) * e_y
    in_plane_velocity = qd2 * thigh + qd3 * shank_column
    in_plane_bias = cross3(thigh_rate, cross3(thigh_rate, knee)) + cross3(
        shank_rate, cross3(shank_rate, point - knee)
    )
    # H turns at w1 = qd1 e_x relative to the body, at a constant rate: the velocity
    # gains w1 x point, the acceleration the Coriolis and centripetal terms.
    hip_rate = qd1 * e_x
    velocity = in_plane_velocity + cross3(hip_rate, point)
    bias = (
        in_plane_bias
        + 2.0 * cross3(hip_rate, in_plane_velocity)
        + cross3(hip_rate, cross3(hip_rate, point))
    )
    return centre, point, velocity, bias, hip, thigh, shank_column


def _hip_frame_coefficients() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The coefficients of the seven hip-frame vectors of ``_hip_frame_vectors`` (7 x 3
    entries, vector by vector), each linear in phi with coefficients of degree 0, 1 or 2
    in the rates, read off its expression: (constant (phi, entries), linear (qd, phi,
    entries), quadratic (qd, qd, phi, entries)); a product qd_a qd_b, a <= b, is at
    [a, b], [b, a] stays zero."""
    phi = [Variable(name) for name in ("kz", "kx", "ez", "ex", "ox", "oy", "oz", "d")]
    rates = [Variable(name) for name in ("qd1", "qd2", "qd3")]
    g, r = len(phi), len(rates)
    knee_xz, shank_xz = (phi[1], phi[0]), (phi[3], phi[2])
    # Arrays of expressions: NumPy's floating-point checks after their arithmetic mean
    # nothing (under pytest they reported an 'invalid value', a flag raised before).
    with np.errstate(invalid="ignore"):
        vectors = _hip_frame_vectors(knee_xz, shank_xz, np.array(phi[4:7]), phi[7], rates)
    entries = [entry for vector in vectors for entry in vector]
    constant = np.zeros((g, len(entries)))
    linear = np.zeros((r, g, len(entries)))
    quadratic = np.zeros((r, r, g, len(entries)))
    indeterminates = Variables(phi + rates)
    for column, entry in enumerate(entries):
        terms = Polynomial(entry, indeterminates).monomial_to_coefficient_map()
        for monomial, coefficient in terms.items():
            powers = {v.get_id(): power for v, power in monomial.get_powers().items()}
            (j,) = [i for i, v in enumerate(phi) if v.get_id() in powers]
            if powers[phi[j].get_id()] != 1:
                raise AssertionError("the hip-frame vectors are linear in the geometry")
            degree = [a for a, v in enumerate(rates) for _ in range(powers.get(v.get_id(), 0))]
            if len(degree) > 2:
                raise AssertionError("the hip-frame vectors are quadratic in the rates")
            if not degree:
                target = constant
            elif len(degree) == 1:
                target = linear[degree[0]]
            else:
                target = quadratic[degree[0], degree[1]]
            target[j, column] += float(coefficient.Evaluate())
    return constant, linear, quadratic


def _body_frame_coefficients(constant, linear, quadratic) -> np.ndarray:
    """The coefficient matrix of FloatingBaseFeet: the features [p, qd (x) p,
    qd (x) qd (x) p, hip] (p = [cos q1, sin q1, 1] (x) phi) times it give the seven
    vectors in the BCS, from the hip-frame coefficients: Rx(q1) v = cos q1 E_c v +
    sin q1 E_s v + E_1 v, and the hip position added to the two positions."""
    turns = np.zeros((3, 3, 3))  # E_c, E_s, E_1
    turns[0, 1, 1] = turns[0, 2, 2] = 1.0
    turns[1, 2, 1], turns[1, 1, 2] = 1.0, -1.0
    turns[2, 0, 0] = 1.0

    def turned(coefficients):  # (..., phi, entries) -> (..., turn, phi, entries), flat
        vectors = coefficients.reshape(*coefficients.shape[:-1], -1, 3)
        by_turn = np.einsum("...gvj,tij->...tgvi", vectors, turns)
        return by_turn.reshape(-1, coefficients.shape[-1])

    hip = np.zeros((3, constant.shape[1]))
    for vector in (FloatingBaseFeet._CENTRE, FloatingBaseFeet._POINT):
        hip[:, 3 * vector : 3 * vector + 3] = np.eye(3)
    return np.vstack([turned(constant), turned(linear), turned(quadratic), hip])
