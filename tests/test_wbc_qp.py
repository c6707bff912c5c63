"""The WBC's QP: the reduced formulation (accelerations and stance forces, DAQP) has the
optimum of the formulation it replaced (torques as variables, OSQP), active constraints
included; its pieces (workspace failure, orientation error, the problem log)."""

import numpy as np
import pytest
from pydrake.common.eigen_geometry import Quaternion
from pydrake.common.value import AbstractValue
from pydrake.math import RollPitchYaw, RotationMatrix
from pydrake.multibody.tree import JacobianWrtVariable

from smartgait.control.qp_workspace import DaqpWorkspace, QpWorkspace
from smartgait.control.wbc import WholeBodyController
from smartgait.control.wbc_qp import FullWbcQp, WbcQp, WbcWeights
from smartgait.geometry import orientation_error
from smartgait.messages import BodyState, GaitRhythm, LegRhythm, WbcStatus
from smartgait.scenario import ControllerConfig

CONVERGED = {"eps_abs": 1e-10, "eps_rel": 1e-10, "max_iter": 200000}


def standing_wbc(robot, swinging=(), body_velocity=(0.0, 0.0, 0.0), reference_offset=0.0):
    """A WBC and its context with the inputs of a robot at its standing pose, moving at
    ``body_velocity``, with ``swinging`` legs lifting at 0.2 m/s, and a body reference
    ``reference_offset`` [m] ahead of it."""
    wbc = WholeBodyController(robot, ControllerConfig(), friction=0.8)
    context = wbc.CreateDefaultContext()
    context.SetTime(1.0)
    body = BodyState(
        np.array([0, 0, 0.33]), RotationMatrix(), np.asarray(body_velocity, float), np.zeros(3)
    )
    q = robot.standing_joint_positions()
    wbc.GetInputPort("body_state").FixValue(context, body.to_vector())
    reference = np.r_[reference_offset, 0, 0.33, np.zeros(3), body_velocity, np.zeros(3)]
    wbc.GetInputPort("body_reference").FixValue(context, reference)
    wbc.GetInputPort("joint_position").FixValue(context, q)
    wbc.GetInputPort("joint_velocity").FixValue(context, np.zeros(robot.num_joints))
    feet = np.zeros((len(robot.leg_names), 9))
    wbc._take_inputs(body.to_vector(), q, np.zeros(robot.num_joints), reference, feet.ravel())
    instance = wbc._plant.GetModelInstanceByName(robot.name)
    for i, leg in enumerate(robot.leg_names):
        foot = wbc._plant.GetFrameByName(f"{leg}_foot", instance)
        feet[i, 0:3] = foot.CalcPoseInWorld(wbc._plant_context).translation() + [0, 0, 0.01]
        feet[i, 3:6] = [0.0, 0.0, 0.2]
    wbc.GetInputPort("foot_reference").FixValue(context, feet.ravel())
    legs = {leg: LegRhythm(swinging=leg in swinging) for leg in robot.leg_names}
    wbc.GetInputPort("rhythm").FixValue(context, AbstractValue.Make(GaitRhythm(legs=legs)))
    return wbc, context


def logged_problem(robot, swinging=(), body_velocity=(0.0, 0.0, 0.0), reference_offset=0.0):
    """The WbcProblem the WBC builds for the inputs of ``standing_wbc``, with the WBC and
    its update."""
    wbc, context = standing_wbc(robot, swinging, body_velocity, reference_offset)
    wbc.problem_log = []
    update = wbc.EvalUniquePeriodicDiscreteUpdate(context)
    assert len(wbc.problem_log) == 1
    return wbc, wbc.problem_log[0], update


def weights(robot, **overrides):
    values = dict(
        mu=0.64,
        min_normal_force=2.0,
        effort_limits=robot.effort_limits,
        body_weight=10.0,
        swing_weight=3.0,
        regularization=1e-4,
        torque_weight=0.0,
    )
    values.update(overrides)
    return WbcWeights(**values)


