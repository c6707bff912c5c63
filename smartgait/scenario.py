"""Scenarios: everything a run needs, in one typed, documented structure.

A scenario is loaded with Drake's ``yaml_load_typed`` into :class:`Scenario`, starting
from its defaults, then a scenario file, then ``--scenario-text`` overrides, each laid
over the last. Before Drake reads the YAML, :func:`check_yaml_against_schema` walks it
against the dataclasses so that an unknown key or a wrong type fails with the field's
full name (``terrain.trench.width``); after loading, :func:`validate_scenario` checks the
values (ranges, leg names). Every error is a :class:`ScenarioError`.

Example::

    scenario = load_scenario(filename="diagrams/scenarios/stand.yaml",
                             text="initial_pose: {kind: lying}")
"""

# No "from __future__ import annotations": Drake's yaml_load_typed reads the field
# types as objects, not strings.
import dataclasses
import math
import types
import typing
from pathlib import Path

import yaml
from pydrake.common.yaml import yaml_load_typed
from pydrake.multibody.plant import MultibodyPlantConfig
from pydrake.systems.analysis import SimulatorConfig
from pydrake.visualization import VisualizationConfig

from smartgait.robot.description import DEFAULT_ROBOT


class ScenarioError(ValueError):
    """A scenario field is unknown, of the wrong type or out of range (named in the text)."""


def _list(*values):
    return dataclasses.field(default_factory=lambda: list(values))


@dataclasses.dataclass
class Trench:
    """A trench across the ground: two platforms with a gap between them.

    The platforms' tops are at z = 0; the floor of the trench is ``depth`` below.
    """

    center: list[float] = _list(1.0, 0.0)
    """A point [x, y] on the trench's centre line, WCS [m]."""
    width: float = 0.25
    """Gap between the platforms [m]."""
    heading: float = 0.0
    """Direction one crosses the trench in (normal to the gap), from +x [rad]."""
    depth: float = 0.5
    """Depth of the trench floor below the platform tops [m]."""
    extent: float = 20.0
    """Size of each platform along and across the heading [m]."""


@dataclasses.dataclass
class Slope:
    """Ground that is one inclined plane instead of the flat ground.

    Its surface passes through ``origin`` at z = 0 and falls by ``tan(angle)`` per metre
    along ``downhill_heading``: z = -tan(angle) (p - origin) . (cos h, sin h). A robot
    facing +x on ``downhill_heading: -1.5708`` stands across the slope, its right side
    downhill.
    """

    angle: float = 0.26
    """Inclination from the horizontal [rad], in [0, pi/2)."""
    downhill_heading: float = -1.5708
    """Direction the ground falls toward, from +x about +z [rad]."""
    origin: list[float] = _list(0.0, 0.0)
    """A point [x, y] of the surface at z = 0, WCS [m]."""


@dataclasses.dataclass
class TerrainBox:
    """A box obstacle or step (WCS). A box under the robot's start pose is allowed: the
    robot is then started above it and lets it settle (see InitialPose)."""

    center: list[float] = _list(1.0, 0.0, 0.025)
    """Box centre [m]."""
    size: list[float] = _list(0.3, 0.3, 0.05)
    """Full extents along its own x, y, z [m]."""
    yaw: float = 0.0
    """Rotation about the world z axis [rad]."""


@dataclasses.dataclass
class Terrain:
    """The ground: flat at z = 0, or one slope, or cut by a trench, plus any boxes on it."""

    friction: float = 0.8
    """Coulomb friction of the ground (combined with the feet's by Drake's rule)."""
    trench: Trench | None = None
    """If set, the flat ground is replaced by two platforms with this gap."""
    slope: Slope | None = None
    """If set, the flat ground is replaced by this inclined plane (not with a trench)."""
    boxes: list[TerrainBox] = dataclasses.field(default_factory=list)


