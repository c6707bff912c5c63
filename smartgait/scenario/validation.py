"""The scenario's values checked once, at load: ranges, sizes and the robot's leg names.

Each variant (command, period & duty, swing trajectory) checks its own fields; this
checks the rest. Every error is a ScenarioError naming the field, the value and the
limit.
"""

from __future__ import annotations

import math
import os
import typing

if typing.TYPE_CHECKING:
    from smartgait.robot.parameters import SensorParameters, WalkingLimits

from smartgait.scenario.checks import (
    AXES,
    ScenarioError,
    finite,
    interval,
    non_negative,
    positive,
    validate_velocity_command,
    vector,
)
from smartgait.scenario.schema import (
    GAIT_PATTERNS,
    INITIAL_POSE_KINDS,
    MAX_SENSOR_NOISE_SCALE,
    STROLL_SHARE,
    Adaptive,
    Constant,
    Profile,
    Scenario,
    Stroll,
)

MAX_FOOTHOLD_MARGIN = 0.2
"""[m] The largest virtual safety margin around known forbidden terrain."""
MAX_DURATION = 86_400.0
"""[s] The longest run (a day of the robot's clock)."""
TIME_STEP_RANGE = (1e-5, 0.01)
"""[s] The plant's time step: stiff foot contact needs 10 ms or less; below 10 us a
second of the robot takes 100,000 steps or more."""
MAX_CONTROL_RATE = 2000.0
"""[Hz] The fastest controller (and its period no shorter than the plant's step)."""
MAX_BOXES = 1000
"""The most terrain boxes (each is a collision geometry the contact solver checks)."""
MAX_STROLL_SEGMENTS = 100_000
"""A stroll's targets over the run (duration / segment_time) at most."""
MAX_SEED = 2**32 - 1
"""Drake's random generator takes a 32-bit seed."""
MIN_LINK_TIMEOUT = 0.001
MAX_LINK_TIMEOUT = 60.0
"""[s] The link's timeouts in [MIN_LINK_TIMEOUT, MAX_LINK_TIMEOUT] (below a control period
the link is at fault at every tick: the safe way round, so not refused)."""
MAX_CONNECT_TIMEOUT = 3600.0
"""[s] The longest wait for the robot's first state."""
REAL_TIME_RATE_RANGE = (0.001, 10.0)
"""The robot's clock against the wall's (1 on the robot)."""
MAX_PENETRATION_ALLOWANCE = 0.1
"""[m] Drake's contact compliance; the robot's feet sink by about this much."""
MAX_STICTION_TOLERANCE = 1.0
"""[m/s] Drake's slip speed still taken as sticking."""
MAX_WORLD_EXTENT = 1000.0
"""[m] Terrain and disturbances stay within this of the origin (sizes too)."""
MAX_FRICTION = 10.0
MAX_STEP_HEIGHT = 0.5
"""[m] A swing's apex above the ground at most (the legs are about 0.3 m long)."""
MAX_KICK_IMPULSE = 1000.0
"""[N s] A kick at most (the robot's 23 kg at 43 m/s)."""
MAX_DRAG_FORCE = 10_000.0
"""[N] A foot drag's force at most."""
MAX_DISTURBANCE_DURATION = 10.0
"""[s] A kick's pulse at most."""
MIN_TOLERANCE = 1e-9
"""The least of Drake's tolerances and steps (penetration allowance, stiction tolerance,
accuracy, the simulator's and the visualizer's steps): below, they are zero to
working precision."""
MAX_NEAR_RIGID_THRESHOLD = 10.0
"""plant_config.sap_near_rigid_threshold at most this (Drake's default 1)."""
MAX_ANGLE = 2.0 * math.pi
"""[rad] Headings and yaws within a turn either way."""
MAX_JOINT_NOISE = 0.5
"""[rad] initial_pose.joint_noise at most this."""
MAX_COMMAND_VELOCITY = 10.0
"""[m/s, rad/s] command.max_velocity at most this (the robot's own walking limits bound
the commands far below it)."""
MAX_COMMAND_ACCELERATION = 100.0
"""[m/s^2, rad/s^2] command.max_acceleration at most this (10 g)."""
MIN_TASK_WEIGHT = 1e-3
"""The body and swing tasks' cost weights at least this (ten times the default
regularization: a task weighed less is no task)."""
MAX_WEIGHT = 1e4
"""The WBC's cost weights at most this (the defaults are 3 and 10; beyond, the QP's
terms span more than 1e12 against its regularization and its solves lose accuracy)."""
REGULARIZATION_RANGE = (1e-8, 1.0)
"""controller.regularization: below, the QP's Hessian is singular to working precision;
above, it outweighs the tasks (1e-4 by default)."""
MAX_MIN_NORMAL_FORCE = 50.0
"""[N] controller.min_normal_force at most this (a stance foot's share of the robot's
weight on three legs is 75 N: a larger floor leaves no force to move it)."""
MAX_POSITION_ERROR = 1.0
"""[m] controller.max_position_error at most this."""
CONTACT_MODELS = ("point", "hydroelastic", "hydroelastic_with_fallback")
CONTACT_SURFACES = ("triangle", "polygon")


