"""Sim-only ground truth: the contact force on each foot."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import ContactResults
from pydrake.systems.framework import BasicVector

from smartgait.timing import TimedLeafSystem


class FootContactForces(TimedLeafSystem):
    """The total contact force on each foot's body (WCS), legs in the robot's order.

    ::

                             +-------------------+
        contact_results ---->| FootContactForces |--> foot_forces (3 x legs)
                             +-------------------+
    """

    def __init__(self, foot_body_indices):
        super().__init__()
        self.set_name("foot_contact_forces")
        self._bodies = [int(i) for i in foot_body_indices]
        self._results = self.DeclareAbstractInputPort(
            "contact_results", AbstractValue.Make(ContactResults())
        )
        self.DeclareVectorOutputPort("foot_forces", BasicVector(3 * len(self._bodies)), self._calc)

    def _calc(self, context, output) -> None:
        results: ContactResults = self._results.Eval(context)
        forces = np.zeros((len(self._bodies), 3))
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            f_on_b = info.contact_force()  # on body B, WCS
            for k, body in enumerate(self._bodies):
                if int(info.bodyB_index()) == body:
                    forces[k] += f_on_b
                elif int(info.bodyA_index()) == body:
                    forces[k] -= f_on_b
        output.SetFromVector(forces.ravel())