@dataclasses.dataclass
class BodyKick:
    """A push on the body: a constant force of ``impulse / duration`` at the body's centre
    of mass, over [time, time + duration)."""

    time: float = 1.0
    """Start [s]."""
    direction: list[float] = _list(0.0, 1.0, 0.0)
    """Direction in the WCS (normalized here)."""
    impulse: float = 5.0
    """Impulse [N s]."""
    duration: float = 0.05
    """[s]; at least one plant time step."""


@dataclasses.dataclass
class FootDrag:
    """A force on one foot over [start, end), e.g. somebody pulling it out."""

    leg: str = "FR"
    """Leg name, as in the robot's parameter file."""
    start: float = 1.0
    """[s]"""
    end: float = 1.5
    """[s]"""
    force: list[float] = _list(0.0, -30.0, 0.0)
    """Force on the foot centre, WCS [N]."""


@dataclasses.dataclass
class LinkFault:
    """A fault of the robot link, played by the simulated station over [start, end): its
    ``station_fault`` output reports ``code`` (smartgait.hardware.link.LinkFault) and the
    robot gets damping instead of the controller's commands, as over the real link (it
    replaces every command by damping while at fault). Lets a simulation test what the
    controller does when the link fails."""

    start: float = 1.0
    """[s]"""
    end: float = 1.3
    """[s]"""
    code: int = 2
    """LinkFault code, 1..6 (2: stale state)."""


@dataclasses.dataclass
class Disturbances:
    body_kicks: list[BodyKick] = dataclasses.field(default_factory=list)
    foot_drags: list[FootDrag] = dataclasses.field(default_factory=list)
    link_faults: list[LinkFault] = dataclasses.field(default_factory=list)


COMMAND_KINDS = ("constant", "profile", "stroll", "remote")


@dataclasses.dataclass
class CommandSegment:
    """One piece of a scripted command: move toward ``velocity`` and hold it."""

    duration: float = 2.0
    """[s]"""
    velocity: list[float] = _list(0.0, 0.0, 0.0)
    """Target [vx, vy, yaw rate] in the heading frame [m/s, m/s, rad/s]."""


@dataclasses.dataclass
class CommandConfig:
    """The velocity command the robot walks to. Times count from the start of walking
    (after the stand-up); the command moves toward each target under the acceleration
    limits."""

    kind: str = "constant"
    """``constant`` (hold ``velocity``), ``profile`` (the segments of ``profile`` in turn,
    then stop), ``stroll`` (seeded random targets, a new one every
    ``stroll_segment_time``) or ``remote`` (velocity commands over ZeroMQ at
    ``hardware.remote_command_endpoint``, e.g. from ``smartgait-teleop``)."""
    velocity: list[float] = _list(0.3, 0.0, 0.0)
    """The constant command [vx, vy, yaw rate]."""
    profile: list[CommandSegment] = dataclasses.field(default_factory=list)
    stroll_segment_time: float = 2.5
    """[s]"""
    max_velocity: list[float] = _list(1.0, 0.5, 1.0)
    """Limits on |vx|, |vy|, |yaw rate|; a command beyond them is rejected."""
    max_acceleration: list[float] = _list(1.0, 1.0, 2.0)
    """Limits on the command's rate of change [m/s^2, m/s^2, rad/s^2]."""


GAIT_PATTERNS = ("tripod", "tetrapod", "wave")
SWING_TRAJECTORIES = ("optimized", "cycloid", "polynomial")
PERIOD_DUTY_SOURCES = ("table", "fixed")


@dataclasses.dataclass
class GaitConfig:
    """The periodic gait (the baseline; the Gait Adaptor replaces it later)."""

    pattern: str = "tripod"
    """A gait of the robot's parameter file: tripod, tetrapod or wave."""
    offsets: dict[str, float] = dataclasses.field(default_factory=dict)
    """Any phase-offset table instead of ``pattern``: leg -> lift-off phase in [0, 1)."""
    period_duty: str = "table"
    """``table``: period and duty from module B's table at the commanded speed;
    ``fixed``: the ``period`` and ``duty`` below."""
    period_duty_table: str = ""
    """The table file; empty: the robot's own (models/<robot>/period_duty_table.json)."""
    period: float = 0.7
    """Step period T [s] (``period_duty: fixed``)."""
    duty: float = 0.55
    """Share of the period a leg is in stance (``period_duty: fixed``)."""
    swing_trajectory: str = "optimized"
    """Swing foot curve: ``optimized`` (module A's swing library of the robot), or the
    baselines ``cycloid`` and ``polynomial`` (symmetric cubic)."""
    swing_library: str = ""
    """The swing library file; empty: the robot's own (models/<robot>/swing_library.npz)."""
    step_height: float = 0.06
    """Swing apex above the lift-off/touch-down line [m]."""


