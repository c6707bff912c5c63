"""The simulated joint drives (smartgait.joint_command has their law)."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector

from smartgait.joint_command import PD_BLOCKS, drive_torque, split_pd
from smartgait.timing import TimedLeafSystem


class JointDrives(TimedLeafSystem):
    """The simulated drives: the commanded torque plus the PD law of
    ``joint_pd_commanded`` (if connected) on the encoder readings, saturated at the peak
    torque, at the plant's rate (an output, so every plant step sees it).

    ::

                                      +-------------+
        joint_torque_commanded (n) -->|             |
        joint_pd_commanded (4n) ----->| JointDrives |--> joint_torque (n)
        joint_position (n) ---------->|             |
        joint_velocity (n) ---------->|             |
                                      +-------------+
    """

    def __init__(self, effort_limits: np.ndarray):
        super().__init__()
        self.set_name("joint_drives")
        self._limits = np.asarray(effort_limits, float)
        n = self._n = len(self._limits)
        self._torque = self.DeclareVectorInputPort("joint_torque_commanded", n)
        self._pd = self.DeclareVectorInputPort("joint_pd_commanded", PD_BLOCKS * n)
        self._q = self.DeclareVectorInputPort("joint_position", n)
        self._v = self.DeclareVectorInputPort("joint_velocity", n)
        self.DeclareVectorOutputPort("joint_torque", BasicVector(n), self._calc)

    def _calc(self, context, output) -> None:
        tau = self._torque.Eval(context)
        if self._pd.HasValue(context):
            pd = self._pd.Eval(context)
            if pd[2 * self._n :].any():  # a gain: the PD law (else the torque alone)
                q_d, qd_d, kp, kd = split_pd(pd, self._n)
                tau = drive_torque(
                    tau, q_d, qd_d, kp, kd, self._q.Eval(context), self._v.Eval(context)
                )
        output.SetFromVector(np.clip(tau, -self._limits, self._limits))
