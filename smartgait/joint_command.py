"""The joint command's layout and the drives' control law, shared by the controller, the
stations and the robot side of the link.

A joint command is a torque plus, optionally, a PD law the drives close at their own
rate (``joint_pd_commanded``: targets and gains), so no link delay enters the loop. The
stand-up controller sends one (a stiff joint PD through a few milliseconds of link delay
rocks the body), and so does damping. The simulated station and smartgait-bridge apply
``drive_torque``; a real robot's drives apply the protocol's ``pd`` mode, which is the
same law (docs/hardware_protocol.md).
"""

from __future__ import annotations

import numpy as np

PD_BLOCKS = 4
"""``joint_pd_commanded`` = [q_desired, qdot_desired, kp, kd], n entries each."""
MAX_KP = 1000.0
"""[N m/rad] The largest stiffness a PD command may ask of a drive..."""
MAX_KD = 50.0
"""[N m s/rad] ...and the largest damping."""


def split_pd(pd: np.ndarray, n: int):
    """(q_desired, qdot_desired, kp, kd) of a PD command vector."""
    pd = np.asarray(pd, float)
    return pd[:n], pd[n : 2 * n], pd[2 * n : 3 * n], pd[3 * n :]


def no_pd(n: int) -> np.ndarray:
    """The PD command of none (the torque alone)."""
    return np.zeros(PD_BLOCKS * n)


def damping_pd(n: int, kd: float) -> np.ndarray:
    """The PD command of pure damping: -kd x joint speed, no stiffness."""
    return np.concatenate([np.zeros(3 * n), np.full(n, kd)])


def drive_torque(tau_ff, q_desired, qdot_desired, kp, kd, q, v) -> np.ndarray:
    """tau_ff + kp (q_desired - q) + kd (qdot_desired - v), per joint (unsaturated)."""
    return tau_ff + kp * (q_desired - q) + kd * (qdot_desired - v)