@dataclasses.dataclass
class ControllerConfig:
    """Whole-body controller weights and gains (accelerations per unit error)."""

    rate: float = 500.0
    """Control rate [Hz]."""
    body_kp: list[float] = _list(60.0, 60.0, 150.0)
    """Body position gains x, y, z [1/s^2]."""
    body_kd: list[float] = _list(20.0, 20.0, 25.0)
    """Body velocity gains [1/s]."""
    orientation_kp: float = 150.0
    orientation_kd: float = 25.0
    swing_kp: float = 800.0
    swing_kd: float = 50.0
    body_weight: float = 10.0
    """Cost weight of the body pose task."""
    swing_weight: float = 3.0
    """Cost weight of the swing-foot task."""
    regularization: float = 1e-4
    """Cost weight on accelerations, forces and torques."""
    torque_weight: float = 0.0
    """Extra cost weight on joint torques (energy: the squared-torque electric loss)."""
    min_normal_force: float = 2.0
    """Least normal force on a stance foot [N]."""
    max_position_error: float = 0.05
    """The horizontal body position target stays within this of the estimate [m]."""


@dataclasses.dataclass
class HardwareConfig:
    """The link to the robot (``MakeStation(hardware=True)``, docs/hardware_protocol.md).

    Durations are robot-clock seconds. The robot clock runs at ``real_time_rate`` times
    the wall clock: 1 on the real robot; the robot-side bridge can run the simulated
    robot slower, for a controller that is not real-time on the machine at hand."""

    state_endpoint: str = "tcp://127.0.0.1:5601"
    """The robot publishes its state here (the robot binds, the controller connects)."""
    command_endpoint: str = "tcp://127.0.0.1:5602"
    """The robot takes joint commands here (the robot binds, the controller connects)."""
    remote_command_endpoint: str = "tcp://127.0.0.1:5603"
    """Remote velocity commands (``command.kind: remote``) arrive here (the controller
    binds, a teleop connects)."""
    state_timeout: float = 0.02
    """A state older than this is a fault: damping goes out [s]."""
    connect_timeout: float = 5.0
    """How long to wait for the first state message [s]."""
    healthy_messages_to_clear: int = 10
    """Consecutive good states that clear a malformed-message fault."""
    remote_command_timeout: float = 0.5
    """A remote velocity command older than this is stale: the robot stops [s]."""
    controller_timeout: float = 0.02
    """The diagram sent no command for this long: it is stuck, the link sends damping [s]."""
    robot_command_timeout: float = 0.05
    """The robot side applies damping when no command came for this long [s]."""
    damping_gain: float = 2.5
    """Joint damping of the safe command [N m s/rad]."""
    real_time_rate: float = 1.0
    """Robot clock / wall clock (1 on the real robot)."""
    max_clock_lag: float = 0.1
    """The controller is at fault when its clock falls this far behind the robot's [s]."""


@dataclasses.dataclass
class SafetyConfig:
    """The controller's safety mode: what it does on a station fault or a stale
    command, and when it resumes."""

    damping_delay: float = 0.1
    """A station fault that lasts this long turns standing still into damping [s]."""
    resume_delay: float = 0.5
    """Healthy this long before resuming [s]."""
    standup_timeout: float = 15.0
    """A stand-up (at start-up, or a re-stand after damping) that has not held a still
    stance this long after it began turns into damping [s]..."""
    max_restands: int = 3
    """...and after this many re-stands the robot stays in damping (an operator's call)."""