def solve_both(problem, w, nv, n_legs):
    """(torques, forces) of the reduced QP by DAQP and of the full QP by OSQP, converged."""
    reduced = WbcQp(nv, n_legs, w)
    qp = reduced.build(problem)
    x = DaqpWorkspace(qp.H, qp.g, qp.A, qp.all_lower, qp.all_upper, qp.n_eq).solve()
    assert x is not None
    full = FullWbcQp(nv, n_legs, w)
    full.build(problem)
    y = QpWorkspace(full.p_pattern, full.a_pattern, CONVERGED).solve(
        full.P, full.q, full.A, full.lower, full.upper
    )
    assert y is not None
    return (reduced.torques(x), reduced.forces(x)), (full.torques(y), full.forces(y))


TRIPOD = ("FL", "MR", "BL")


@pytest.mark.parametrize("swinging", [(), TRIPOD, ("FL",)], ids=["six", "tripod", "five"])
def test_reduced_qp_has_the_full_qps_optimum(robot, swinging):
    wbc, problem, _ = logged_problem(robot, swinging, body_velocity=(0.3, 0.0, 0.0))
    (tau, f), (tau_full, f_full) = solve_both(problem, wbc.qp.weights, wbc.qp.nv, wbc.qp.n_legs)
    np.testing.assert_allclose(tau, tau_full, atol=1e-3)
    np.testing.assert_allclose(f, f_full, atol=1e-3)
    # A swinging foot carries nothing, exactly; a stance foot at least the minimum.
    for i, leg in enumerate(robot.leg_names):
        if leg in swinging:
            assert np.all(f[3 * i : 3 * i + 3] == 0.0)
        else:
            assert f[3 * i + 2] >= 2.0 - 1e-9


def test_active_torque_limits_and_friction_are_the_full_qps_too(robot):
    """Limits low enough to bind (torques 4 N m, friction 0.15, normal force at most
    40 N) under a body reference 5 cm ahead: the optimum sits on them, and is still the
    full QP's."""
    wbc, problem, _ = logged_problem(robot, TRIPOD, reference_offset=0.05)
    problem.normal_force_max[:] = 40.0
    w = weights(robot, mu=0.15, effort_limits=np.full(robot.num_joints, 4.0))
    (tau, f), (tau_full, f_full) = solve_both(problem, w, wbc.qp.nv, wbc.qp.n_legs)
    np.testing.assert_allclose(tau, tau_full, atol=1e-3)
    np.testing.assert_allclose(f, f_full, atol=1e-3)
    assert np.abs(tau).max() == pytest.approx(4.0, abs=1e-6)  # a torque limit is active
    f = f.reshape(-1, 3)
    stance = f[:, 2] > 0
    tangential = np.abs(f[stance, :2]).max(axis=1) / f[stance, 2]
    assert np.all(tangential <= 0.15 + 1e-6)
    assert tangential.max() == pytest.approx(0.15, abs=1e-6)  # a friction face is active
    assert np.all(f[:, 2] <= 40.0 + 1e-6)


def test_torques_satisfy_the_dynamics(robot):
    """M vdot + h = [0; tau] + J^T f with vdot from the solution: the torques recovered
    from the joint rows are the ones that drive it."""
    wbc, problem, _ = logged_problem(robot, TRIPOD, body_velocity=(0.3, 0.0, 0.0))
    qp = wbc.qp.build(problem)
    x = DaqpWorkspace(qp.H, qp.g, qp.A, qp.all_lower, qp.all_upper, qp.n_eq).solve()
    vdot, tau, f = x[: wbc.qp.nv], wbc.qp.torques(x), wbc.qp.forces(x)
    residual = problem.mass_matrix @ vdot + problem.bias - problem.foot_jacobian.T @ f
    np.testing.assert_allclose(residual, np.r_[np.zeros(6), tau], atol=1e-8)


