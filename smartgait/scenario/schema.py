"""The scenario's schema: every field of a run, typed and documented, as dataclasses
Drake's ``yaml_load_typed`` reads.

Variants are tagged unions (Drake's ``typing.Union`` with the YAML tag naming the class):
``command: !Stroll {segment_time: 2.5}``, ``gait: {period_duty: !Fixed {period: 0.7}}``,
``gait: {swing_trajectory: !Cycloid {}}``. Each variant checks its own values
(``validate``); :mod:`smartgait.scenario.validation` checks the rest.
"""

# No "from __future__ import annotations": Drake's yaml_load_typed reads the field
# types as objects, not strings.
import dataclasses
import typing

import numpy as np
from pydrake.multibody.plant import MultibodyPlantConfig
from pydrake.systems.analysis import SimulatorConfig
from pydrake.visualization import VisualizationConfig

from smartgait.robot.description import DEFAULT_ROBOT
from smartgait.scenario.checks import (
    ScenarioError,
    fraction,
    positive,
    validate_velocity_command,
    vector,
)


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
    known: bool = True
    """The controller knows where it is: its feet never plan to land in the gap (plus
    ``gait.foothold_margin`` on each side). False: only the simulated robot has it."""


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


# --- The velocity command: one of four variants ----------------------------------------


@dataclasses.dataclass
class CommandLimits:
    """What every velocity command shares: its limits. Times count from the start of
    walking (after the stand-up); the command moves toward each target under the
    acceleration limits."""

    max_velocity: list[float] = _list(1.0, 0.5, 1.0)
    """Limits on |vx|, |vy|, |yaw rate|; a command beyond them is rejected."""
    max_acceleration: list[float] = _list(1.0, 1.0, 2.0)
    """Limits on the command's rate of change [m/s^2, m/s^2, rad/s^2]."""

    def validate(self, field: str) -> None:
        vector(self.max_velocity, 3, f"{field}.max_velocity")
        vector(self.max_acceleration, 3, f"{field}.max_acceleration")
        for i in range(3):
            positive(self.max_velocity[i], f"{field}.max_velocity[{i}]")
            positive(self.max_acceleration[i], f"{field}.max_acceleration[{i}]")

    def first_target(self) -> np.ndarray:
        """The first velocity the walk heads for (its metrics window opens once the
        command can have reached it)."""
        raise NotImplementedError


@dataclasses.dataclass
class Constant(CommandLimits):
    """``!Constant``: hold ``velocity`` (the default command)."""

    velocity: list[float] = _list(0.3, 0.0, 0.0)
    """[vx, vy, yaw rate] in the heading frame [m/s, m/s, rad/s]."""

    def validate(self, field: str) -> None:
        super().validate(field)
        validate_velocity_command(self.velocity, self.max_velocity, f"{field}.velocity")

    def first_target(self) -> np.ndarray:
        return np.asarray(self.velocity, float)


@dataclasses.dataclass
class CommandSegment:
    """One piece of a scripted command: move toward ``velocity`` and hold it."""

    duration: float = 2.0
    """[s]"""
    velocity: list[float] = _list(0.0, 0.0, 0.0)
    """Target [vx, vy, yaw rate] in the heading frame [m/s, m/s, rad/s]."""


@dataclasses.dataclass
class Profile(CommandLimits):
    """``!Profile``: the ``segments`` in turn, then stop."""

    segments: list[CommandSegment] = dataclasses.field(default_factory=list)

    def validate(self, field: str) -> None:
        super().validate(field)
        if not self.segments:
            raise ScenarioError(f"{field}.segments: a !Profile needs at least one segment")
        for i, segment in enumerate(self.segments):
            positive(segment.duration, f"{field}.segments[{i}].duration")
            validate_velocity_command(
                segment.velocity, self.max_velocity, f"{field}.segments[{i}].velocity"
            )

    def first_target(self) -> np.ndarray:
        return np.asarray(self.segments[0].velocity, float)


STROLL_SHARE = 0.6
"""A stroll's targets stay within this share of the command's limits."""