def validate_scenario(
    scenario: Scenario,
    leg_names: typing.Sequence[str],
    walking: WalkingLimits | None = None,
) -> None:
    """Checks values the types cannot: ranges, sizes, leg names against the robot's
    (``leg_names``) and scripted commands against the robot's ``walking`` limits.
    load_scenario calls it; a scenario built in code can call it too.

    Raises:
        ScenarioError: naming the field, its value and the limit.
    """
    positive(scenario.duration, "duration")
    if scenario.duration < scenario.plant_config.time_step:
        raise ScenarioError(
            f"duration = {scenario.duration}: at least the plant's step "
            f"(plant_config.time_step = {scenario.plant_config.time_step} s)"
        )
    if scenario.duration > MAX_DURATION:
        raise ScenarioError(f"duration = {scenario.duration}: at most {MAX_DURATION:.0f} s (a day)")
    _check_drake_configs(scenario)
    approximation = scenario.plant_config.discrete_contact_approximation
    if approximation not in ("sap", "similar", "lagged"):
        raise ScenarioError(
            f"plant_config.discrete_contact_approximation = {approximation!r}: the station "
            "needs a convex approximation (sap, similar or lagged) for stiff foot contact"
        )
    if not 0 <= scenario.random_seed <= MAX_SEED:
        raise ScenarioError(
            f"random_seed = {scenario.random_seed}: must be in [0, {MAX_SEED}] (32 bits)"
        )
    terrain = scenario.terrain
    positive(terrain.friction, "terrain.friction")
    if terrain.trench is not None:
        trench = terrain.trench
        vector(trench.center, 2, "terrain.trench.center")
        positive(trench.width, "terrain.trench.width")
        positive(trench.depth, "terrain.trench.depth")
        _angle(trench.heading, "terrain.trench.heading")
        if finite(trench.extent, "terrain.trench.extent") <= trench.width:
            raise ScenarioError(
                f"terrain.trench.extent = {trench.extent}: must exceed the width {trench.width}"
            )
    if terrain.slope is not None:
        slope = terrain.slope
        if terrain.trench is not None:
            raise ScenarioError(
                "terrain.slope: cannot be combined with terrain.trench (each replaces the "
                "flat ground)"
            )
        if not 0.0 <= finite(slope.angle, "terrain.slope.angle") < 0.5 * math.pi:
            raise ScenarioError(
                f"terrain.slope.angle = {slope.angle}: must be in [0, {0.5 * math.pi:.4f}) rad"
            )
        _angle(slope.downhill_heading, "terrain.slope.downhill_heading")
        vector(slope.origin, 2, "terrain.slope.origin")
    if len(terrain.boxes) > MAX_BOXES:
        raise ScenarioError(
            f"terrain.boxes: {len(terrain.boxes)} boxes, at most {MAX_BOXES} (each is a "
            "collision geometry of every contact query)"
        )
    at_most(terrain.friction, MAX_FRICTION, "terrain.friction")
    if terrain.trench is not None:
        for name in ("width", "depth", "extent"):
            at_most(getattr(terrain.trench, name), MAX_WORLD_EXTENT, f"terrain.trench.{name}")
        for j, c in enumerate(terrain.trench.center):
            at_most(abs(c), MAX_WORLD_EXTENT, f"terrain.trench.center[{j}] (its size)")
    for i, box in enumerate(terrain.boxes):
        vector(box.center, 3, f"terrain.boxes[{i}].center")
        vector(box.size, 3, f"terrain.boxes[{i}].size")
        for j, s in enumerate(box.size):
            positive(s, f"terrain.boxes[{i}].size[{j}]")
            at_most(s, MAX_WORLD_EXTENT, f"terrain.boxes[{i}].size[{j}]")
        for j, c in enumerate(box.center):
            at_most(abs(c), MAX_WORLD_EXTENT, f"terrain.boxes[{i}].center[{j}] (its size)")
        _angle(box.yaw, f"terrain.boxes[{i}].yaw")
    dt = scenario.plant_config.time_step
    for i, kick in enumerate(scenario.disturbances.body_kicks):
        field = f"disturbances.body_kicks[{i}]"
        non_negative(kick.time, f"{field}.time")
        vector(kick.direction, 3, f"{field}.direction")
        if math.hypot(*kick.direction) < 1e-9:
            raise ScenarioError(f"{field}.direction = {kick.direction}: must not be zero")
        positive(kick.impulse, f"{field}.impulse")
        positive(kick.duration, f"{field}.duration")
        at_most(kick.time, scenario.duration, f"{field}.time (the run's duration)")
        at_most(kick.impulse, MAX_KICK_IMPULSE, f"{field}.impulse")
        at_most(kick.duration, MAX_DISTURBANCE_DURATION, f"{field}.duration")
        if kick.duration < dt - 1e-12:
            raise ScenarioError(
                f"{field}.duration = {kick.duration}: must be at least the plant time step {dt}"
            )
    for i, drag in enumerate(scenario.disturbances.foot_drags):
        field = f"disturbances.foot_drags[{i}]"
        interval(drag.start, drag.end, field)
        vector(drag.force, 3, f"{field}.force")
        at_most(drag.start, scenario.duration, f"{field}.start (the run's duration)")
        at_most(math.hypot(*drag.force), MAX_DRAG_FORCE, f"{field}.force (its magnitude)")
        if drag.leg not in leg_names:
            raise ScenarioError(
                f"{field}.leg = {drag.leg!r}: not a leg of this robot "
                f"(legs: {', '.join(leg_names)})"
            )
    for i, fault in enumerate(scenario.disturbances.link_faults):
        field = f"disturbances.link_faults[{i}]"
        interval(fault.start, fault.end, field)
        if not 1 <= fault.code <= 6:
            raise ScenarioError(f"{field}.code = {fault.code}: must be a LinkFault code, 1..6")
    scenario.command.validate("command")
    for i, (speed, acceleration) in enumerate(
        zip(scenario.command.max_velocity, scenario.command.max_acceleration, strict=True)
    ):
        _bounded(
            speed,
            0.0,
            MAX_COMMAND_VELOCITY,
            f"command.max_velocity[{i}]",
            "m/s or rad/s; the robot's walking limits bound the commands",
        )
        _bounded(
            acceleration,
            0.0,
            MAX_COMMAND_ACCELERATION,
            f"command.max_acceleration[{i}]",
            "m/s^2 or rad/s^2",
        )
    _check_command_times(scenario.command)
    if walking is not None:
        _check_command_walks(scenario.command, walking)
    if isinstance(scenario.command, Stroll):
        segments = scenario.duration / scenario.command.segment_time
        if segments > MAX_STROLL_SEGMENTS:
            raise ScenarioError(
                f"command.segment_time = {scenario.command.segment_time}: {segments:.3g} "
                f"targets over the duration {scenario.duration} s, at most "
                f"{MAX_STROLL_SEGMENTS}"
            )
    gait = scenario.gait
    for leg, offset in gait.offsets.items():
        if not 0.0 <= finite(offset, f"gait.offsets.{leg}") < 1.0:
            raise ScenarioError(f"gait.offsets.{leg} = {offset}: must be in [0, 1)")
        if leg not in leg_names:
            raise ScenarioError(
                f"gait.offsets.{leg}: not a leg of this robot (legs: {', '.join(leg_names)})"
            )
    if gait.offsets and set(gait.offsets) != set(leg_names):
        raise ScenarioError(
            f"gait.offsets: needs every leg ({', '.join(leg_names)}), has {', '.join(gait.offsets)}"
        )
    if gait.pattern not in GAIT_PATTERNS:
        raise ScenarioError(
            f"gait.pattern = {gait.pattern!r}: must be one of {', '.join(GAIT_PATTERNS)}"
        )
    gait.mode.validate("gait.mode")
    if isinstance(gait.mode, Adaptive) and gait.offsets:
        raise ScenarioError(
            "gait.offsets: not used with gait.mode !Adaptive (the Gait Adaptor times the "
            "lifts); remove them or use !Periodic"
        )
    gait.period_duty.validate("gait.period_duty")
    gait.swing_trajectory.validate("gait.swing_trajectory")
    non_negative(gait.step_height, "gait.step_height")
    at_most(gait.step_height, MAX_STEP_HEIGHT, "gait.step_height")
    non_negative(gait.foothold_margin, "gait.foothold_margin")
    if gait.foothold_margin > MAX_FOOTHOLD_MARGIN:
        raise ScenarioError(
            f"gait.foothold_margin = {gait.foothold_margin}: must be at most "
            f"{MAX_FOOTHOLD_MARGIN} m (wider, no foothold within a step stays allowed)"
        )
    control = scenario.controller
    positive(control.rate, "controller.rate")
    if control.rate > MAX_CONTROL_RATE or 1.0 / control.rate < scenario.plant_config.time_step:
        raise ScenarioError(
            f"controller.rate = {control.rate} Hz: at most {MAX_CONTROL_RATE:.0f} Hz and "
            f"its period no shorter than plant_config.time_step = "
            f"{scenario.plant_config.time_step} s"
        )
    # A task's gains as the discrete loop at this rate can use them: kd at most the rate
    # (the whole velocity error gone in one tick), kp at most rate^2 / 4 (critically
    # damped by such a kd); beyond, the task overshoots within a tick.
    gain_limits = {"p": control.rate**2 / 4.0, "d": control.rate}
    gains = {"body_kp": "p", "body_kd": "d"}
    for name, kind in gains.items():
        vector(getattr(control, name), 3, f"controller.{name}")
        for i, gain in enumerate(getattr(control, name)):
            _bounded(gain, 0.0, gain_limits[kind], f"controller.{name}[{i}]", _GAIN_WHY[kind])
    for name in ("orientation_kp", "orientation_kd", "swing_kp", "swing_kd"):
        kind = name[-1]
        _bounded(
            getattr(control, name), 0.0, gain_limits[kind], f"controller.{name}", _GAIN_WHY[kind]
        )
    non_negative(control.torque_weight, "controller.torque_weight")
    for name, least in (("body_weight", MIN_TASK_WEIGHT), ("swing_weight", MIN_TASK_WEIGHT)):
        _bounded(
            getattr(control, name),
            least,
            MAX_WEIGHT,
            f"controller.{name}",
            "a task's cost weight: below, the regularization outweighs the task; above, "
            "the QP loses accuracy",
        )
    _bounded(
        control.torque_weight,
        0.0,
        MAX_WEIGHT,
        "controller.torque_weight",
        "a larger cost weight spoils the QP's accuracy",
    )
    _bounded(
        control.regularization,
        *REGULARIZATION_RANGE,
        "controller.regularization",
        "below, the QP is singular; above, it outweighs the tasks",
    )
    positive(control.max_position_error, "controller.max_position_error")
    _bounded(
        control.max_position_error,
        0.0,
        MAX_POSITION_ERROR,
        "controller.max_position_error",
        "metres",
    )
    _bounded(
        control.min_normal_force,
        0.0,
        MAX_MIN_NORMAL_FORCE,
        "controller.min_normal_force",
        "newtons: on three legs a foot carries about 75 N",
    )
    if not isinstance(control.foot_force_estimate, bool):
        raise ScenarioError(
            f"controller.foot_force_estimate = {control.foot_force_estimate!r}: must be true "
            "or false"
        )
    hardware = scenario.hardware
    _check_keys(hardware)
    for name in ("state_endpoint", "command_endpoint", "remote_command_endpoint"):
        endpoint = getattr(hardware, name)
        if "://" not in endpoint:
            raise ScenarioError(
                f"hardware.{name} = {endpoint!r}: must be a ZeroMQ endpoint such as "
                "tcp://127.0.0.1:5601"
            )
        if not hardware.keys.robot and not is_loopback(endpoint):
            raise ScenarioError(
                f"hardware.{name} = {endpoint!r} is not a loopback endpoint: the link "
                "leaves this machine, so it needs CurveZMQ keys (hardware.keys.robot, "
                "hardware.keys.controller; make them with smartgait-keys DIR)"
            )
    for name in (
        "state_timeout",
        "connect_timeout",
        "remote_command_timeout",
        "robot_command_timeout",
        "controller_timeout",
        "real_time_rate",
        "max_clock_lag",
    ):
        positive(getattr(hardware, name), f"hardware.{name}")
    for name in (
        "state_timeout",
        "remote_command_timeout",
        "robot_command_timeout",
        "controller_timeout",
        "max_clock_lag",
    ):
        value = getattr(hardware, name)
        if not MIN_LINK_TIMEOUT <= value <= MAX_LINK_TIMEOUT:
            raise ScenarioError(
                f"hardware.{name} = {value}: must be in [{MIN_LINK_TIMEOUT}, "
                f"{MAX_LINK_TIMEOUT:.0f}] s"
            )
    if hardware.connect_timeout > MAX_CONNECT_TIMEOUT:
        raise ScenarioError(
            f"hardware.connect_timeout = {hardware.connect_timeout}: at most "
            f"{MAX_CONNECT_TIMEOUT:.0f} s"
        )
    low, high = REAL_TIME_RATE_RANGE
    if not low <= hardware.real_time_rate <= high:
        raise ScenarioError(
            f"hardware.real_time_rate = {hardware.real_time_rate}: must be in [{low}, {high}]"
        )
    if hardware.healthy_messages_to_clear < 1:
        raise ScenarioError(
            f"hardware.healthy_messages_to_clear = {hardware.healthy_messages_to_clear}: "
            "must be >= 1"
        )
    safety, period = scenario.safety, 1.0 / control.rate
    for name in ("damping_delay", "resume_delay", "standup_timeout"):
        at_most(finite(getattr(safety, name), f"safety.{name}"), MAX_DURATION, f"safety.{name}")
        if getattr(safety, name) < period - 1e-12:
            raise ScenarioError(
                f"safety.{name} = {getattr(safety, name)}: must be at least the control "
                f"period {period} s (controller.rate {control.rate} Hz)"
            )
    if safety.max_restands < 0:
        raise ScenarioError(f"safety.max_restands = {safety.max_restands}: must be >= 0")
    pose = scenario.initial_pose
    if pose.kind not in INITIAL_POSE_KINDS:
        raise ScenarioError(
            f"initial_pose.kind = {pose.kind!r}: must be one of {', '.join(INITIAL_POSE_KINDS)}"
        )
    vector(pose.position, 2, "initial_pose.position")
    _angle(pose.yaw, "initial_pose.yaw")
    _bounded(
        pose.joint_noise,
        0.0,
        MAX_JOINT_NOISE,
        "initial_pose.joint_noise",
        "radians, a standard deviation: beyond, the legs start anywhere in their range",
    )
    sensors = scenario.sensors
    if not isinstance(sensors.ideal, bool):
        raise ScenarioError(f"sensors.ideal = {sensors.ideal!r}: must be true or false")
    non_negative(sensors.noise_scale, "sensors.noise_scale")
    at_most(sensors.noise_scale, MAX_SENSOR_NOISE_SCALE, "sensors.noise_scale")