def test_the_problem_has_drakes_dynamics_and_foot_jacobians(robot):
    """The WBC's problem at its plant's state: the mass matrix and C v - tau_g (tau_g from
    the mass matrix) are Drake's, and so is the foot Jacobian (closed form,
    smartgait.robot.all_legs.FloatingBaseFeet): a stance foot's rows those of the shank's
    point at the ground contact, a swinging foot's those of its centre."""
    wbc, problem, _ = logged_problem(robot, TRIPOD, body_velocity=(0.3, 0.1, 0.0))
    plant, context = wbc._plant, wbc._plant_context
    np.testing.assert_allclose(problem.mass_matrix, plant.CalcMassMatrix(context), atol=1e-12)
    bias = plant.CalcBiasTerm(context) - plant.CalcGravityGeneralizedForces(context)
    np.testing.assert_allclose(problem.bias, bias, atol=1e-10)
    instance = plant.GetModelInstanceByName(robot.name)
    for i, leg in enumerate(robot.leg_names):
        foot = plant.GetFrameByName(f"{leg}_foot", instance)
        R_WF = foot.CalcPoseInWorld(context).rotation()
        down = [0.0, 0.0, 0.0 if leg in TRIPOD else -robot.params.foot_radius]
        expected = plant.CalcJacobianTranslationalVelocity(
            context, JacobianWrtVariable.kV, foot, R_WF.inverse() @ down, *[plant.world_frame()] * 2
        )
        np.testing.assert_allclose(problem.foot_jacobian[3 * i : 3 * i + 3], expected, atol=1e-12)


def test_the_wbc_outputs_the_qps_torques(robot):
    wbc, problem, update = logged_problem(robot, TRIPOD)
    (tau, _), _ = solve_both(problem, wbc.qp.weights, wbc.qp.nv, wbc.qp.n_legs)
    np.testing.assert_allclose(update.get_vector(0).get_value(), tau, atol=1e-9)
    assert WbcStatus(update.get_vector(1).get_value()).solved == 1.0


@pytest.mark.parametrize(
    "port", ["body_state", "joint_position", "joint_velocity", "body_reference", "foot_reference"]
)
def test_a_non_finite_input_is_a_failed_solve_and_the_torques_hold(robot, port):
    wbc, context = standing_wbc(robot, TRIPOD, body_velocity=(0.3, 0.0, 0.0))
    good = wbc.EvalUniquePeriodicDiscreteUpdate(context)
    context.SetDiscreteState(good)
    value = wbc.GetInputPort(port).Eval(context).copy()
    value[-1] = np.inf if port.startswith("joint") else np.nan
    wbc.GetInputPort(port).FixValue(context, value)
    bad = wbc.EvalUniquePeriodicDiscreteUpdate(context)
    status = WbcStatus(bad.get_vector(1).get_value())
    assert (status.solved, status.failed_solves, status.consecutive_failures) == (0.0, 1.0, 1.0)
    torques = good.get_vector(0).get_value()
    np.testing.assert_array_equal(bad.get_vector(0).get_value(), torques)
    assert np.abs(torques).max() > 0.1  # the torques that hold are the good solve's


def test_the_body_quaternion_is_normalized(robot):
    """The estimate's quaternion at another length is the same orientation: the same
    torques."""
    wbc, context = standing_wbc(robot, TRIPOD, body_velocity=(0.3, 0.0, 0.0))
    port = wbc.GetInputPort("body_state")
    body = port.Eval(context).copy()
    body[3:7] = RollPitchYaw(0.05, -0.03, 0.4).ToQuaternion().wxyz()  # turned a little
    torques = []
    for length in (1.0, 1.7):
        port.FixValue(context, np.r_[body[0:3], length * body[3:7], body[7:]])
        update = wbc.EvalUniquePeriodicDiscreteUpdate(context)
        assert WbcStatus(update.get_vector(1).get_value()).solved == 1.0
        torques.append(update.get_vector(0).get_value().copy())
    np.testing.assert_allclose(torques[1], torques[0], atol=1e-9)


def test_an_infeasible_qp_is_a_failed_solve_and_the_next_one_solves(robot):
    wbc, problem, _ = logged_problem(robot)
    qp = wbc.qp.build(problem)
    workspace = DaqpWorkspace(
        qp.H, qp.g, qp.A, qp.all_lower, qp.all_upper, qp.n_eq, warm_start=True
    )
    good = workspace.solve()
    assert good is not None
    qp.normal_force_max[:] = 1.0  # below the 2 N minimum: no force is feasible
    assert workspace.solve() is None
    wbc.qp.build(problem)
    np.testing.assert_allclose(workspace.solve(), good, atol=1e-9)


def test_regularization_must_be_positive(robot):
    with pytest.raises(ValueError, match="regularization = 0.0: must be > 0"):
        WholeBodyController(robot, ControllerConfig(regularization=0.0), friction=0.8)


