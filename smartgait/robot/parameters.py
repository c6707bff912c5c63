"""The robot's parameter file (``models/<robot>/robot.yaml``), typed.

The parameter file is the one place a robot's numbers live. The model generator turns it
into the SDFormat model; the rest of the code reads geometry and inertia from the parsed
model and takes from here only what a model file cannot say (leg names and order, tripod
groups, nominal poses, stand-up tuning).
"""

from __future__ import annotations

import dataclasses
import typing
from pathlib import Path

import numpy as np
import yaml

from smartgait.joint_command import MAX_KD

PARAMETER_FILE_NAME = "robot.yaml"


class ParameterError(ValueError):
    """A robot parameter file is missing a field or holds a value out of range."""


@dataclasses.dataclass(frozen=True)
class LinkParameters:
    length: float
    mass: float
    radius: float


@dataclasses.dataclass(frozen=True)
class StandingPose:
    body_height: float
    footprint: dict[str, np.ndarray]  # leg -> (x, y) in the BCS
    crossing_height: float  # the body's height beside known forbidden ground


@dataclasses.dataclass(frozen=True)
class LyingPose:
    body_height: float
    lateral_spread: float
    foot_lift: float


@dataclasses.dataclass(frozen=True)
class HangingPose:
    clearance: float


@dataclasses.dataclass(frozen=True)
class StandUpParameters:
    kp: float
    kd: float
    control_period: float
    crouch_time: float
    rise_time: float
    intermediate_height: float
    step_time: float
    step_height: float
    direct_time: float
    level_time: float
    level_min_height: float
    reach_margin: float
    touch_force: float
    touchdown_speed: float
    touchdown_depth: float
    belly_clearance: float


@dataclasses.dataclass(frozen=True)
class ImuParameters:
    """The IMU's errors (smartgait.station.imu_errors), per axis. Noise densities are
    the continuous-time white noise's (the datasheet's figure, the angle or velocity
    random walk): a sample's white noise has standard deviation density * sqrt(rate)."""

    rate: float
    """Samples per second [Hz]."""
    delay_samples: int
    """Samples a reading waits after the bus cycle that carries it: the controller reads,
    at each tick, the sample taken 1 + delay_samples sample periods before."""
    gyro_noise_density: float
    """[rad/s/sqrt(Hz)]"""
    gyro_bias_random_walk: float
    """[rad/s/sqrt(s)]"""
    gyro_turn_on_bias: float
    """1 sigma [rad/s]"""
    accel_noise_density: float
    """[m/s^2/sqrt(Hz)]"""
    accel_bias_random_walk: float
    """[m/s^2/sqrt(s)]"""
    accel_turn_on_bias: float
    """1 sigma [m/s^2]"""
    tilt_error: float
    """The attitude filter's roll and pitch error, 1 sigma [rad]."""
    tilt_error_time: float
    """Its correlation time [s]."""


@dataclasses.dataclass(frozen=True)
class EncoderParameters:
    """The joint encoders (smartgait.station.encoder_readings)."""

    rate: float
    """Samples per second [Hz]; the joint velocity is the difference of two samples."""
    counts_per_motor_turn: int
    """Resolution on the motor shaft, before the gearbox (the joint's is gear_ratio
    times finer)."""


@dataclasses.dataclass(frozen=True)
class SensorParameters:
    imu: ImuParameters
    encoders: EncoderParameters


