"""The walking cost of eq. (14) for a speed and a (period, duty) pair, tripod gait.

    J_st = sum_legs J_sw,leg + int_0^T sum_stance ( alpha |tau_J + tau_c*|^2
                                                   + beta P+(tau_J + tau_c*, q_dot) ) dt

- J_sw,leg: each leg's optimized swing cost from the swing library at (v, T_sw, duty)
  (the paper multiplies one leg's J_sw by 6; the library has every leg's own).
- Stance legs move on straight lines in the BCS from touch-down (p_nom + v T_c/2) to
  lift-off (p_nom - v T_c/2) at -v. tau_J is the leg's own dynamics along that line
  (single-leg inverse dynamics, as eq. 5), tau_c* the support torques of the force-
  distribution QP (eq. 13) for the legs in stance at that instant.
- P+ is the positive mechanical power, joint by joint (no regeneration), as in module A.

Compared per unit time: J_st / T. The paper's per-cycle integral would favour short
periods at a fixed speed (a shorter cycle simply integrates over less time), so the
figure of merit here is the cost rate, the energy per second of walking at that speed.

A pair is infeasible when the stance stroke leaves a leg's workspace, when a swing is
outside the library, or when the support QP cannot balance the body.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from smartgait.cycle.force_distribution import ForceDistribution
from smartgait.robot.description import RobotDescription
from smartgait.swing.leg_dynamics import SwingLegDynamics
from smartgait.swing.library import SwingLibrary

STANCE_MARGIN = 0.02
"""Stance feet keep this far [m] inside the leg's reach: at the very edge the knee is
straight, the leg singular, and a walking controller cannot hold it there."""
BALANCE_TOLERANCE = 1e-3
"""A support solution must balance the weight to this share of it."""
MIN_HANDOVER = 0.012
"""[s] At every hand-over the legs that lift stay down this long after the others touch
down (double support): a pair with less is infeasible. The walking controller needs it
(a touch-down a few ticks late, with the others already lifting, leaves the body on too
few legs): at 0.7-0.9 m/s the table's duty 0.5 (no overlap, T 0.35-0.45 s) gave 131-389
failed QP solves and falls, duty 0.55 at the same periods (17-22 ms) walked cleanly
(diagrams/envelope.py); the paper's fixed pair, T 0.7 s and duty 0.52 (14 ms), walks
cleanly too. 12 ms is 6 control ticks."""
HANDOVER_SAMPLES = 400
"""Times per cycle at which the double-support rule is checked."""


@dataclasses.dataclass
class CycleCost:
    feasible: bool
    reason: str  # why not, when not
    cost_rate: float  # J_st / T [cost units per second]
    swing: float  # sum of J_sw over the legs, per cycle
    stance: float  # the stance integral, per cycle
    mean_sq_torque: float  # mean over the cycle of the sum of squared stance torques


class WalkingCost:
    """Evaluates eq. (14) for ``robot`` with its swing library, tripod gait."""

    def __init__(
        self,
        robot: RobotDescription,
        library: SwingLibrary,
        samples_per_cycle: int = 40,
        gait: str = "tripod",
    ):
        self.robot = robot
        self.library = library
        self.samples = samples_per_cycle
        self.offsets = robot.params.gaits[gait]
        weights = library.metadata["settings"]["weights"]
        self.alpha, self.beta = weights["alpha"], weights["beta"]
        self.eps = weights["power_smoothing"]
        self.support = ForceDistribution(robot)
        self.dynamics = {leg: SwingLegDynamics(robot, leg) for leg in robot.leg_names}
        self._q_stand = robot.standing_joint_positions()

    def evaluate(self, velocity: tuple[float, float], period: float, duty: float) -> CycleCost:
        robot = self.robot
        vx, vy = velocity
        swing_time, stance_time = (1.0 - duty) * period, duty * period
        swing_total = 0.0
        for leg in robot.leg_names:
            cost, why = self.library.swing_cost(leg, vx, vy, swing_time, duty)
            if cost is None:
                return self._infeasible(f"{leg} swing: {why}")
            swing_total += float(cost)
        if not self._hands_over(period, duty):
            return self._infeasible(
                f"less than {MIN_HANDOVER * 1e3:.0f} ms of double support at a hand-over"
            )
        v = np.array([vx, vy, 0.0])
        nominal = robot.standing_feet_lcs()
        for leg in robot.leg_names:  # both ends of every stance stroke must be in reach
            for end in (0.5, -0.5):
                p = nominal[leg] + v * stance_time * end
                if not robot.legs[leg].in_workspace(p, STANCE_MARGIN):
                    return self._infeasible(f"{leg} stance stroke leaves the workspace")
        stance_total, torque_sq = 0.0, 0.0
        dt = period / self.samples
        for k in range(self.samples):
            t = (k + 0.5) * dt
            q = self._q_stand.copy()
            stance, legs = {}, {}
            for leg in robot.leg_names:
                phase = (t / period - self.offsets[leg]) % 1.0
                stance[leg] = phase >= 1.0 - duty
                if not stance[leg]:
                    continue
                u = (phase - (1.0 - duty)) / duty  # 0 at touch-down, 1 at lift-off
                p = nominal[leg] + v * stance_time * (0.5 - u)
                kin = robot.legs[leg]
                if not kin.in_workspace(p, STANCE_MARGIN):
                    return self._infeasible(f"{leg} stance stroke leaves the workspace")
                state = self.dynamics[leg].evaluate(p, -v, np.zeros(3))
                q[robot.leg_slice(leg)] = state.q
                legs[leg] = state
            if sum(stance.values()) < 3:
                return self._infeasible("fewer than three legs on the ground")
            solution = self.support.solve(q, stance)
            if not solution.success or (
                np.linalg.norm(solution.residual[:3]) > BALANCE_TOLERANCE * self.support.weight
            ):
                return self._infeasible("the support QP cannot balance the body")
            for leg, state in legs.items():
                tau = state.tau_joint + solution.torques[leg]
                power = tau * state.qdot
                positive = float(np.sum(0.5 * (power + np.sqrt(power**2 + self.eps**2))))
                stance_total += (self.alpha * float(tau @ tau) + self.beta * positive) * dt
                torque_sq += float(tau @ tau) * dt
        total = swing_total + stance_total
        return CycleCost(True, "", total / period, swing_total, stance_total, torque_sq / period)

    def _hands_over(self, period: float, duty: float) -> bool:
        """Three legs down at every moment even with each touch-down MIN_HANDOVER late."""
        t = np.arange(HANDOVER_SAMPLES) * (period / HANDOVER_SAMPLES)
        late = MIN_HANDOVER / period
        down = np.zeros(HANDOVER_SAMPLES, dtype=int)
        for leg in self.robot.leg_names:
            phase = (t / period - self.offsets[leg]) % 1.0
            down += phase >= 1.0 - duty + late
        return bool(down.min() >= 3)

    @staticmethod
    def _infeasible(reason: str) -> CycleCost:
        return CycleCost(False, reason, np.inf, np.nan, np.nan, np.nan)
