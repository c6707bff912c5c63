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
    """

    def __init__(self, nv: int, n_legs: int):
        self.mass_matrix = np.zeros((nv, nv))
        self.bias = np.zeros(nv)
        """C(q, v) v - tau_g(q)."""
        self.foot_jacobian = np.zeros((3 * n_legs, nv))
        """Rows 3i..3i+3: leg i's contact-point translational Jacobian (WCS, w.r.t. v)."""
        self.foot_target = np.zeros(3 * n_legs)
        self.stance = np.zeros(n_legs, bool)
        self.normal_force_max = np.zeros(n_legs)
        """Bound on each stance foot's normal force [N] (it ramps up after touch-down)."""
        self.body_target = np.zeros(6)
        """Desired floating-base accelerations: angular then linear, WCS."""

    def copy(self) -> WbcProblem:
        copied = WbcProblem.__new__(WbcProblem)
        copied.__dict__ = {name: value.copy() for name, value in self.__dict__.items()}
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

    Equality rows: the six floating-base rows of the dynamics, then three per stance foot
    (its acceleration). Inequality rows: four friction faces per stance foot, then one row
    per joint torque (tau = T x + h_j). Variable bounds: the normal forces. The tangential
    bounds of the formulation before are implied by the pyramid and the normal bound, so
    they are left out (a redundant active constraint only makes an active-set solver's
    working set degenerate). A swinging foot's force is no variable at all: it is zero.

    Allocated once; WbcQp.build overwrites the values that change. The friction rows and
    the lower normal-force bound never change.
    """

    def __init__(self, nv: int, k: int, n_legs: int, weights: WbcWeights):
        nj = len(weights.effort_limits)
        self.k = k
        self.n = n = nv + 3 * k
        self.n_eq = 6 + 3 * k
        self.n_in = 4 * k + nj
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
        self.torque_rows = slice(self.n_eq + 4 * k, m)
        # tau = T x + h_j: the joint rows of the dynamics, solved for the torques; T is
        # the torque rows of A (a view).
        self.T = self.A[self.torque_rows]
        self.h_joint = np.zeros(nj)
        self.diagonal = self.H.reshape(-1)[:: n + 1]  # a view: H's diagonal
        # What the body task and the regularization add to it.
        self.diagonal_constant = np.full(n, 2.0 * weights.regularization)
        self.diagonal_constant[:6] += 2.0 * weights.body_weight
        # The costs as one least-squares stack |K x + r|^2 / 2 (H = K'K, g = K'r): the
        # torque rows (scaled T), then the swing-task rows (scaled foot Jacobian rows).
        self.K = np.zeros((nj + 3 * n_legs, n))
        self.r = np.zeros(nj + 3 * n_legs)
        self.stance_jacobian = self.A[6 : self.n_eq, :nv]  # a view: the stance rows
        self.normal_force_max = self.x_upper[nv + 2 :: 3]  # a view
        self.x_lower[nv + 2 :: 3] = weights.min_normal_force
        for j in range(k):
            for face, (axis, sign) in enumerate(FRICTION_SIGNS):
                row = self.n_eq + 4 * j + face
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
        # feet's rows of the stacked Jacobian, the stance legs, and each Jacobian row's
        # factor in K: sqrt(2 swing_weight) for a swinging foot's, 0 for a stance foot's.
        self._subsets = {}
        for bits in range(2**n_legs):
            stance = np.array([(bits >> i) & 1 for i in range(n_legs)], bool)
            rows = (3 * np.flatnonzero(stance)[:, None] + np.arange(3)).ravel()
            row_factor = np.repeat(np.sqrt(2.0 * weights.swing_weight) * ~stance, 3)
            self._subsets[stance.tobytes()] = (
                self.by_count[int(stance.sum())],
                rows,
                np.flatnonzero(stance),
                row_factor[:, None],
                -row_factor,
            )
        self._torque_factor = np.sqrt(2.0 * (weights.regularization + weights.torque_weight))
        self._rows = self._subsets[np.ones(n_legs, bool).tobytes()][1]

    def build(self, p: WbcProblem) -> StanceQp:
        """Fills in the QP of ``p``'s stance legs and returns it."""
        w, nv = self.weights, self.nv
        qp, rows, legs, row_factor, target_factor = self._subsets[p.stance.tobytes()]
        self.current, self._rows = qp, rows
        H, g, A, T, n_eq = qp.H, qp.g, qp.A, qp.T, qp.n_eq
        J = p.foot_jacobian
        J_stance = qp.stance_jacobian
        np.take(J, rows, axis=0, out=J_stance)
        # The torque map T = [M_j, -J_j^T] and the torque cost
        # (regularization + torque_weight) |T x + h_j|^2.
        T[:, :nv] = p.mass_matrix[6:]
        np.negative(J_stance[:, 6:].T, out=T[:, nv:])
        h_joint = qp.h_joint
        h_joint[:] = p.bias[6:]
        # Costs (x 2 for the 1/2 x'Hx form): (regularization + torque_weight) |T x + h_j|^2
        # and swing_weight |J_i vdot - target_i|^2 over the swinging legs, as K and r ...
        K, r, nj = qp.K, qp.r, self.n_joints
        np.multiply(T, self._torque_factor, out=K[:nj])
        np.multiply(J, row_factor, out=K[nj:, :nv])
        np.multiply(h_joint, self._torque_factor, out=r[:nj])
        np.multiply(p.foot_target, target_factor, out=r[nj:])
        np.dot(K.T, K, out=H)
        np.dot(K.T, r, out=g)
        # ... then the body task on the floating base's accelerations and the
        # regularization.
        qp.diagonal += qp.diagonal_constant
        g[:6] -= (2.0 * w.body_weight) * p.body_target

        # Equalities: floating-base dynamics M_b vdot - J_b^T f = -h_b, stance feet.
        A[:6, :nv] = p.mass_matrix[:6]
        np.negative(J_stance[:, :6].T, out=A[:6, nv:])
        np.negative(p.bias[:6], out=qp.lower[:6])
        np.take(p.foot_target, rows, out=qp.lower[6:n_eq])
        qp.upper[:n_eq] = qp.lower[:n_eq]
        np.take(p.normal_force_max, legs, out=qp.normal_force_max)
        # Torque limits: -limit <= T x + h_j <= limit (T is A's torque rows already).
        np.subtract(-w.effort_limits, h_joint, out=qp.lower[qp.torque_rows])
        np.subtract(w.effort_limits, h_joint, out=qp.upper[qp.torque_rows])
        return qp

    def torques(self, x: np.ndarray) -> np.ndarray:
        """The joint torques of solution x of the last build."""
        qp = self.current
        return qp.T @ x + qp.h_joint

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