LOOPBACK_HOSTS = ("localhost", "::1", "[::1]")
"""Hosts of a tcp endpoint that stay on this machine (besides 127.x.x.x)."""


def is_loopback(endpoint: str) -> bool:
    """The endpoint cannot be reached from another machine: ipc, inproc, or tcp on a
    loopback address. ``tcp://*:PORT``, an interface name or any other host is not."""
    transport, _, address = endpoint.partition("://")
    if transport in ("ipc", "inproc"):
        return True
    if transport != "tcp" or ";" in address:
        return False
    host = address.rpartition(":")[0]
    if host in LOOPBACK_HOSTS:
        return True
    parts = host.split(".")
    return len(parts) == 4 and parts[0] == "127" and all(p.isdigit() for p in parts)


def _check_keys(hardware) -> None:
    """hardware.keys: the robot's and the controller's certificates both or neither,
    every file a readable certificate."""
    keys = hardware.keys
    if bool(keys.robot) != bool(keys.controller):
        given, missing = ("robot", "controller") if keys.robot else ("controller", "robot")
        raise ScenarioError(
            f"hardware.keys.{given} is set but hardware.keys.{missing} is not: CurveZMQ "
            "needs both certificates (smartgait-keys DIR makes them)"
        )
    if keys.teleops and not keys.robot:
        raise ScenarioError(
            "hardware.keys.teleops is set without hardware.keys.robot and .controller: "
            "the teleops' keys only count on a link with keys"
        )
    named = [("robot", keys.robot), ("controller", keys.controller)]
    named += [(f"teleops[{i}]", path) for i, path in enumerate(keys.teleops)]
    for name, path in named:
        if path:
            read_certificate(path, f"hardware.keys.{name}")
        elif name.startswith("teleops"):
            raise ScenarioError(f"hardware.keys.{name} is empty: name a .key file")