@dataclasses.dataclass(frozen=True)
class WalkingLimits:
    """The commands the robot walks, measured by diagrams/envelope.py: a command beyond
    them is refused where it is given (the scenario at load, the remote command as it
    arrives)."""

    max_forward_speed: float
    """[m/s] vx at most this."""
    max_backward_speed: float
    """[m/s] vx at least minus this."""
    max_lateral_speed: float
    """[m/s] |vy| at most this."""
    max_yaw_rate: float
    """[rad/s] |yaw rate| at most this."""
    max_combined_share: float
    """A command's shares of the three limits (vx of the forward or the backward one,
    |vy| of the lateral, |yaw rate| of its own), summed, at most this: 3 is the whole box
    of the three; less cuts its corners, the fast combinations."""

    def combined_share(self, velocity) -> float:
        """The sum of ``velocity``'s shares of the three limits (max_combined_share)."""
        lower, upper = self.bounds()
        return float(sum(v / upper[i] if v >= 0 else v / lower[i] for i, v in enumerate(velocity)))

    def within_combined_share(self, velocity) -> np.ndarray:
        """``velocity`` scaled back to max_combined_share when its shares sum beyond it
        (its direction kept); as it is otherwise."""
        velocity = np.asarray(velocity, float)
        share = self.combined_share(velocity)
        if share > self.max_combined_share:
            return velocity * (self.max_combined_share / share)
        return velocity

    def beyond(self, axis: int, value: float) -> tuple[str, float] | None:
        """(the parameter, its bound) that ``value`` on ``axis`` (0 vx, 1 vy, 2 yaw rate)
        is beyond, or None within them."""
        lower, upper = self.bounds()
        if lower[axis] - 1e-12 <= value <= upper[axis] + 1e-12:
            return None
        sign = 1.0 if value > 0 else -1.0
        return self.field_of(axis, sign), float(upper[axis] if sign > 0 else -lower[axis])

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) on [vx, vy, yaw rate]."""
        upper = np.array([self.max_forward_speed, self.max_lateral_speed, self.max_yaw_rate])
        lower = -np.array([self.max_backward_speed, self.max_lateral_speed, self.max_yaw_rate])
        return lower, upper

    def field_of(self, axis: int, sign: float) -> str:
        """The parameter that bounds ``axis`` (0 vx, 1 vy, 2 yaw rate) on the ``sign`` side."""
        if axis == 0:
            return "walking.max_forward_speed" if sign > 0 else "walking.max_backward_speed"
        return ("walking.max_lateral_speed", "walking.max_yaw_rate")[axis - 1]


MAX_WALKING_LIMIT = 10.0
"""[m/s, rad/s] A walking limit at most this."""
MAX_IMU_ERROR = 1.0
"""An IMU error figure (noise density, bias, tilt error) at most this, in its units."""
MAX_SENSOR_RATE = 100_000.0
"""[Hz] The fastest sensor sampling modelled (a 10 us sample period)."""
MAX_IMU_DELAY_SAMPLES = 100


@dataclasses.dataclass(frozen=True)
class RobotParameters:
    """Everything in ``robot.yaml``, checked."""

    name: str
    directory: Path
    model_file: str
    body_size: np.ndarray
    body_mass: float
    body_color: list[float]
    leg_names: tuple[str, ...]
    hips: dict[str, np.ndarray]
    tripods: dict[str, tuple[str, ...]]
    tripod_colors: dict[str, list[float]]
    gaits: dict[str, dict[str, float]]
    hip_link: LinkParameters
    thigh: LinkParameters
    shank: LinkParameters
    foot_radius: float
    joint_limits: dict[str, tuple[float, float]]
    joint_damping: float
    gear_ratio: float
    rotor_inertia: float
    peak_torque: float
    max_speed: float
    safe_damping: float
    """Joint damping of the drives' damping mode [N m s/rad]: the safe command the
    controller, the link and the drives fall back to."""
    friction: float
    standing: StandingPose
    lying: LyingPose
    hanging: HangingPose
    standup: StandUpParameters
    sensors: SensorParameters
    walking: WalkingLimits

    @property
    def model_path(self) -> Path:
        return self.directory / self.model_file

    def side(self, leg: str) -> float:
        """+1 for a leg on the left (hip at +y in the BCS), -1 on the right."""
        return 1.0 if self.hips[leg][1] > 0 else -1.0

    def tripod_of(self, leg: str) -> str:
        for group, legs in self.tripods.items():
            if leg in legs:
                return group
        raise ParameterError(f"leg {leg!r} is in no tripod group")


def _get(data: dict, key: str, where: str):
    if not isinstance(data, dict) or key not in data:
        raise ParameterError(f"{where}: missing field {key!r}")
    return data[key]


def _number(value, where: str) -> float:
    """A finite number (not a bool, a string or null), as a float."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{where} = {value!r}: must be a number")
    if not np.isfinite(value):
        raise ParameterError(f"{where} = {value}: must be a finite number")
    return float(value)