INITIAL_POSE_KINDS = ("standing", "lying", "hanging")


@dataclasses.dataclass
class InitialPose:
    """Where and how the robot starts.

    The pose rests on the real terrain. On a slope it is placed on the plane: ``lying``
    with its belly on it and ``standing`` with its feet on it (the body parallel to the
    slope, the joints as on flat ground), ``hanging`` level with its lowest foot the
    robot's hanging clearance above the highest ground under a foot. Where the pose so
    placed would cut into a box (a box under its belly, say), the station lifts it clear
    of the boxes and lets it settle, joints locked at the pose's angles, before the run:
    the run starts from the pose it came to rest in (tilted onto the box).
    """

    kind: str = "standing"
    """``standing`` (nominal stance, feet on the ground), ``lying`` (on the belly, legs
    spread and lifted) or ``hanging`` (in the air, legs straight down); the numbers for
    each are in the robot's parameter file."""
    position: list[float] = _list(0.0, 0.0)
    """Body x, y in the WCS [m]."""
    yaw: float = 0.0
    """Heading [rad]."""
    joint_noise: float = 0.0
    """Standard deviation of Gaussian noise on each initial joint angle [rad], drawn
    from ``random_seed``."""


@dataclasses.dataclass
class Scenario:
    """One run: the robot, the physics, the world, what happens to the robot, for how
    long, and how it is shown."""

    robot: str = DEFAULT_ROBOT
    """Directory of the robot's parameter file and model, as a ``package://`` URL or a
    path."""
    plant_config: MultibodyPlantConfig = dataclasses.field(
        default_factory=lambda: MultibodyPlantConfig(
            time_step=0.001,
            discrete_contact_approximation="sap",
            contact_model="point",
        )
    )
    """Drake's plant configuration: discrete 1 ms, SAP, point contact by default."""
    simulator_config: SimulatorConfig = dataclasses.field(
        default_factory=lambda: SimulatorConfig(target_realtime_rate=0.0)
    )
    """Drake's simulator configuration (as fast as possible by default)."""
    visualization: VisualizationConfig = dataclasses.field(
        default_factory=lambda: VisualizationConfig(
            publish_period=1.0 / 32.0, publish_contacts=True, enable_alpha_sliders=False
        )
    )
    """Drake's visualization configuration (used when a Meshcat is given)."""
    terrain: Terrain = dataclasses.field(default_factory=Terrain)
    disturbances: Disturbances = dataclasses.field(default_factory=Disturbances)
    initial_pose: InitialPose = dataclasses.field(default_factory=InitialPose)
    command: CommandConfig = dataclasses.field(default_factory=CommandConfig)
    gait: GaitConfig = dataclasses.field(default_factory=GaitConfig)
    controller: ControllerConfig = dataclasses.field(default_factory=ControllerConfig)
    safety: SafetyConfig = dataclasses.field(default_factory=SafetyConfig)
    hardware: HardwareConfig = dataclasses.field(default_factory=HardwareConfig)
    duration: float = 6.0
    """Simulated time [s]."""
    random_seed: int = 0
    """Seeds every random draw of the run (SetRandomContext)."""


# --- YAML structure check ----------------------------------------------------------------


def _schema_fields(schema) -> dict | None:
    """Field name -> type for a dataclass or a Drake config struct, else None."""
    if dataclasses.is_dataclass(schema):
        hints = typing.get_type_hints(schema)
        return {f.name: hints[f.name] for f in dataclasses.fields(schema)}
    fields = getattr(schema, "__fields__", None)
    if isinstance(fields, tuple):
        return {f.name: f.type for f in fields}
    return None


def _type_name(kind) -> str:
    return {float: "a number", int: "an integer", str: "a string", bool: "true or false"}.get(
        kind, getattr(kind, "__name__", str(kind))
    )


