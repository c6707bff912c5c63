"""Closed-form leg kinematics against the MultibodyPlant, and the single-leg model."""

import numpy as np
import pytest
from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable, MultibodyForces

from smartgait.robot.description import add_robot_to_plant
from smartgait.robot.leg_kinematics import WorkspaceError
from smartgait.robot.single_leg import make_single_leg_plant


@pytest.fixture(scope="module")
def full_plant(robot):
    plant = MultibodyPlant(0.0)
    add_robot_to_plant(plant, robot.params)
    plant.Finalize()
    return plant


def random_joint_angles(robot, rng):
    """Random angles near the stance, inside the limits."""
    q = robot.standing_joint_positions() + rng.normal(0.0, 0.25, robot.num_joints)
    return np.clip(q, robot.position_lower + 0.01, robot.position_upper - 0.01)


def test_forward_kinematics_matches_the_plant(robot, full_plant):
    rng = np.random.default_rng(1)
    context = full_plant.CreateDefaultContext()
    body = full_plant.GetBodyByName("body")
    for _ in range(5):
        q = random_joint_angles(robot, rng)
        positions = full_plant.GetPositions(context)
        for name, angle in zip(robot.joint_names, q, strict=True):
            positions[full_plant.GetJointByName(name).position_start()] = angle
        full_plant.SetPositions(context, positions)
        feet = robot.feet_bcs(q)
        for leg in robot.leg_names:
            foot = full_plant.GetFrameByName(f"{leg}_foot")
            expected = foot.CalcPose(context, body.body_frame()).translation()
            np.testing.assert_allclose(feet[leg], expected, atol=1e-12)


def test_inverse_kinematics_round_trip_and_knee_branch(robot):
    rng = np.random.default_rng(2)
    for _ in range(20):
        q = random_joint_angles(robot, rng)
        for leg in robot.leg_names:
            kin = robot.legs[leg]
            q_leg = q[robot.leg_slice(leg)]
            p = kin.forward(q_leg)
            np.testing.assert_allclose(kin.inverse(p), q_leg, atol=1e-9)


def test_jacobian_matches_autodiff(robot):
    kin = robot.legs["FR"]
    q = robot.standing_joint_positions()[robot.leg_slice("FR")]
    q_ad = InitializeAutoDiff(q).flatten()
    gradient = ExtractGradient(kin.forward(q_ad))
    np.testing.assert_allclose(kin.jacobian(q), gradient, atol=1e-12)


def test_unreachable_foot_is_an_error_naming_it(robot):
    kin = robot.legs["BL"]
    with pytest.raises(WorkspaceError, match=r"leg BL: foot \[0.0, 0.07, -0.5\].*reaches"):
        kin.inverse([0.0, 0.07, -0.5])
    with pytest.raises(WorkspaceError, match="BL_hip"):
        kin.inverse(kin.forward([robot.legs["BL"].upper[0] + 0.2, -0.5, 1.0]))
    with pytest.raises(ValueError, match="'XX' is not a leg"):
        robot.leg_index("XX")


@pytest.mark.parametrize("leg", ["BR", "ML", "FL"])
def test_single_leg_plant_is_the_same_leg(robot, full_plant, leg):
    model = make_single_leg_plant(robot, leg)
    plant = model.plant
    assert plant.num_velocities() == 9  # 6 base + 3 joints, as the paper's M in R^{9x9}
    context = plant.CreateDefaultContext()
    model.set_base_at_rest(context)
    rng = np.random.default_rng(3)
    q = robot.standing_joint_positions()[robot.leg_slice(leg)] + rng.normal(0, 0.2, 3)
    qd, qdd = rng.normal(0, 2, 3), rng.normal(0, 20, 3)
    positions = plant.GetPositions(context)
    positions[model.q_joint_index] = q
    plant.SetPositions(context, positions)
    v = np.zeros(9)
    v[model.v_joint_index] = qd
    plant.SetVelocities(context, v)
    a = np.zeros(9)
    a[model.v_joint_index] = qdd
    forces = MultibodyForces(plant)
    plant.CalcForceElementsContribution(context, forces)  # gravity and damping
    tau_leg = plant.CalcInverseDynamics(context, a, forces)

    full_context = full_plant.CreateDefaultContext()
    joints = [full_plant.GetJointByName(name) for name in model.joint_names]
    positions = full_plant.GetPositions(full_context)
    v_full = np.zeros(full_plant.num_velocities())
    a_full = np.zeros_like(v_full)
    for joint, qi, qdi, qddi in zip(joints, q, qd, qdd, strict=True):
        positions[joint.position_start()] = qi
        v_full[joint.velocity_start()] = qdi
        a_full[joint.velocity_start()] = qddi
    full_plant.SetPositions(full_context, positions)
    full_plant.SetVelocities(full_context, v_full)
    full_forces = MultibodyForces(full_plant)
    full_plant.CalcForceElementsContribution(full_context, full_forces)
    tau_full = full_plant.CalcInverseDynamics(full_context, a_full, full_forces)
    index = [j.velocity_start() for j in joints]
    np.testing.assert_allclose(tau_leg[model.v_joint_index], tau_full[index], atol=1e-10)
    # Held at rest, the base carries the leg's weight (its force is up, about m g).
    leg_mass = sum(
        plant.get_body(b).default_mass()
        for b in plant.GetBodyIndices(plant.GetModelInstanceByName(f"{robot.name}_{leg}_leg"))
    )
    assert leg_mass == pytest.approx(
        robot.params.hip_link.mass + robot.params.thigh.mass + robot.params.shank.mass
    )
    # Reflected rotor inertia is in the mass matrix.
    M = plant.CalcMassMatrix(context)
    reflected = robot.params.gear_ratio**2 * robot.params.rotor_inertia
    assert M[model.v_joint_index[2], model.v_joint_index[2]] > reflected


