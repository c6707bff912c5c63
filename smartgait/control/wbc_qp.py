"""The whole-body controller's QP: one tick's data, the formulation the controller solves,
and the larger formulation it replaced (kept as the reference that checks it).

Both formulations are the same optimization. With generalized accelerations vdot (nv,
the floating base's six first), contact forces f (3 per leg, WCS) and joint torques tau
(one per joint, in the velocity order of the joints), the dynamics are

    M vdot + h = B tau + J^T f,    h = C(q, v) v - tau_g(q),    B = [0; I]

so the six floating-base rows constrain (vdot, f) alone and the joint rows *define* the
torques: tau = M_j vdot + h_j - J_j^T f. ``WbcQp`` eliminates tau with that identity:
decision variables (vdot, f) only, the torque cost and limits written on them. ``FullWbcQp``
keeps tau as variables and all nv rows of the dynamics as constraints (the formulation
before; tests and diagrams/wbc_solver_benchmark.py check one against the other).

Constraints (both): stance feet do not accelerate (``foot_target`` carries the damping
term); swinging feet carry no force; friction pyramid with coefficient ``mu``; normal force
between ``min_normal_force`` and the leg's ``normal_force_max``; torques within the
effort limits. Costs: body acceleration task, swing-foot acceleration task, a small
regularization on every variable (accelerations, forces and torques), an extra torque
weight.
"""

from __future__ import annotations

import numpy as np

FRICTION_SIGNS = ((0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0))
"""The friction pyramid's four faces: (tangential axis, sign) of each row
sign * f_axis - mu * f_z <= 0."""


class WbcProblem:
    """What one tick's QP is built from, in arrays allocated once and written in place.

    ``foot_target`` is the acceleration J_i vdot that foot i should have, WCS (J_i vdot +
    Jdot_i v is the foot's acceleration, so the Jdot v term is already taken out): a
    constraint for a stance foot, a task for a swinging one.

    ``bias``, ``foot_target`` and ``body_target`` are consecutive parts of one array,
    ``vectors``: WbcQp.build reads the costs' offsets from it in one piece.
    """

    FIELDS = ("mass_matrix", "vectors", "foot_jacobian", "stance", "normal_force_max")
    """The arrays that hold a problem (the others are views of ``vectors``)."""

    def __init__(self, nv: int, n_legs: int):
        self.mass_matrix = np.zeros((nv, nv))
        self.vectors = np.zeros(nv + 3 * n_legs + 6)
        self.bias = self.vectors[:nv]
        """C(q, v) v - tau_g(q)."""
        self.foot_jacobian = np.zeros((3 * n_legs, nv))
        """Rows 3i..3i+3: leg i's contact-point translational Jacobian (WCS, w.r.t. v)."""
        self.foot_target = self.vectors[nv : nv + 3 * n_legs]
        self.stance = np.zeros(n_legs, bool)
        self.normal_force_max = np.zeros(n_legs)
        """Bound on each stance foot's normal force [N] (it ramps up after touch-down)."""
        self.body_target = self.vectors[nv + 3 * n_legs :]
        """Desired floating-base accelerations: angular then linear, WCS."""
        self.joint_bias = self.bias[6:]  # views for WbcQp.build: h_j,
        self.offsets = self.vectors[6:]  # and [h_j, foot_target, body_target]

    def copy(self) -> WbcProblem:
        copied = WbcProblem(len(self.mass_matrix), len(self.stance))
        for name in self.FIELDS:
            np.copyto(getattr(copied, name), getattr(self, name))
        return copied


class WbcWeights:
    """The fixed parameters of both formulations."""

    def __init__(
        self,
        *,
        mu: float,
        min_normal_force: float,
        effort_limits: np.ndarray,
        body_weight: float,
        swing_weight: float,
        regularization: float,
        torque_weight: float,
    ):
        if not regularization > 0.0:
            # The Hessian is positive definite only through the regularization: the
            # dense solver factors it, and a singular one would leave the optimum
            # non-unique (and the torques with it).
            raise ValueError(
                f"controller.regularization = {regularization}: must be > 0 (it makes the "
                "WBC's QP strictly convex)"
            )
        self.mu = float(mu)
        self.min_normal_force = float(min_normal_force)
        self.effort_limits = np.asarray(effort_limits, float).copy()
        self.body_weight = float(body_weight)
        self.swing_weight = float(swing_weight)
        self.regularization = float(regularization)
        self.torque_weight = float(torque_weight)


