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
        self._leg_of_body = {body: k for k, body in enumerate(self._bodies)}
        self._results = self.DeclareAbstractInputPort(
            "contact_results", AbstractValue.Make(ContactResults())
        )
        self.DeclareVectorOutputPort("foot_forces", BasicVector(3 * len(self._bodies)), self._calc)

    def _calc(self, context, output) -> None:
        results: ContactResults = self._results.Eval(context)
        forces = np.zeros((len(self._bodies), 3))
        leg_of_body = self._leg_of_body
        # Each binding call costs microseconds: read every pair's bodies and force once.
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            a, b = (
                leg_of_body.get(int(info.bodyA_index())),
                leg_of_body.get(int(info.bodyB_index())),
            )
            if a is None and b is None:
                continue
            f_on_b = info.contact_force()  # on body B, WCS
            if b is not None:
                forces[b] += f_on_b
            if a is not None:
                forces[a] -= f_on_b
        output.SetFromVector(forces.ravel())