def test_all_legs_in_one_pass_match_each_leg(robot):
    from smartgait.robot.all_legs import AllLegsKinematics

    rng = np.random.default_rng(3)
    kinematics = AllLegsKinematics(robot)
    for _ in range(5):
        q = random_joint_angles(robot, rng)
        qd = rng.uniform(-3, 3, robot.num_joints)
        offset = rng.uniform(-0.03, 0.03, 3)
        feet = kinematics.feet_bcs(q)
        jacobians = kinematics.jacobians(q)
        both_feet, velocities = kinematics.feet_and_rolling_velocities(q, qd, offset)
        np.testing.assert_allclose(both_feet, feet, atol=1e-12)
        for i, leg in enumerate(robot.leg_names):
            one, sl = robot.legs[leg], robot.leg_slice(leg)
            np.testing.assert_allclose(feet[i], robot.feet_bcs(q)[leg], atol=1e-12)
            np.testing.assert_allclose(jacobians[i], one.jacobian(q[sl]), atol=1e-12)
            expected = one.rolling_point_velocity(q[sl], qd[sl], offset)
            np.testing.assert_allclose(velocities[i], expected, atol=1e-12)


def test_floating_base_feet_match_drake(robot):
    """FloatingBaseFeet against Drake's on the control plant, at random states (any
    orientation, joints near the stance and anywhere in their limits, fast motion): each
    point's translational Jacobian, bias acceleration and velocity, each foot centre. The
    point is fixed in the foot frame at the offset's place this instant, the way the
    whole-body controller asked Drake for its contact points."""
    from smartgait.control.static_support import make_control_plant
    from smartgait.robot.all_legs import FloatingBaseFeet

    plant = make_control_plant(robot)
    context = plant.CreateDefaultContext()
    instance = plant.GetModelInstanceByName(robot.name)
    body = plant.GetBodyByName("body", instance)
    joints = [plant.GetJointByName(name, instance) for name in robot.joint_names]
    # The layout FloatingBaseFeet's velocities assume: [w_WB, v_WB, joint rates].
    assert body.floating_positions_start() == 0 and body.floating_velocities_start_in_v() == 0
    assert [j.position_start() for j in joints] == list(range(7, 7 + robot.num_joints))
    assert [j.velocity_start() for j in joints] == list(range(6, 6 + robot.num_joints))
    frames = [plant.GetFrameByName(f"{leg}_foot", instance) for leg in robot.leg_names]
    world, wrt = plant.world_frame(), JacobianWrtVariable.kV
    offset = np.array([0.012, -0.007, -0.02])  # any offset, not only straight down
    feet = FloatingBaseFeet(robot, offset)
    rng = np.random.default_rng(7)
    worst = dict.fromkeys(("jacobian", "bias", "velocity", "centre"), 0.0)
    for trial in range(12):
        quaternion = rng.normal(size=4)
        quaternion /= np.linalg.norm(quaternion)
        if trial % 2:
            q = random_joint_angles(robot, rng)
        else:
            q = rng.uniform(robot.position_lower, robot.position_upper)
        v = rng.normal(0.0, 3.0, plant.num_velocities())
        scale = rng.choice([0.0, 1.0, 0.6], len(frames))
        feet.state[:] = np.r_[quaternion, rng.normal(size=3), q, v]
        plant.SetPositionsAndVelocities(context, feet.state)
        feet.update(scale)
        p_WB = body.EvalPoseInWorld(context).translation()
        for i, frame in enumerate(frames):
            X_WF = frame.CalcPoseInWorld(context)
            point = X_WF.rotation().inverse() @ (scale[i] * offset)  # in the foot frame
            jacobian = plant.CalcJacobianTranslationalVelocity(
                context, wrt, frame, point, world, world
            )
            bias = plant.CalcBiasTranslationalAcceleration(context, wrt, frame, point, world, world)
            rows = slice(3 * i, 3 * i + 3)
            errors = {
                "jacobian": feet.jacobian[rows] - jacobian,
                "bias": feet.bias[i] - bias[:, 0],
                "velocity": feet.velocity[i] - jacobian @ v,
                "centre": feet.centres[i] - (X_WF.translation() - p_WB),
            }
            for name, error in errors.items():
                worst[name] = max(worst[name], float(np.abs(error).max()))
    assert max(worst.values()) < 1e-9, worst