class StanceQp:
    """The arrays of the QP with ``k`` legs in stance, over x = [vdot (nv), f (3 per stance
    leg, in leg order)]:

        minimize 1/2 x' H x + g' x
        subject to  A[:n_eq] x = lower[:n_eq] (= upper[:n_eq])
                    lower[n_eq:] <= A[n_eq:] x <= upper[n_eq:]
                    x_lower <= x <= x_upper

    Rows: three per stance foot (its acceleration, an equality); then all nv rows of the
    dynamics [M, -J_stance^T] x = B tau - h: the six floating-base rows (equalities, tau
    does not enter them), then one row per joint torque (tau = T x + h_j within the
    effort limits, inequalities); then four friction faces per stance foot. The dynamics
    rows are adjacent so that ``build`` writes them, and their bounds, in one piece each.
    Variable bounds: the normal forces. The tangential bounds of the formulation before
    are implied by the pyramid and the normal bound, so they are left out (a redundant
    active constraint only makes an active-set solver's working set degenerate). A
    swinging foot's force is no variable at all: it is zero.

    Allocated once; WbcQp.build overwrites the values that change. The friction rows and
    the lower normal-force bound never change.
    """

    def __init__(self, nv: int, k: int, n_legs: int, weights: WbcWeights):
        nj = len(weights.effort_limits)
        self.k = k
        self.n = n = nv + 3 * k
        self.n_eq = 3 * k + 6
        self.n_in = nj + 4 * k
        self.m = m = self.n_eq + self.n_in
        self.H = np.zeros((n, n))
        self.g = np.zeros(n)
        self.A = np.zeros((m, n))
        # Variable bounds then row bounds, in one array each (a dense solver's layout:
        # simple bounds first); x_lower, lower etc. are views into them.
        self.all_lower = np.full(n + m, -np.inf)
        self.all_upper = np.full(n + m, np.inf)
        self.x_lower, self.lower = self.all_lower[:n], self.all_lower[n:]
        self.x_upper, self.upper = self.all_upper[:n], self.all_upper[n:]
        self.stance_rows = slice(0, 3 * k)
        self.dynamics_rows = slice(3 * k, 3 * k + nv)
        self.torque_rows = slice(3 * k + 6, 3 * k + nv)
        self.stance_jacobian = self.A[self.stance_rows, :nv]  # views, for build
        self.stance_lower = self.lower[self.stance_rows]
        self.stance_upper = self.upper[self.stance_rows]
        self.dynamics = self.A[self.dynamics_rows]
        self.dynamics_force_columns = self.dynamics[:, nv:]
        self.dynamics_lower_bounds = self.lower[self.dynamics_rows]
        self.dynamics_upper_bounds = self.upper[self.dynamics_rows]
        # tau = T x + h_j: the joint rows of the dynamics, solved for the torques; T is
        # the torque rows of A (a view).
        self.T = self.A[self.torque_rows]
        # The dynamics rows' bounds are these less h: -h_b (= for the base), then the
        # effort limits less h_j.
        self.dynamics_lower = np.r_[np.zeros(6), -weights.effort_limits]
        self.dynamics_upper = np.r_[np.zeros(6), weights.effort_limits]
        self.diagonal = self.H.reshape(-1)[:: n + 1]  # a view: H's diagonal
        # The costs as one least-squares stack |K x + r|^2 / 2 (H = K'K, g = K'r): the
        # torque rows (scaled T), the swing-task rows (scaled foot Jacobian rows), the
        # body task rows (scaled, on the floating base's accelerations); the
        # regularization is added to H's diagonal.
        self.K = np.zeros((nj + 3 * n_legs + 6, n))
        self.r = np.zeros(nj + 3 * n_legs + 6)
        self.K[nj + 3 * n_legs :, :6] = np.sqrt(2.0 * weights.body_weight) * np.eye(6)
        self.K_T, self.K_torque, self.K_swing = (
            self.K.T,
            self.K[:nj],
            self.K[nj : nj + 3 * n_legs, :nv],
        )
        self.regularization = 2.0 * weights.regularization
        self.normal_force_max = self.x_upper[nv + 2 :: 3]  # a view
        self.x_lower[nv + 2 :: 3] = weights.min_normal_force
        for j in range(k):
            for face, (axis, sign) in enumerate(FRICTION_SIGNS):
                row = self.n_eq + nj + 4 * j + face
                self.A[row, nv + 3 * j + axis] = sign
                self.A[row, nv + 3 * j + 2] = -weights.mu
                self.upper[row] = 0.0