def test_orientation_error_is_the_rotation_vector_of_the_difference():
    rng = np.random.default_rng(3)
    for _ in range(50):
        rpy = rng.uniform(-np.pi, np.pi, 3) * [1.0, 0.45, 1.0]
        q = rng.normal(size=4)
        q *= np.sign(q[0]) / np.linalg.norm(q)  # either sign of a quaternion: same rotation
        q = -q if rng.random() < 0.5 else q
        R = RotationMatrix(Quaternion(q))
        expected = (RollPitchYaw(rpy).ToRotationMatrix() @ R.inverse()).ToAngleAxis()
        np.testing.assert_allclose(
            orientation_error(rpy.tolist(), q.tolist()),
            expected.axis() * expected.angle(),
            atol=1e-9,
        )
    np.testing.assert_allclose(orientation_error([0.1, 0, 0], [1.0, 0, 0, 0]), [0.1, 0, 0])
    np.testing.assert_allclose(orientation_error([0, 0, 0], [1.0, 0, 0, 0]), [0, 0, 0])


def foot_loads_torques(problem, loads):
    """The joint torques that hold feet carrying ``loads`` ((legs, 3) [N], WCS) at the
    problem's state with no acceleration: the joint rows of h - J^T f."""
    return problem.bias[6:] - (problem.foot_jacobian.T @ np.asarray(loads).ravel())[6:]


def run_ticks(wbc, context, ticks):
    for _ in range(ticks):
        update = wbc.EvalUniquePeriodicDiscreteUpdate(context)
        context.SetDiscreteState(update)
    return update


def test_the_foot_force_estimate_reads_each_foots_force_from_the_measured_torques(robot):
    """At rest, the joint torques that hold six different loads (one with a sideways
    pull) read back as those loads: a leg's joints feel its own foot's force alone, and
    the filter settles on it. Without the measured torques the estimate stays zero."""
    _, problem, _ = logged_problem(robot)
    loads = np.zeros((6, 3))
    loads[:, 2] = [20.0, 30.0, 40.0, 50.0, 35.0, 45.0]
    loads[2, 1] = -8.0
    wbc, context = standing_wbc(robot)
    wbc.GetInputPort("joint_torque_measured").FixValue(context, foot_loads_torques(problem, loads))
    update = run_ticks(wbc, context, 200)  # 0.4 s: 40 of the filter's time constants
    port = wbc.GetOutputPort("foot_force_estimate")
    np.testing.assert_allclose(port.Eval(context).reshape(6, 3), loads, atol=1e-3)
    assert WbcStatus(update.get_vector(1).get_value()).failed_solves == 0.0
    unmeasured, context = standing_wbc(robot)
    run_ticks(unmeasured, context, 5)
    assert np.all(unmeasured.GetOutputPort("foot_force_estimate").Eval(context) == 0.0)


@pytest.mark.parametrize(
    "thigh, shank",
    [(None, "limit"), (0.7, 1.9425)],
    ids=["shank at its limit", "foot on the hip's axis"],
)
def test_a_leg_the_estimate_cannot_read_keeps_its_last_force_estimate(robot, thigh, shank):
    """A joint limit's reaction is a generalized force the estimate cannot tell from
    the foot's, and a leg whose foot lies near its hip's axis (the 3 x 3 block's
    smallest singular value 4e-4 m) turns torque errors into huge forces: such a leg
    keeps the estimate it had, while the others follow the torques."""
    _, problem, _ = logged_problem(robot)
    loads = np.zeros((6, 3))
    loads[:, 2] = 40.0
    wbc, context = standing_wbc(robot)
    torque = wbc.GetInputPort("joint_torque_measured")
    torque.FixValue(context, foot_loads_torques(problem, loads))
    run_ticks(wbc, context, 200)
    port = wbc.GetOutputPort("foot_force_estimate")
    settled = port.Eval(context).copy()
    q = wbc.GetInputPort("joint_position").Eval(context).copy()
    if thigh is not None:
        q[3 * 3 + 1] = thigh
    q[3 * 3 + 2] = robot.params.joint_limits["shank"][0] if shank == "limit" else shank
    wbc.GetInputPort("joint_position").FixValue(context, q)
    torque.FixValue(context, np.zeros(robot.num_joints))  # every foot unloaded, by the torques
    run_ticks(wbc, context, 100)
    estimate = port.Eval(context).reshape(6, 3)
    np.testing.assert_allclose(estimate[3], settled.reshape(6, 3)[3], atol=1e-12)
    assert np.all(np.abs(np.delete(estimate, 3, axis=0)[:, 2]) < 20.0)  # the others follow