def _positive(value, where: str) -> float:
    value = _number(value, where)
    if value <= 0:
        raise ParameterError(f"{where} = {value}: must be a positive number")
    return value


def _vector(value, size: int, where: str) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.shape != (size,) or not np.all(np.isfinite(array)):
        raise ParameterError(f"{where} = {value!r}: must be {size} finite numbers")
    return array


def _safe_damping(value) -> float:
    kd = _positive(value, "actuator.safe_damping")
    if kd > MAX_KD:
        raise ParameterError(
            f"actuator.safe_damping = {kd}: beyond the drives' damping limit MAX_KD = {MAX_KD}"
        )
    return kd


def _non_negative(value, where: str) -> float:
    value = _number(value, where)
    if value < 0:
        raise ParameterError(f"{where} = {value}: must be a finite number >= 0")
    return value


def _at_most(value: float, limit: float, where: str, why: str) -> float:
    if value > limit:
        raise ParameterError(f"{where} = {value}: at most {limit:g} ({why})")
    return value


def _section(
    data: dict, key: str, where: str, fields: typing.Iterable[str], name: str = ""
) -> dict:
    """``data[key]`` (its full name ``name``, default ``key``), a mapping with only
    ``fields`` in it."""
    name = name or key
    section = _get(data, key, where)
    if not isinstance(section, dict):
        raise ParameterError(f"{name}: must be a mapping, got {section!r}")
    unknown = sorted(set(section) - set(fields))
    if unknown:
        raise ParameterError(f"{name}: unknown field {unknown[0]!r} (fields: {', '.join(fields)})")
    return section