class WbcQp:
    """The controller's QP: for each tick's set of stance legs, the StanceQp of that many
    legs (one per count, 0 to n_legs, allocated here), filled in by ``build``."""

    def __init__(self, nv: int, n_legs: int, weights: WbcWeights):
        self.nv, self.n_legs, self.weights = nv, n_legs, weights
        self.n_joints = nj = len(weights.effort_limits)
        if nv != 6 + nj:
            raise ValueError(f"WbcQp: nv = {nv}, expected the base's 6 + {nj} joints")
        self.by_count = [StanceQp(nv, k, n_legs, weights) for k in range(n_legs + 1)]
        self.current = self.by_count[n_legs]
        """The StanceQp of the last build."""
        # Per set of stance legs (keyed by the stance mask's bytes): the QP, the stance
        # feet's rows of the stacked Jacobian, the stance legs, each Jacobian row's factor
        # in K (sqrt(2 swing_weight) for a swinging foot's, 0 for a stance foot's) and the
        # factors of r on [h_j, foot_target, body_target], the tail of WbcProblem.vectors.
        self._subsets = {}
        torque_factor = np.sqrt(2.0 * (weights.regularization + weights.torque_weight))
        body_factor = -np.sqrt(2.0 * weights.body_weight)
        for bits in range(2**n_legs):
            stance = np.array([(bits >> i) & 1 for i in range(n_legs)], bool)
            rows = (3 * np.flatnonzero(stance)[:, None] + np.arange(3)).ravel()
            row_factor = np.repeat(np.sqrt(2.0 * weights.swing_weight) * ~stance, 3)
            self._subsets[stance.tobytes()] = (
                self.by_count[int(stance.sum())],
                rows,
                np.flatnonzero(stance),
                row_factor[:, None],
                np.r_[np.full(nj, torque_factor), -row_factor, np.full(6, body_factor)],
            )
        self._torque_factor = torque_factor
        self._rows = self._subsets[np.ones(n_legs, bool).tobytes()][1]
        self._joint_bias = np.zeros(nj)

    def build(self, p: WbcProblem) -> StanceQp:
        """Fills in the QP of ``p``'s stance legs and returns it."""
        qp, rows, legs, row_factor, offset_factor = self._subsets[p.stance.tobytes()]
        self.current, self._rows = qp, rows
        J, J_stance = p.foot_jacobian, qp.stance_jacobian
        # Stance feet: J_i vdot = target_i.
        np.take(J, rows, axis=0, out=J_stance)
        np.take(p.foot_target, rows, out=qp.stance_lower)
        np.copyto(qp.stance_upper, qp.stance_lower)
        # The dynamics [M, -J_stance^T] x = B tau - h: = -h_b for the base, and the
        # torques tau = T x + h_j within the effort limits.
        qp.dynamics[:, : self.nv] = p.mass_matrix
        np.negative(J_stance.T, out=qp.dynamics_force_columns)
        np.subtract(qp.dynamics_lower, p.bias, out=qp.dynamics_lower_bounds)
        np.subtract(qp.dynamics_upper, p.bias, out=qp.dynamics_upper_bounds)
        self._joint_bias = p.joint_bias  # h_j, for torques
        np.take(p.normal_force_max, legs, out=qp.normal_force_max)
        # Costs (x 2 for the 1/2 x'Hx form) as K and r: (regularization + torque_weight)
        # |T x + h_j|^2, swing_weight |J_i vdot - target_i|^2 over the swinging legs and
        # body_weight |vdot_base - body_target|^2; then the regularization on H's diagonal.
        np.multiply(qp.T, self._torque_factor, out=qp.K_torque)
        np.multiply(J, row_factor, out=qp.K_swing)
        np.multiply(p.offsets, offset_factor, out=qp.r)  # [h_j, foot_target, body_target]
        np.dot(qp.K_T, qp.K, out=qp.H)
        np.dot(qp.K_T, qp.r, out=qp.g)
        qp.diagonal += qp.regularization
        return qp

    def torques(self, x: np.ndarray) -> np.ndarray:
        """The joint torques of solution x of the last build, T x + h_j (h_j from the
        problem it was built from)."""
        return self.current.T @ x + self._joint_bias

    def forces(self, x: np.ndarray) -> np.ndarray:
        """The contact forces of solution x of the last build, 3 per leg (0 in swing)."""
        forces = np.zeros(3 * self.n_legs)
        forces[self._rows] = x[self.nv :]
        return forces