def check_yaml_against_schema(data, schema, path: str = "") -> None:
    """Raises ScenarioError naming the first unknown field or wrong type in ``data``."""
    name = path or "scenario"
    origin = typing.get_origin(schema)
    if origin is typing.Union or origin is types.UnionType:
        options = [a for a in typing.get_args(schema) if a is not type(None)]
        if data is None:
            return
        check_yaml_against_schema(data, options[0], path)
        return
    if origin is dict:
        if not isinstance(data, dict):
            raise ScenarioError(f"{name}: expected a mapping, got {data!r}")
        _, value_type = typing.get_args(schema)
        for key, value in data.items():
            check_yaml_against_schema(value, value_type, f"{path}.{key}")
        return
    if origin is list:
        if not isinstance(data, list):
            raise ScenarioError(f"{name}: expected a list, got {data!r}")
        (item,) = typing.get_args(schema)
        for i, value in enumerate(data):
            check_yaml_against_schema(value, item, f"{path}[{i}]")
        return
    fields = _schema_fields(schema)
    if fields is not None:
        if not isinstance(data, dict):
            raise ScenarioError(f"{name}: expected a mapping of fields, got {data!r}")
        for key, value in data.items():
            if key not in fields:
                raise ScenarioError(f"{name}: unknown field {key!r} (fields: {', '.join(fields)})")
            check_yaml_against_schema(value, fields[key], f"{path}.{key}" if path else key)
        return
    if schema is float:
        ok = isinstance(data, (int, float)) and not isinstance(data, bool)
    elif schema is int:
        ok = isinstance(data, int) and not isinstance(data, bool)
    elif schema is bool:
        ok = isinstance(data, bool)
    elif schema is str:
        ok = isinstance(data, str)
    else:
        ok = True  # Drake-specific leaf types (e.g. Rgba): Drake checks them.
    if not ok:
        raise ScenarioError(f"{name}: expected {_type_name(schema)}, got {data!r}")


# --- Loading and validation --------------------------------------------------------------


def _overlay(scenario: Scenario, text: str, source: str) -> Scenario:
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ScenarioError(f"{source}: not valid YAML: {e}") from None
    if data is None:
        return scenario
    check_yaml_against_schema(data, Scenario)
    try:
        return yaml_load_typed(schema=Scenario, data=text, defaults=scenario)
    except (RuntimeError, ValueError) as e:
        raise ScenarioError(f"{source}: {e}") from None


def load_scenario(
    filename: str | Path | None = None,
    text: str | None = None,
    validate: bool = True,
) -> Scenario:
    """Defaults, overlaid by ``filename`` then by ``text``; validated unless told not to."""
    scenario = Scenario()
    if filename is not None:
        path = Path(filename)
        if not path.exists():
            raise ScenarioError(f"scenario file {path} does not exist")
        scenario = _overlay(scenario, path.read_text(), str(path))
    if text:
        scenario = _overlay(scenario, text, "--scenario-text")
    if validate:
        validate_scenario(scenario)
    return scenario


def _finite(value, field: str) -> float:
    if not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError(f"{field} = {value!r}: must be a finite number")
    return float(value)


def _positive(value, field: str) -> None:
    if _finite(value, field) <= 0:
        raise ScenarioError(f"{field} = {value}: must be > 0")


def _non_negative(value, field: str) -> None:
    if _finite(value, field) < 0:
        raise ScenarioError(f"{field} = {value}: must be >= 0")


def _vector(value, size: int, field: str) -> None:
    if len(value) != size:
        raise ScenarioError(f"{field} = {value}: must have {size} entries")
    for i, v in enumerate(value):
        _finite(v, f"{field}[{i}]")


AXES = ("vx", "vy", "yaw rate")


def validate_velocity_command(
    velocity: typing.Sequence[float], limits: typing.Sequence[float], field: str
) -> None:
    """Raises ScenarioError if a command is NaN or beyond its limits, naming both."""
    if len(velocity) != 3:
        raise ScenarioError(f"{field} = {list(velocity)}: must be [vx, vy, yaw rate]")
    for i, (value, limit) in enumerate(zip(velocity, limits, strict=True)):
        if not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ScenarioError(f"{field}[{i}] ({AXES[i]}) = {value}: must be a finite number")
        if abs(value) > limit + 1e-12:
            raise ScenarioError(
                f"{field}[{i}] ({AXES[i]}) = {value}: beyond the limit {limit} "
                f"(command.max_velocity[{i}])"
            )


