"""Hands the joints from the stand-up controller to the walking controller."""

from __future__ import annotations

from pydrake.systems.framework import BasicVector, LeafSystem


class TorqueSwitch(LeafSystem):
    """Passes ``startup_torque`` before ``switch_time`` and ``walking_torque`` after.

    Both inputs come from controllers that hold their outputs in discrete state, so the
    pass-through makes no algebraic loop.

    ::

                                 +--------------+
        startup_torque (18) ---->|              |
        walking_torque (18) ---->| TorqueSwitch |--> joint_torque_commanded (18)
                                 +--------------+
    """

    def __init__(self, size: int, switch_time: float):
        super().__init__()
        self.set_name("torque_switch")
        self._switch_time = switch_time
        self._startup = self.DeclareVectorInputPort("startup_torque", size)
        self._walking = self.DeclareVectorInputPort("walking_torque", size)
        self.DeclareVectorOutputPort("joint_torque_commanded", BasicVector(size), self._calc)

    def _calc(self, context, output) -> None:
        port = self._walking if context.get_time() >= self._switch_time else self._startup
        output.SetFromVector(port.Eval(context))
