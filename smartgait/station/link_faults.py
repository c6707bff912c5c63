"""The robot link's faults, played by the simulated station (``disturbances.link_faults``)."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector

from smartgait.joint_command import PD_BLOCKS, damping_pd
from smartgait.scenario import LinkFault as LinkFaultConfig
from smartgait.timing import TimedLeafSystem


class SimulatedLinkFaults(TimedLeafSystem):
    """Between the controller and the drives: reports the scenario's link faults as
    ``station_fault`` and, while one lasts, passes the damping command (no torque,
    damping gain ``damping_gain``) instead of the controller's, as the link does (it
    replaces every command by damping while it is at fault, whatever the fault).

    ::

                                       +---------------------+--> joint_torque (n)
        joint_torque_commanded (n) --->| SimulatedLinkFaults |--> joint_pd (4n)
        joint_pd_commanded (4n) ------>|                     |--> station_fault (1)
                                       +---------------------+

    ``joint_pd_commanded`` is optional (unconnected: no PD command, zeros out).
    """

    def __init__(self, faults: list[LinkFaultConfig], num_joints: int, damping_gain: float):
        super().__init__()
        self.set_name("link_faults")
        self._faults = [(f.start, f.end, int(f.code)) for f in faults]
        self._damping = damping_pd(num_joints, damping_gain)
        self._no_pd = np.zeros(PD_BLOCKS * num_joints)
        self._torque = self.DeclareVectorInputPort("joint_torque_commanded", num_joints)
        self._pd = self.DeclareVectorInputPort("joint_pd_commanded", PD_BLOCKS * num_joints)
        self.DeclareVectorOutputPort("joint_torque", BasicVector(num_joints), self._calc_torque)
        self.DeclareVectorOutputPort("joint_pd", BasicVector(PD_BLOCKS * num_joints), self._calc_pd)
        self.DeclareVectorOutputPort(
            "station_fault",
            BasicVector(1),
            lambda context, output: output.SetFromVector([self.code(context.get_time())]),
            prerequisites_of_calc={self.time_ticket()},
        )

    def code(self, t: float) -> int:
        """The fault code at time t (0: healthy); the first listed wins an overlap."""
        return next((code for start, end, code in self._faults if start <= t < end), 0)

    def _damping_now(self, context) -> bool:
        return self.code(context.get_time()) != 0

    def _calc_torque(self, context, output) -> None:
        if self._damping_now(context):
            output.SetFromVector(np.zeros(output.size()))
        else:
            output.SetFromVector(self._torque.Eval(context))

    def _calc_pd(self, context, output) -> None:
        if self._damping_now(context):
            output.SetFromVector(self._damping)
        elif self._pd.HasValue(context):
            output.SetFromVector(self._pd.Eval(context))
        else:
            output.SetFromVector(self._no_pd)