def _validate_command(command: CommandConfig) -> None:
    if command.kind not in COMMAND_KINDS:
        raise ScenarioError(
            f"command.kind = {command.kind!r}: must be one of {', '.join(COMMAND_KINDS)}"
        )
    _vector(command.max_velocity, 3, "command.max_velocity")
    _vector(command.max_acceleration, 3, "command.max_acceleration")
    for i in range(3):
        _positive(command.max_velocity[i], f"command.max_velocity[{i}]")
        _positive(command.max_acceleration[i], f"command.max_acceleration[{i}]")
    validate_velocity_command(command.velocity, command.max_velocity, "command.velocity")
    for i, segment in enumerate(command.profile):
        _positive(segment.duration, f"command.profile[{i}].duration")
        validate_velocity_command(
            segment.velocity, command.max_velocity, f"command.profile[{i}].velocity"
        )
    if command.kind == "profile" and not command.profile:
        raise ScenarioError("command.kind = 'profile' but command.profile is empty")
    _positive(command.stroll_segment_time, "command.stroll_segment_time")


def validate_scenario(scenario: Scenario, leg_names: typing.Sequence[str] | None = None) -> None:
    """Checks values the types cannot: ranges, sizes, and (given them) leg names.

    Raises:
        ScenarioError: naming the field, its value and the limit.
    """
    _positive(scenario.duration, "duration")
    _positive(scenario.plant_config.time_step, "plant_config.time_step")
    if scenario.random_seed < 0:
        raise ScenarioError(f"random_seed = {scenario.random_seed}: must be >= 0")
    terrain = scenario.terrain
    _positive(terrain.friction, "terrain.friction")
    if terrain.trench is not None:
        trench = terrain.trench
        _vector(trench.center, 2, "terrain.trench.center")
        _positive(trench.width, "terrain.trench.width")
        _positive(trench.depth, "terrain.trench.depth")
        _finite(trench.heading, "terrain.trench.heading")
        if trench.extent <= trench.width:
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
        if not 0.0 <= _finite(slope.angle, "terrain.slope.angle") < 0.5 * math.pi:
            raise ScenarioError(
                f"terrain.slope.angle = {slope.angle}: must be in [0, {0.5 * math.pi:.4f}) rad"
            )
        _finite(slope.downhill_heading, "terrain.slope.downhill_heading")
        _vector(slope.origin, 2, "terrain.slope.origin")
    for i, box in enumerate(terrain.boxes):
        _vector(box.center, 3, f"terrain.boxes[{i}].center")
        _vector(box.size, 3, f"terrain.boxes[{i}].size")
        for j, s in enumerate(box.size):
            _positive(s, f"terrain.boxes[{i}].size[{j}]")
        _finite(box.yaw, f"terrain.boxes[{i}].yaw")
    dt = scenario.plant_config.time_step
    for i, kick in enumerate(scenario.disturbances.body_kicks):
        field = f"disturbances.body_kicks[{i}]"
        _non_negative(kick.time, f"{field}.time")
        _vector(kick.direction, 3, f"{field}.direction")
        if math.hypot(*kick.direction) < 1e-9:
            raise ScenarioError(f"{field}.direction = {kick.direction}: must not be zero")
        _positive(kick.impulse, f"{field}.impulse")
        _positive(kick.duration, f"{field}.duration")
        if kick.duration < dt - 1e-12:
            raise ScenarioError(
                f"{field}.duration = {kick.duration}: must be at least the plant time step {dt}"
            )
    for i, drag in enumerate(scenario.disturbances.foot_drags):
        field = f"disturbances.foot_drags[{i}]"
        _non_negative(drag.start, f"{field}.start")
        if _finite(drag.end, f"{field}.end") <= drag.start:
            raise ScenarioError(f"{field}.end = {drag.end}: must be after start = {drag.start}")
        _vector(drag.force, 3, f"{field}.force")
        if leg_names is not None and drag.leg not in leg_names:
            raise ScenarioError(
                f"{field}.leg = {drag.leg!r}: not a leg of this robot "
                f"(legs: {', '.join(leg_names)})"
            )
    for i, fault in enumerate(scenario.disturbances.link_faults):
        field = f"disturbances.link_faults[{i}]"
        _non_negative(fault.start, f"{field}.start")
        if _finite(fault.end, f"{field}.end") <= fault.start:
            raise ScenarioError(f"{field}.end = {fault.end}: must be after start = {fault.start}")
        if not 1 <= fault.code <= 6:
            raise ScenarioError(f"{field}.code = {fault.code}: must be a LinkFault code, 1..6")
    _validate_command(scenario.command)
    gait = scenario.gait
    for leg, offset in gait.offsets.items():
        if not 0.0 <= _finite(offset, f"gait.offsets.{leg}") < 1.0:
            raise ScenarioError(f"gait.offsets.{leg} = {offset}: must be in [0, 1)")
        if leg_names is not None and leg not in leg_names:
            raise ScenarioError(
                f"gait.offsets.{leg}: not a leg of this robot (legs: {', '.join(leg_names)})"
            )
    if gait.offsets and leg_names is not None and set(gait.offsets) != set(leg_names):
        raise ScenarioError(
            f"gait.offsets: needs every leg ({', '.join(leg_names)}), has {', '.join(gait.offsets)}"
        )
    if gait.pattern not in GAIT_PATTERNS:
        raise ScenarioError(
            f"gait.pattern = {gait.pattern!r}: must be one of {', '.join(GAIT_PATTERNS)}"
        )
    if gait.swing_trajectory not in SWING_TRAJECTORIES:
        raise ScenarioError(
            f"gait.swing_trajectory = {gait.swing_trajectory!r}: must be one of "
            f"{', '.join(SWING_TRAJECTORIES)}"
        )
    if gait.period_duty not in PERIOD_DUTY_SOURCES:
        raise ScenarioError(
            f"gait.period_duty = {gait.period_duty!r}: must be one of "
            f"{', '.join(PERIOD_DUTY_SOURCES)}"
        )
    _positive(gait.period, "gait.period")
    if not 0.0 < _finite(gait.duty, "gait.duty") < 1.0:
        raise ScenarioError(f"gait.duty = {gait.duty}: must be in (0, 1)")
    _non_negative(gait.step_height, "gait.step_height")
    control = scenario.controller
    _positive(control.rate, "controller.rate")
    for name in ("body_kp", "body_kd"):
        _vector(getattr(control, name), 3, f"controller.{name}")
    hardware = scenario.hardware
    for name in ("state_endpoint", "command_endpoint", "remote_command_endpoint"):
        endpoint = getattr(hardware, name)
        if "://" not in endpoint:
            raise ScenarioError(
                f"hardware.{name} = {endpoint!r}: must be a ZeroMQ endpoint such as "
                "tcp://127.0.0.1:5601"
            )
    for name in (
        "state_timeout",
        "connect_timeout",
        "remote_command_timeout",
        "robot_command_timeout",
        "controller_timeout",
        "damping_gain",
        "real_time_rate",
        "max_clock_lag",
    ):
        _positive(getattr(hardware, name), f"hardware.{name}")
    if hardware.healthy_messages_to_clear < 1:
        raise ScenarioError(
            f"hardware.healthy_messages_to_clear = {hardware.healthy_messages_to_clear}: "
            "must be >= 1"
        )
    safety, period = scenario.safety, 1.0 / control.rate
    for name in ("damping_delay", "resume_delay", "standup_timeout"):
        if _finite(getattr(safety, name), f"safety.{name}") < period - 1e-12:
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
    _vector(pose.position, 2, "initial_pose.position")
    _finite(pose.yaw, "initial_pose.yaw")
    _non_negative(pose.joint_noise, "initial_pose.joint_noise")
