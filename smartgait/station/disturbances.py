"""Scripted disturbances applied to the simulated robot as external spatial forces."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce, MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.systems.framework import LeafSystem

from smartgait.scenario import Disturbances


class DisturbanceInjector(LeafSystem):
    """Applies the scenario's body kicks and foot drags.

    A kick of impulse J over duration d is a constant force J/d at the body's centre of
    mass; a drag is a constant force at a foot centre. Both act while
    ``start - dt/2 <= t < end - dt/2``, so a discrete plant with step dt sees exactly
    round(duration/dt) steps of force and the delivered impulse matches the request.

    ::

                     +---------------------+
                     | DisturbanceInjector |--> spatial_forces
                     +---------------------+   (list of ExternallyAppliedSpatialForce)
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        instance: ModelInstanceIndex,
        disturbances: Disturbances,
        time_step: float,
    ):
        super().__init__()
        self.set_name("disturbances")
        body = plant.GetBodyByName("body", instance)
        half = 0.5 * time_step
        self._pushes = []  # (start, end, body index, point in body frame, force in world)
        for kick in disturbances.body_kicks:
            direction = np.asarray(kick.direction, float)
            force = kick.impulse / kick.duration * direction / np.linalg.norm(direction)
            self._pushes.append(
                (
                    kick.time - half,
                    kick.time + kick.duration - half,
                    body.index(),
                    body.default_com(),
                    force,
                )
            )
        for drag in disturbances.foot_drags:
            foot = plant.GetFrameByName(f"{drag.leg}_foot", instance)
            point = foot.GetFixedPoseInBodyFrame().translation()
            self._pushes.append(
                (
                    drag.start - half,
                    drag.end - half,
                    foot.body().index(),
                    point,
                    np.asarray(drag.force, float),
                )
            )
        self.DeclareAbstractOutputPort(
            "spatial_forces",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc_forces,
        )

    def _calc_forces(self, context, output) -> None:
        t = context.get_time()
        forces = []
        for start, end, body_index, point, force in self._pushes:
            if start <= t < end:
                applied = ExternallyAppliedSpatialForce()
                applied.body_index = body_index
                applied.p_BoBq_B = point
                applied.F_Bq_W = SpatialForce(np.zeros(3), force)
                forces.append(applied)
        output.set_value(forces)