def _count(value, low: int, high: int, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ParameterError(f"{where} = {value!r}: must be a whole number in [{low}, {high}]")
    return value


def _rate(value, where: str) -> float:
    rate = _positive(value, where)
    if rate > MAX_SENSOR_RATE:
        raise ParameterError(f"{where} = {rate}: beyond the limit {MAX_SENSOR_RATE} Hz")
    return rate


def _sensors(data: dict, where: str) -> SensorParameters:
    sensors = _section(data, "sensors", where, ("imu", "encoders"))
    imu_fields = [field.name for field in dataclasses.fields(ImuParameters)]
    imu_raw = _section(sensors, "imu", "sensors", imu_fields, "sensors.imu")
    encoder_fields = [field.name for field in dataclasses.fields(EncoderParameters)]
    encoders_raw = _section(sensors, "encoders", "sensors", encoder_fields, "sensors.encoders")
    imu = {}
    for name in imu_fields:
        field = f"sensors.imu.{name}"
        value = _get(imu_raw, name, "sensors.imu")
        if name == "rate":
            imu[name] = _rate(value, field)
        elif name == "delay_samples":
            imu[name] = _count(value, 0, MAX_IMU_DELAY_SAMPLES, field)
        elif name == "tilt_error_time":
            imu[name] = _at_most(_positive(value, field), 3600.0, field, "seconds")
        else:
            imu[name] = _at_most(
                _non_negative(value, field), MAX_IMU_ERROR, field, "a MEMS IMU's are below 0.01"
            )
    return SensorParameters(
        imu=ImuParameters(**imu),
        encoders=EncoderParameters(
            rate=_rate(_get(encoders_raw, "rate", "sensors.encoders"), "sensors.encoders.rate"),
            counts_per_motor_turn=_count(
                _get(encoders_raw, "counts_per_motor_turn", "sensors.encoders"),
                1,
                2**32,
                "sensors.encoders.counts_per_motor_turn",
            ),
        ),
    )


def _walking(data: dict, where: str) -> WalkingLimits:
    fields = [field.name for field in dataclasses.fields(WalkingLimits)]
    walking = _section(data, "walking", where, fields)
    limits = {
        name: _at_most(
            _positive(_get(walking, name, "walking"), f"walking.{name}"),
            3.0 if name == "max_combined_share" else MAX_WALKING_LIMIT,
            f"walking.{name}",
            "the box of the three limits" if name == "max_combined_share" else "m/s or rad/s",
        )
        for name in fields
    }
    return WalkingLimits(**limits)


def duplicate_key(node: yaml.MappingNode) -> str | None:
    """The first key given twice in a YAML mapping node, said with both lines, or None
    (PyYAML's loaders keep the last without a word; a merge key ``<<`` is not a key)."""
    first_line = {}
    for key_node, _ in node.value:
        if not isinstance(key_node, yaml.ScalarNode) or key_node.value == "<<":
            continue
        line = key_node.start_mark.line + 1
        if key_node.value in first_line:
            return (
                f"line {line}: {key_node.value!r} is given twice in one mapping "
                f"(first on line {first_line[key_node.value]})"
            )
        first_line[key_node.value] = line
    return None


class _UniqueKeyLoader(yaml.SafeLoader):
    """PyYAML's safe loader, refusing a key given twice in one mapping."""

    def construct_mapping(self, node, deep=False):
        duplicate = duplicate_key(node)
        if duplicate:
            raise ParameterError(duplicate)
        return super().construct_mapping(node, deep=deep)


def load_robot_parameters(model_directory: str | Path) -> RobotParameters:
    """Reads and checks ``robot.yaml`` in ``model_directory``.

    Raises:
        ParameterError: a field is missing or out of range; the message names it.
        FileNotFoundError: there is no parameter file.
    """
    directory = Path(model_directory).resolve()
    path = directory / PARAMETER_FILE_NAME
    if not path.exists():
        raise FileNotFoundError(f"no robot parameter file {path}")
    try:
        data = yaml.load(path.read_text(), Loader=_UniqueKeyLoader)  # noqa: S506 (safe)
    except ParameterError as e:
        raise ParameterError(f"{path}: {e}") from None
    where = str(path)

    legs = _get(data, "legs", where)
    leg_names = tuple(str(n) for n in _get(legs, "order", f"{where}: legs"))
    if len(set(leg_names)) != len(leg_names) or not leg_names:
        raise ParameterError(f"{where}: legs.order = {leg_names}: names must be unique")
    hips_raw = _get(legs, "hips", f"{where}: legs")
    hips = {}
    for leg in leg_names:
        hips[leg] = _vector(_get(hips_raw, leg, f"{where}: legs.hips"), 3, f"legs.hips.{leg}")
        if abs(hips[leg][1]) < 1e-9:
            raise ParameterError(f"legs.hips.{leg}: a hip on the sagittal plane has no side")
    tripods = {str(k): tuple(v) for k, v in _get(legs, "tripods", f"{where}: legs").items()}
    for group, members in tripods.items():
        for leg in members:
            if leg not in leg_names:
                raise ParameterError(
                    f"legs.tripods.{group}: {leg!r} is not a leg (legs: {', '.join(leg_names)})"
                )
    tripod_colors = {str(k): list(map(float, v)) for k, v in legs.get("tripod_colors", {}).items()}
    gaits = {}
    for gait, offsets in legs.get("gaits", {}).items():
        if set(offsets) != set(leg_names):
            raise ParameterError(
                f"legs.gaits.{gait}: needs an offset for every leg ({', '.join(leg_names)})"
            )
        gaits[str(gait)] = {}
        for leg, offset in offsets.items():
            if not 0.0 <= float(offset) < 1.0:
                raise ParameterError(f"legs.gaits.{gait}.{leg} = {offset}: must be in [0, 1)")
            gaits[str(gait)][leg] = float(offset)

    links = _get(data, "links", where)

    def link(name: str) -> LinkParameters:
        entry = _get(links, name, f"{where}: links")
        return LinkParameters(
            length=_positive(_get(entry, "length", name), f"links.{name}.length"),
            mass=_positive(_get(entry, "mass", name), f"links.{name}.mass"),
            radius=_positive(_get(entry, "radius", name), f"links.{name}.radius"),
        )

    limits_raw = _get(data, "joint_limits", where)
    joint_limits = {}
    for joint in ("hip", "thigh", "shank"):
        lower, upper = map(float, _get(limits_raw, joint, "joint_limits"))
        if not lower < upper:
            raise ParameterError(f"joint_limits.{joint} = [{lower}, {upper}]: lower >= upper")
        joint_limits[joint] = (lower, upper)

    actuator = _get(data, "actuator", where)
    poses = _get(data, "poses", where)
    standing_raw = _get(poses, "standing", "poses")
    footprint_raw = _get(standing_raw, "footprint", "poses.standing")
    body_height = _positive(
        _get(standing_raw, "body_height", "poses.standing"), "poses.standing.body_height"
    )
    # Optional: a robot file without it never lowers its body.
    crossing_height = _positive(
        standing_raw.get("crossing_height", body_height), "poses.standing.crossing_height"
    )
    if crossing_height > body_height:
        raise ParameterError(
            f"poses.standing.crossing_height = {crossing_height}: must be at most "
            f"poses.standing.body_height = {body_height} [m]"
        )
    standing = StandingPose(
        body_height=body_height,
        crossing_height=crossing_height,
        footprint={
            leg: _vector(
                _get(footprint_raw, leg, "poses.standing.footprint"),
                2,
                f"poses.standing.footprint.{leg}",
            )
            for leg in leg_names
        },
    )
    lying_raw = _get(poses, "lying", "poses")
    lying = LyingPose(
        body_height=_positive(
            _get(lying_raw, "body_height", "poses.lying"), "poses.lying.body_height"
        ),
        lateral_spread=_number(
            _get(lying_raw, "lateral_spread", "poses.lying"), "poses.lying.lateral_spread"
        ),
        foot_lift=_number(_get(lying_raw, "foot_lift", "poses.lying"), "poses.lying.foot_lift"),
    )
    hanging = HangingPose(
        clearance=_positive(
            _get(_get(poses, "hanging", "poses"), "clearance", "poses.hanging"),
            "poses.hanging.clearance",
        )
    )
    standup_raw = _get(data, "standup", where)
    standup = StandUpParameters(
        **{
            f.name: _positive(_get(standup_raw, f.name, "standup"), f"standup.{f.name}")
            for f in dataclasses.fields(StandUpParameters)
        }
    )
    body = _get(data, "body", where)
    return RobotParameters(
        name=str(_get(data, "name", where)),
        directory=directory,
        model_file=str(_get(data, "model_file", where)),
        body_size=_vector(_get(body, "size", "body"), 3, "body.size"),
        body_mass=_positive(_get(body, "mass", "body"), "body.mass"),
        body_color=list(map(float, body.get("color", [0.5, 0.5, 0.5, 1.0]))),
        leg_names=leg_names,
        hips=hips,
        tripods=tripods,
        tripod_colors=tripod_colors,
        gaits=gaits,
        hip_link=link("hip"),
        thigh=link("thigh"),
        shank=link("shank"),
        foot_radius=_positive(_get(links, "foot_radius", "links"), "links.foot_radius"),
        joint_limits=joint_limits,
        joint_damping=float(data.get("joint_damping", 0.0)),
        gear_ratio=_positive(_get(actuator, "gear_ratio", "actuator"), "actuator.gear_ratio"),
        rotor_inertia=_positive(
            _get(actuator, "rotor_inertia", "actuator"), "actuator.rotor_inertia"
        ),
        peak_torque=_positive(_get(actuator, "peak_torque", "actuator"), "actuator.peak_torque"),
        max_speed=_positive(_get(actuator, "max_speed", "actuator"), "actuator.max_speed"),
        safe_damping=_safe_damping(_get(actuator, "safe_damping", "actuator")),
        friction=_positive(
            _get(_get(data, "contact", where), "friction", "contact"), "contact.friction"
        ),
        standing=standing,
        lying=lying,
        hanging=hanging,
        standup=standup,
        sensors=_sensors(data, where),
        walking=_walking(data, where),
    )