def read_certificate(path: str, field: str) -> tuple[bytes, bytes | None]:
    """(public key, secret key or None) of a CurveZMQ certificate file; ScenarioError
    naming ``field`` if it is missing or not a certificate."""
    import zmq.auth  # here, not at the top: the scenario package loads without ZeroMQ
    from zmq.utils import z85

    try:
        public, secret = zmq.auth.load_certificate(path)
    except (OSError, ValueError) as e:
        raise ScenarioError(
            f"{field} = {path!r}: not a readable CurveZMQ certificate ({e}); make one "
            "with smartgait-keys"
        ) from None
    for name, key in (("public-key", public), ("secret-key", secret)):
        if key is None:
            continue
        try:
            valid = len(key) == 40 and len(z85.decode(key)) == 32
        except (ValueError, KeyError, IndexError):
            valid = False
        if not valid:
            raise ScenarioError(
                f"{field} = {path!r}: its {name} is not a CurveZMQ key (40 Z85 characters)"
            )
    if public is None:
        raise ScenarioError(f"{field} = {path!r}: no public-key in it")
    if secret is not None and os.stat(path).st_mode & 0o077:
        raise ScenarioError(
            f"{field} = {path!r}: a secret certificate readable by others (mode "
            f"{oct(os.stat(path).st_mode & 0o777)}): chmod 600 it"
        )
    return public, secret