def test_the_foot_force_estimate_is_the_dynamics_of_a_moving_robot(robot):
    """Two ticks of a robot in motion (body and joints moving, accelerating between the
    ticks) with the torques that, by the dynamics with the joints' friction, give feet
    carrying known forces: after the second tick the estimate is those forces, one
    filter step of the way from zero (the first tick has no velocity to difference)."""
    rng = np.random.default_rng(7)
    nj = robot.num_joints
    wbc, context = standing_wbc(robot, body_velocity=(0.2, -0.1, 0.05))
    body = wbc.GetInputPort("body_state").Eval(context).copy()
    joint_velocity = rng.normal(scale=0.5, size=nj)
    wbc.GetInputPort("joint_velocity").FixValue(context, joint_velocity)
    wbc.GetInputPort("joint_torque_measured").FixValue(context, np.zeros(nj))
    context.SetDiscreteState(wbc.EvalUniquePeriodicDiscreteUpdate(context))
    np.testing.assert_array_equal(wbc.GetOutputPort("foot_force_estimate").Eval(context), 0.0)
    # The second tick's state, and the accelerations that led to it.
    body[7:13] += rng.normal(scale=0.02, size=6)  # [v, w] of the body state
    later = joint_velocity + rng.normal(scale=0.05, size=nj)
    wbc.GetInputPort("body_state").FixValue(context, body)
    wbc.GetInputPort("joint_velocity").FixValue(context, later)
    wbc.problem_log = []
    wbc.EvalUniquePeriodicDiscreteUpdate(context)  # for the problem at the second state
    problem = wbc.problem_log[0]
    state = wbc._state
    v_now = state[len(state) - wbc.qp.nv :].copy()
    previous = context.get_discrete_state(wbc._velocity_memory).get_value()[:-1]
    vdot = (v_now - previous) / wbc._period
    loads = rng.uniform([-10, -10, 10], [10, 10, 60], size=(6, 3))
    torque = (problem.mass_matrix @ vdot + problem.bias - problem.foot_jacobian.T @ loads.ravel())[
        6:
    ] + robot.params.joint_damping * v_now[6:]
    wbc.GetInputPort("joint_torque_measured").FixValue(context, torque)
    context.SetDiscreteState(wbc.EvalUniquePeriodicDiscreteUpdate(context))
    estimate = wbc.GetOutputPort("foot_force_estimate").Eval(context).reshape(6, 3)
    np.testing.assert_allclose(estimate, wbc._force_alpha * loads, atol=1e-9)
    assert robot.params.joint_damping > 0  # the friction term is exercised


def test_a_torque_that_is_not_finite_leaves_the_estimate_as_it_was(robot):
    """A measured torque that is not finite for a tick changes nothing (no NaN kept in
    the filter for good), and the ticks after it estimate again."""
    _, problem, _ = logged_problem(robot)
    loads = np.zeros((6, 3))
    loads[:, 2] = 40.0
    wbc, context = standing_wbc(robot)
    port = wbc.GetInputPort("joint_torque_measured")
    good = foot_loads_torques(problem, loads)
    port.FixValue(context, good)
    run_ticks(wbc, context, 100)
    before = wbc.GetOutputPort("foot_force_estimate").Eval(context).copy()
    bad = good.copy()
    bad[0] = np.nan
    port.FixValue(context, bad)
    run_ticks(wbc, context, 1)
    np.testing.assert_array_equal(wbc.GetOutputPort("foot_force_estimate").Eval(context), before)
    port.FixValue(context, good)
    run_ticks(wbc, context, 200)
    estimate = wbc.GetOutputPort("foot_force_estimate").Eval(context).reshape(6, 3)
    np.testing.assert_allclose(estimate, loads, atol=1e-3)