@dataclasses.dataclass
class Stroll(CommandLimits):
    """``!Stroll``: seeded random targets within 60% of the limits, a new one every
    ``segment_time``, sometimes a pause (``random_seed``)."""

    segment_time: float = 2.5
    """[s]"""

    def validate(self, field: str) -> None:
        super().validate(field)
        positive(self.segment_time, f"{field}.segment_time")

    def target_limits(self) -> np.ndarray:
        """The farthest a target can be on each axis [vx, vy, yaw rate], either way."""
        return STROLL_SHARE * np.asarray(self.max_velocity, float)

    def first_target(self) -> np.ndarray:
        return self.target_limits()


@dataclasses.dataclass
class Remote(CommandLimits):
    """``!Remote``: velocity commands over ZeroMQ at ``hardware.remote_command_endpoint``
    (e.g. from ``smartgait-teleop``), within the limits."""

    def first_target(self) -> np.ndarray:
        return np.zeros(3)


Command = typing.Union[Constant, Profile, Stroll, Remote]  # noqa: UP007 (Drake reads it)
"""The velocity command's variants; untagged means ``!Constant``."""


# --- The gait: period & duty source and swing trajectory variants ----------------------

GAIT_PATTERNS = ("tripod", "tetrapod", "wave")


@dataclasses.dataclass
class Table:
    """``!Table``: period and duty from module B's table at the commanded speed."""

    file: str = ""
    """The table file; empty: the robot's own (models/<robot>/period_duty_table.json)."""

    def validate(self, field: str) -> None:
        pass


MAX_FIXED_PERIOD = 10.0
"""[s] A fixed step period at most (module B's grid ends at 1.2 s)."""
MIN_FIXED_PERIOD = 0.1
"""[s] A fixed step period at least (at duty 0.5 a 50 ms swing; module B's grid starts
at 0.4 s)."""


@dataclasses.dataclass
class Fixed:
    """``!Fixed``: one period and duty throughout."""

    period: float = 0.7
    """Step period T [s]."""
    duty: float = 0.55
    """Share of the period a leg is in stance."""

    def validate(self, field: str) -> None:
        positive(self.period, f"{field}.period")
        if not MIN_FIXED_PERIOD <= self.period <= MAX_FIXED_PERIOD:
            raise ScenarioError(
                f"{field}.period = {self.period}: must be in [{MIN_FIXED_PERIOD}, "
                f"{MAX_FIXED_PERIOD}] s"
            )
        fraction(self.duty, f"{field}.duty")


PeriodDuty = typing.Union[Table, Fixed]  # noqa: UP007
"""Where the gait's period and duty come from; untagged means ``!Table``."""


@dataclasses.dataclass
class Optimized:
    """``!Optimized``: module A's optimized two-segment Bezier swings, from the swing
    library (the cycloid where it has no entry, counted)."""

    library: str = ""
    """The swing library file; empty: the robot's own (models/<robot>/swing_library.npz)."""

    def validate(self, field: str) -> None:
        pass


@dataclasses.dataclass
class Cycloid:
    """``!Cycloid``: the paper's cycloid baseline."""

    def validate(self, field: str) -> None:
        pass


@dataclasses.dataclass
class Polynomial:
    """``!Polynomial``: the symmetric-cubic baseline."""

    def validate(self, field: str) -> None:
        pass


SwingTrajectory = typing.Union[Optimized, Cycloid, Polynomial]  # noqa: UP007
"""The swing foot curve; untagged means ``!Optimized``."""


@dataclasses.dataclass
class Periodic:
    """``!Periodic``: every leg lifts when the gait's clock passes its phase offset (the
    ``pattern``'s or ``offsets``): the baseline."""

    def validate(self, field: str) -> None:
        pass


@dataclasses.dataclass
class Adaptive:
    """``!Adaptive``: the full Smart Gait. The Gait Adaptor (module C) decides from the
    robot's state which legs lift and for how long; ``pattern`` and ``offsets`` are not
    used. Its weights are the robot's, the same for every scenario."""

    def validate(self, field: str) -> None:
        pass


GaitMode = typing.Union[Periodic, Adaptive]  # noqa: UP007
"""Who decides when legs lift; untagged means ``!Periodic``."""