def _check_drake_configs(scenario: Scenario) -> None:
    """Drake's plant and simulator fields, which Drake itself checks late (an abort, or a
    run that never ends) or not at all."""
    plant = scenario.plant_config
    low, high = TIME_STEP_RANGE
    if not low <= finite(plant.time_step, "plant_config.time_step") <= high:
        raise ScenarioError(
            f"plant_config.time_step = {plant.time_step}: must be in [{low}, {high}] s"
        )
    for name, limit in (
        ("penetration_allowance", MAX_PENETRATION_ALLOWANCE),
        ("stiction_tolerance", MAX_STICTION_TOLERANCE),
    ):
        _bounded(
            getattr(plant, name), MIN_TOLERANCE, limit, f"plant_config.{name}", "metres or m/s"
        )
    _bounded(
        plant.sap_near_rigid_threshold,
        0.0,
        MAX_NEAR_RIGID_THRESHOLD,
        "plant_config.sap_near_rigid_threshold",
        "Drake's default is 1",
    )
    for name, allowed in (
        ("contact_model", CONTACT_MODELS),
        ("contact_surface_representation", CONTACT_SURFACES),
    ):
        value = getattr(plant, name)
        if value not in allowed:
            raise ScenarioError(
                f"plant_config.{name} = {value!r}: must be one of {', '.join(allowed)}"
            )
    simulator = scenario.simulator_config
    from pydrake.systems.analysis import GetIntegrationSchemes

    schemes = GetIntegrationSchemes()
    if simulator.integration_scheme not in schemes:
        raise ScenarioError(
            f"simulator_config.integration_scheme = {simulator.integration_scheme!r}: must "
            f"be one of {', '.join(schemes)}"
        )
    if finite(simulator.start_time, "simulator_config.start_time") != 0.0:
        raise ScenarioError(
            f"simulator_config.start_time = {simulator.start_time}: must be 0 (the "
            "scenario's times, kicks and command segments, count from the run's start)"
        )
    _bounded(
        simulator.max_step_size,
        MIN_TOLERANCE,
        MAX_DURATION,
        "simulator_config.max_step_size",
        "seconds",
    )
    _bounded(
        simulator.accuracy, MIN_TOLERANCE, 1.0, "simulator_config.accuracy", "a relative error"
    )
    rate = simulator.target_realtime_rate
    if finite(rate, "simulator_config.target_realtime_rate") != 0.0:
        _bounded(
            rate,
            *REAL_TIME_RATE_RANGE,
            "simulator_config.target_realtime_rate",
            "0: as fast as it goes; slower than 0.001 a run of seconds takes hours",
        )
    visualization = scenario.visualization
    _bounded(
        visualization.publish_period,
        MIN_TOLERANCE,
        MAX_DURATION,
        "visualization.publish_period",
        "seconds",
    )
    _bounded(
        visualization.initial_proximity_alpha,
        0.0,
        1.0,
        "visualization.initial_proximity_alpha",
        "an opacity",
    )


