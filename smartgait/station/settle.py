"""Where a start pose comes to rest on the terrain, when placing it on the ground's plane
is not enough (a box under the robot).

The station places a start pose on the ground's plane (flat ground or a slope) exactly.
A box under the robot (under its belly, say) is another matter: where the robot rests
depends on what touches what, and the honest answer is the physics'. So the pose is
lifted just clear of the boxes and dropped, joints locked at the pose's angles (held, as
the drives hold them at start-up), on a plant with the scenario's own physics; the run
starts from the body pose it came to rest in.
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from smartgait.robot.description import add_robot_to_plant, leg_joint_names
from smartgait.robot.parameters import RobotParameters
from smartgait.scenario import Scenario, ScenarioError
from smartgait.station.terrain import BOX_GEOMETRY_PREFIX, add_terrain

CLEARANCE = 0.005
"""The pose is dropped from this far above the highest box it would cut into [m]."""
SETTLE_TIMEOUT = 3.0
"""Longest the robot may take to come to rest [s] (simulated)."""
CHECK_PERIOD = 0.05
"""How often the settling robot's speed is checked [s]."""
REST_SPEED = 0.01
"""At rest: over a check period the body moves slower than this on average [m/s] and
turns slower than this [rad/s] (averaged: point contact between the body's box and a
box's edge chatters at a few hundredths of a rad/s while going nowhere)..."""
REST_CHECKS = 4
"""...at this many checks in a row."""


def _box_penetration(plant, plant_context) -> float:
    """Deepest penetration [m] of the robot into a box (0 if none)."""
    query = plant.get_geometry_query_input_port().Eval(plant_context)
    inspector = query.inspector()
    deepest = 0.0
    for pair in query.ComputePointPairPenetration():
        names = (inspector.GetName(pair.id_A), inspector.GetName(pair.id_B))
        if any(name.startswith(BOX_GEOMETRY_PREFIX) for name in names):
            deepest = max(deepest, pair.depth)
    return deepest


def settle_on_boxes(
    scenario: Scenario, params: RobotParameters, X_WB: RigidTransform, q: np.ndarray
) -> RigidTransform:
    """The body pose where the robot, joints locked at ``q``, comes to rest when started
    at ``X_WB`` on the ground's plane: ``X_WB`` itself if the pose cuts into no box.

    Raises:
        ScenarioError: the robot is still moving after SETTLE_TIMEOUT (it slides off, or
            tumbles), naming its speed: move the start pose or the boxes.
    """
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(scenario.plant_config, builder)
    instance = add_robot_to_plant(plant, params, Parser(plant))
    add_terrain(plant, scenario.terrain)
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    body = plant.GetBodyByName("body", instance)
    joints = [plant.GetJointByName(name, instance) for name in leg_joint_names(params.leg_names)]
    for joint, angle in zip(joints, q, strict=True):
        joint.set_angle(plant_context, angle)
    plant.SetFreeBodyPose(plant_context, body, X_WB)
    depth = _box_penetration(plant, plant_context)
    if depth <= 0.0:
        return X_WB
    # Lift straight up until nothing touches a box, then a little more.
    lift = 0.0
    while depth > 0.0:
        lift += depth + 1e-3
        pose = RigidTransform(X_WB.rotation(), X_WB.translation() + [0.0, 0.0, lift])
        plant.SetFreeBodyPose(plant_context, body, pose)
        depth = _box_penetration(plant, plant_context)
    pose = RigidTransform(X_WB.rotation(), X_WB.translation() + [0.0, 0.0, lift + CLEARANCE])
    plant.SetFreeBodyPose(plant_context, body, pose)
    for joint in joints:
        joint.Lock(plant_context)
    simulator = Simulator(diagram, context)
    at_rest, speed = 0, np.inf
    before = pose
    while context.get_time() < SETTLE_TIMEOUT:
        simulator.AdvanceTo(context.get_time() + CHECK_PERIOD)
        after = plant.EvalBodyPoseInWorld(plant_context, body)
        moved = np.linalg.norm(after.translation() - before.translation())
        turned = (before.rotation().inverse() @ after.rotation()).ToAngleAxis().angle()
        speed = max(moved, turned) / CHECK_PERIOD
        at_rest = at_rest + 1 if speed < REST_SPEED else 0
        if at_rest >= REST_CHECKS:
            return after
        before = after
    raise ScenarioError(
        f"initial_pose: started above the terrain.boxes under it, the robot is still moving "
        f"after {SETTLE_TIMEOUT} s (body speed {speed:.3g}, at rest below {REST_SPEED}): "
        "move initial_pose.position or the boxes"
    )