@dataclasses.dataclass
class GaitConfig:
    """The gait: who times the lifts (``mode``), the period and duty, the swing curves."""

    mode: GaitMode = dataclasses.field(default_factory=Periodic)
    """``!Periodic {}`` (the default: the clock of ``pattern``) or ``!Adaptive {}`` (the
    Gait Adaptor, module C)."""

    pattern: str = "tripod"
    """A gait of the robot's parameter file: tripod, tetrapod or wave."""
    offsets: dict[str, float] = dataclasses.field(default_factory=dict)
    """Any phase-offset table instead of ``pattern``: leg -> lift-off phase in [0, 1)."""
    period_duty: PeriodDuty = dataclasses.field(default_factory=Table)
    """``!Table {}`` (module B's table, the default) or ``!Fixed {period, duty}``."""
    swing_trajectory: SwingTrajectory = dataclasses.field(default_factory=Optimized)
    """``!Optimized {}`` (module A's library, the default), ``!Cycloid {}`` or
    ``!Polynomial {}``."""
    step_height: float = 0.06
    """Swing apex above the lift-off/touch-down line [m]."""
    foothold_margin: float = 0.05
    """Virtual safety margin [m]: known forbidden terrain (a trench's gap) is widened by
    this much on each side before footholds are planned around it (the paper's 0.05 m)."""


def variant_name(value) -> str:
    """A variant's YAML tag without the ``!``, lower case: ``stroll``, ``fixed``, ..."""
    return type(value).__name__.lower()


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
    foot_force_estimate: bool = False
    """Estimate each foot's ground force from the measured joint torques (the WBC's
    ``foot_force_estimate`` output, logged with the walk; zero when false). Nothing acts
    on it yet, so it is off by default: in simulation it costs the WBC's tick a fifth
    or more (README, The controller)."""


@dataclasses.dataclass
class LinkKeyFiles:
    """CurveZMQ certificates of the robot link (``smartgait-keys DIR`` makes them; paths
    from the working directory). Empty: the link runs unauthenticated and in the clear,
    which only loopback endpoints allow (docs/hardware_protocol.md, "Security").

    Each side needs its own secret certificate and the others' public ones: on the
    controller ``robot: keys/robot.key`` and ``controller: keys/controller.key_secret``,
    on the robot the other way round (one machine running both may name both secrets)."""

    robot: str = ""
    """The robot's certificate: the controller takes states only from it and sends
    commands only to it; the robot side needs its secret one."""
    controller: str = ""
    """The controller's certificate: the robot serves states to it and takes joint
    commands from it only; the controller needs its secret one."""
    teleops: list[str] = dataclasses.field(default_factory=list)
    """Public certificates of the remotes (smartgait-teleop) allowed to send velocity
    commands; none: no remote gets in."""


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
    """Remote velocity commands (``command: !Remote {}``) arrive here (the controller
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
    real_time_rate: float = 1.0
    """Robot clock / wall clock (1 on the real robot)."""
    max_clock_lag: float = 0.1
    """The controller is at fault when its clock falls this far behind its real-time
    schedule (the wall clock times real_time_rate, from the best it has kept) [s]."""
    keys: LinkKeyFiles = dataclasses.field(default_factory=LinkKeyFiles)
    """CurveZMQ certificates; required when an endpoint is not loopback."""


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


@dataclasses.dataclass
class SensorsConfig:
    """The simulated robot's sensors: by default they err as the robot's do (its
    parameter file's ``sensors``: IMU noise, biases, attitude-filter error and delay;
    encoder counts and speeds by differencing), drawn from ``random_seed``. The real
    robot's sensors are its own: this section does not reach them."""

    ideal: bool = False
    """Exact readings with no delay (the plant's state, as unit tests want it)."""
    noise_scale: float = 1.0
    """Every IMU error times this (0: exact values, still sampled and delayed; 2: an IMU
    twice as bad). The encoders' counts are the robot's either way."""


MAX_SENSOR_NOISE_SCALE = 100.0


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
    sensors: SensorsConfig = dataclasses.field(default_factory=SensorsConfig)
    command: Command = dataclasses.field(default_factory=Constant)
    """The velocity command: a tagged variant (``!Constant``, ``!Profile``, ``!Stroll``,
    ``!Remote``)."""
    gait: GaitConfig = dataclasses.field(default_factory=GaitConfig)
    controller: ControllerConfig = dataclasses.field(default_factory=ControllerConfig)
    safety: SafetyConfig = dataclasses.field(default_factory=SafetyConfig)
    hardware: HardwareConfig = dataclasses.field(default_factory=HardwareConfig)
    duration: float = 6.0
    """Simulated time [s]."""
    random_seed: int = 0
    """Seeds every random draw of the run (SetRandomContext)."""