def at_most(value, limit: float, field: str) -> None:
    """``value`` (finite, checked before) no more than ``limit``; ``field`` may say what
    the limit is."""
    if value > limit:
        raise ScenarioError(f"{field} = {value}: at most {limit}")


_GAIN_WHY = {
    "p": "rate^2 / 4 at controller.rate: critically damped by the largest kd",
    "d": "the control rate: the whole velocity error gone in one tick",
}


def _bounded(value, low: float, high: float, field: str, why: str) -> None:
    """``value`` finite and in [low, high]; the error says why the bound is there."""
    if not low <= finite(value, field) <= high:
        raise ScenarioError(f"{field} = {value}: must be in [{low:g}, {high:g}] ({why})")


def _angle(value, field: str) -> None:
    """An angle [rad] within a turn either way."""
    _bounded(value, -MAX_ANGLE, MAX_ANGLE, field, "radians: a turn either way")


def _check_command_times(command) -> None:
    """A profile's segments and a stroll's segment time no longer than the longest run."""
    if isinstance(command, Profile):
        for i, segment in enumerate(command.segments):
            _bounded(
                segment.duration,
                0.0,
                MAX_DURATION,
                f"command.segments[{i}].duration",
                "seconds: the longest run",
            )
    elif isinstance(command, Stroll):
        _bounded(
            command.segment_time,
            0.0,
            MAX_DURATION,
            "command.segment_time",
            "seconds: the longest run",
        )