class FullWbcQp:
    """The formulation before issue 12, in OSQP's form, over x = [vdot, f, tau]:

        minimize 1/2 x' P x + q' x   subject to   lower <= A x <= upper

    with rows of A = [dynamics (nv), stance feet (3 per leg; zero rows for a swinging
    leg), friction pyramid (4 per leg), identity (bounds on every variable)]. Kept as the
    reference ``WbcQp`` is checked against: it is not on the control path.
    ``p_pattern`` and ``a_pattern`` are the nonzeros P and A can have (for QpWorkspace).
    """

    def __init__(self, nv: int, n_legs: int, weights: WbcWeights):
        self.nv, self.n_legs, self.weights = nv, n_legs, weights
        self.n_joints = nj = len(weights.effort_limits)
        self.n = n = nv + 3 * n_legs + nj
        self.n_eq = n_eq = nv + 3 * n_legs
        self._forces = slice(nv, nv + 3 * n_legs)
        self._torques = slice(nv + 3 * n_legs, n)
        self.B = np.vstack([np.zeros((6, nj)), np.eye(nj)])
        friction = np.zeros((4 * n_legs, n))
        for i in range(n_legs):
            for k, (axis, sign) in enumerate(FRICTION_SIGNS):
                friction[4 * i + k, nv + 3 * i + axis] = sign
                friction[4 * i + k, nv + 3 * i + 2] = -weights.mu
        self.p_pattern = np.zeros((n, n), bool)
        self.p_pattern[:nv, :nv] = True
        a_eq = np.zeros((n_eq, n), bool)
        a_eq[:nv, : nv + 3 * n_legs] = True
        a_eq[:nv, self._torques] = self.B != 0.0
        a_eq[nv:, :nv] = True
        self.a_pattern = np.vstack([a_eq, friction != 0.0, np.eye(n, dtype=bool)])
        self.P = np.zeros((n, n))
        self.q = np.zeros(n)
        self.A = np.vstack([np.zeros((n_eq, n)), friction, np.eye(n)])
        self.lower = np.concatenate([np.zeros(n_eq), np.full(4 * n_legs, -np.inf), np.zeros(n)])
        self.upper = np.concatenate([np.zeros(n_eq), np.zeros(4 * n_legs), np.zeros(n)])

    def build(self, p: WbcProblem) -> None:
        w, nv, n, n_eq = self.weights, self.nv, self.n, self.n_eq
        P, q, A = self.P, self.q, self.A
        P[:] = 0.0
        q[:] = 0.0
        A[:n_eq] = 0.0
        A[:nv, :nv] = p.mass_matrix
        A[:nv, self._torques] = -self.B
        A[:nv, self._forces] = -p.foot_jacobian.T
        b_eq = np.zeros(n_eq)
        b_eq[:nv] = -p.bias
        lower = np.full(n, -np.inf)
        upper = np.full(n, np.inf)
        lower[self._torques] = -w.effort_limits
        upper[self._torques] = w.effort_limits
        for i in range(self.n_legs):
            J = p.foot_jacobian[3 * i : 3 * i + 3]
            target = p.foot_target[3 * i : 3 * i + 3]
            force = slice(nv + 3 * i, nv + 3 * i + 3)
            if p.stance[i]:
                A[nv + 3 * i : nv + 3 * i + 3, :nv] = J
                b_eq[nv + 3 * i : nv + 3 * i + 3] = target
                f_max = p.normal_force_max[i]
                lower[force] = [-w.mu * f_max, -w.mu * f_max, w.min_normal_force]
                upper[force] = [w.mu * f_max, w.mu * f_max, f_max]
            else:
                lower[force] = upper[force] = 0.0
                P[:nv, :nv] += 2.0 * w.swing_weight * J.T @ J
                q[:nv] -= 2.0 * w.swing_weight * J.T @ target
        P[np.arange(6), np.arange(6)] += 2.0 * w.body_weight
        q[:6] -= 2.0 * w.body_weight * p.body_target
        P[np.diag_indices(n)] += 2.0 * w.regularization
        P[self._torques, self._torques] += 2.0 * w.torque_weight
        self.lower[:n_eq] = self.upper[:n_eq] = b_eq
        self.lower[-n:] = lower
        self.upper[-n:] = upper

    def torques(self, x: np.ndarray, p: WbcProblem | None = None) -> np.ndarray:
        return x[self._torques]

    def forces(self, x: np.ndarray) -> np.ndarray:
        return x[self._forces]
