"""One leg on a floating base: the model module A's swing cost is computed on.

The base frame is the leg's LCS (origin at the hip joint, BCS axes). The leg's bodies,
inertias, joint frames, axes, limits, damping, gear ratios and rotor inertias are copied
from the full robot's parsed model, so the single leg is the same leg, reflected rotor
inertia included. The base has no mass: held at rest, the generalized force on it from
inverse dynamics is then exactly the leg's reaction wrench on the fuselage (paper eq. 5,
tau_FB), with nothing of the fuselage's own weight in it.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    RevoluteJoint,
    SpatialInertia,
)

from smartgait.robot.description import JOINT_KINDS, RobotDescription, add_robot_to_plant

BASE_NAME = "fuselage"


@dataclasses.dataclass(frozen=True)
class SingleLegModel:
    """A finalized single-leg plant and where things are in it.

    Attributes:
        plant: continuous MultibodyPlant with a free base and three revolute joints.
        leg: leg name.
        joint_names: ``<leg>_hip``, ``<leg>_thigh``, ``<leg>_shank``.
        q_joint_index, v_joint_index: the joints' entries in q and v.
        v_base_index: the base's 6 entries in v ([angular; linear], base frame = world
            while the base is at the identity pose).
        q_base_quaternion_w: index of the base quaternion's w in q (x, y, z, then the
            position, follow).
    """

    plant: MultibodyPlant
    leg: str
    joint_names: tuple[str, ...]
    q_joint_index: np.ndarray
    v_joint_index: np.ndarray
    v_base_index: np.ndarray
    q_base_quaternion_w: int

    def set_base_at_rest(self, context) -> None:
        """Base at the identity pose with zero velocity (the LCS never moves in itself)."""
        base = self.plant.GetBodyByName(BASE_NAME)
        self.plant.SetFreeBodyPose(context, base, RigidTransform())
        v = self.plant.GetVelocities(context)
        v[self.v_base_index] = 0.0
        self.plant.SetVelocities(context, v)


def make_single_leg_plant(robot: RobotDescription, leg: str) -> SingleLegModel:
    """Builds the floating-base single-leg plant of ``leg`` from the robot's model."""
    robot.leg_index(leg)  # clear error for an unknown leg
    full = MultibodyPlant(0.0)
    instance = add_robot_to_plant(full, robot.params)
    full.Finalize()
    hip_position = robot.hip_positions[leg]

    plant = MultibodyPlant(0.0)
    model = plant.AddModelInstance(f"{robot.name}_{leg}_leg")
    base = plant.AddRigidBody(BASE_NAME, model, SpatialInertia.Zero())
    parent_frame = base.body_frame()
    joint_names = []
    for kind in JOINT_KINDS:
        joint = full.GetJointByName(f"{leg}_{kind}", instance)
        child = joint.child_body()
        body = plant.AddRigidBody(child.name(), model, child.default_spatial_inertia())
        X_PF = joint.frame_on_parent().GetFixedPoseInBodyFrame()
        if kind == JOINT_KINDS[0]:  # the hip hangs on the body: re-express it in the LCS
            X_PF = RigidTransform(-hip_position) @ X_PF
        X_CM = joint.frame_on_child().GetFixedPoseInBodyFrame()
        frame_on_parent = plant.AddFrame(
            FixedOffsetFrame(f"{joint.name()}_parent", parent_frame, X_PF)
        )
        frame_on_child = plant.AddFrame(
            FixedOffsetFrame(f"{joint.name()}_child", body.body_frame(), X_CM)
        )
        new_joint = plant.AddJoint(
            RevoluteJoint(
                joint.name(),
                frame_on_parent,
                frame_on_child,
                joint.revolute_axis(),
                joint.position_lower_limits()[0],
                joint.position_upper_limits()[0],
                joint.default_damping(),
            )
        )
        new_joint.set_velocity_limits(joint.velocity_lower_limits(), joint.velocity_upper_limits())
        source = next(
            full.get_joint_actuator(a)
            for a in full.GetJointActuatorIndices(instance)
            if full.get_joint_actuator(a).joint().index() == joint.index()
        )
        actuator = plant.AddJointActuator(source.name(), new_joint, source.effort_limit())
        actuator.set_default_gear_ratio(source.default_gear_ratio())
        actuator.set_default_rotor_inertia(source.default_rotor_inertia())
        joint_names.append(joint.name())
        parent_frame = body.body_frame()
    foot = full.GetFrameByName(f"{leg}_foot", instance)
    plant.AddFrame(
        FixedOffsetFrame(
            foot.name(),
            plant.GetBodyByName(foot.body().name(), model).body_frame(),
            foot.GetFixedPoseInBodyFrame(),
        )
    )
    plant.Finalize()
    joints = [plant.GetJointByName(n, model) for n in joint_names]
    base_joint_v = plant.GetBodyByName(BASE_NAME).floating_velocities_start_in_v()
    return SingleLegModel(
        plant=plant,
        leg=leg,
        joint_names=tuple(joint_names),
        q_joint_index=np.array([j.position_start() for j in joints]),
        v_joint_index=np.array([j.velocity_start() for j in joints]),
        v_base_index=np.arange(base_joint_v, base_joint_v + 6),
        q_base_quaternion_w=plant.GetBodyByName(BASE_NAME).floating_positions_start(),
    )


__all__ = ["BASE_NAME", "SingleLegModel", "make_single_leg_plant"]