def _check_command_walks(command, walking: WalkingLimits) -> None:
    """A scripted command within the robot's walking limits: a constant velocity, every
    segment of a profile, the farthest targets a stroll can draw (a remote command is
    checked as it arrives)."""
    if isinstance(command, Constant):
        validate_velocity_command(
            command.velocity, command.max_velocity, "command.velocity", walking
        )
    elif isinstance(command, Profile):
        for i, segment in enumerate(command.segments):
            validate_velocity_command(
                segment.velocity, command.max_velocity, f"command.segments[{i}].velocity", walking
            )
    elif isinstance(command, Stroll):
        # A stroll draws targets up to 0.6 x command.max_velocity either way (one beyond
        # the combined share is scaled back to it: smartgait.control.commands).
        farthest = command.target_limits()
        for i, axis in enumerate(AXES):
            for value in (farthest[i], -farthest[i]):
                beyond = walking.beyond(i, value)
                if beyond is not None:
                    raise ScenarioError(
                        f"command.max_velocity[{i}] ({axis}) = {command.max_velocity[i]}: a "
                        f"!Stroll draws {axis} targets up to {farthest[i]:g} "
                        f"({STROLL_SHARE} of it), beyond the robot's {beyond[0]} = {beyond[1]}"
                    )


def validate_sensor_rates(scenario: Scenario, sensors: SensorParameters) -> None:
    """The robot's sensors (its parameter file's ``sensors``) against the scenario's
    plant step and control rate, when they are simulated (``sensors.ideal`` false): each
    samples on plant steps (its period a whole number of them: faster, two samples see
    one plant state and the speeds by differencing read zero) and at least as often as
    the controller ticks (slower, the controller reads stale samples of varying age)."""
    if scenario.sensors.ideal:
        return
    step = scenario.plant_config.time_step
    for name, rate in (("imu", sensors.imu.rate), ("encoders", sensors.encoders.rate)):
        steps = 1.0 / (rate * step)
        if steps < 1.0 - 1e-9 or abs(steps - round(steps)) > 1e-6 * steps:
            raise ScenarioError(
                f"plant_config.time_step = {step} s: the robot's {name} sample at {rate:g} Hz "
                f"(sensors.{name}.rate in its parameter file), every {1.0 / rate:g} s, which "
                "must be a whole number of plant steps; or use sensors: {ideal: true}"
            )
        if rate < scenario.controller.rate - 1e-9:
            raise ScenarioError(
                f"controller.rate = {scenario.controller.rate} Hz: faster than the robot's "
                f"{name} sample ({rate:g} Hz, sensors.{name}.rate in its parameter file); "
                "or use sensors: {ideal: true}"
            )
