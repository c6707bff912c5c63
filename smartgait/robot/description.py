"""The robot as the controller sees it: legs, joints, frames and kinematics, read from
the model files rather than typed twice.

``RobotDescription.load("package://smartgait_models/littlestrong/robot.yaml")`` parses the
parameter file and the SDFormat model it names, then reads every geometric number (hip
positions, link lengths, joint and effort limits, masses) from the parsed
MultibodyPlant. The parameter file contributes only what a model cannot say: leg order,
tripod groups, nominal poses and stand-up tuning.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np
from pydrake.multibody.parsing import PackageMap, Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex

from smartgait.robot.leg_kinematics import LegKinematics
from smartgait.robot.parameters import RobotParameters, load_robot_parameters

MODELS_PACKAGE = "smartgait_models"
JOINT_KINDS = ("hip", "thigh", "shank")
DEFAULT_ROBOT = f"package://{MODELS_PACKAGE}/littlestrong"


def models_directory() -> Path:
    """The ``models/`` directory (override with the SMARTGAIT_MODELS environment variable)."""
    override = os.environ.get("SMARTGAIT_MODELS")
    if override:
        return Path(override).resolve()
    return Path(__file__).resolve().parents[2] / "models"


def make_package_map() -> PackageMap:
    package_map = PackageMap()
    package_xml = models_directory() / "package.xml"
    if not package_xml.exists():
        raise FileNotFoundError(
            f"{package_xml} not found: install smartgait from its source tree "
            "(pip install -e .) or set SMARTGAIT_MODELS to the models/ directory"
        )
    package_map.AddPackageXml(str(package_xml))
    return package_map


def resolve_robot_directory(robot: str) -> Path:
    """Maps ``package://smartgait_models/<robot>`` or a filesystem path to a directory."""
    if robot.startswith("package://"):
        package, _, rest = robot[len("package://") :].partition("/")
        root = Path(make_package_map().GetPath(package))
        path = root / rest
    else:
        path = Path(robot)
    path = path.resolve()
    if not path.is_dir():
        raise FileNotFoundError(f"robot model directory {robot!r} ({path}) does not exist")
    return path


def add_robot_to_plant(
    plant: MultibodyPlant, params: RobotParameters, parser: Parser | None = None
) -> ModelInstanceIndex:
    """Parses the robot's model file into ``plant`` and returns its model instance."""
    parser = parser or Parser(plant)
    parser.package_map().AddMap(make_package_map())
    (instance,) = parser.AddModels(str(params.model_path))
    return instance


def leg_joint_names(leg_names) -> list[str]:
    """Joint names in the project's fixed order: legs in order, hip/thigh/shank in each."""
    return [f"{leg}_{kind}" for leg in leg_names for kind in JOINT_KINDS]


@dataclasses.dataclass(frozen=True)
class RobotDescription:
    """Legs, joints and geometry of a hexapod, read from its model.

    Attributes:
        params: the parameter file.
        leg_names: legs in the project's order (BR, BL, ML, FL, FR, MR for LittleStrong).
        joint_names: 18 joint names, leg by leg, hip/thigh/shank.
        hip_positions: leg -> hip joint origin in the BCS [m] (from the model).
        legs: leg -> closed-form kinematics in its LCS.
        total_mass: robot mass [kg].
        body_mass: mass of the body link alone [kg].
        effort_limits: 18 joint torque limits [N m].
        velocity_limits: 18 joint speed limits [rad/s].
        position_lower, position_upper: 18 joint position limits [rad].
    """

    params: RobotParameters
    leg_names: tuple[str, ...]
    joint_names: tuple[str, ...]
    hip_positions: dict[str, np.ndarray]
    legs: dict[str, LegKinematics]
    total_mass: float
    body_mass: float
    effort_limits: np.ndarray
    velocity_limits: np.ndarray
    position_lower: np.ndarray
    position_upper: np.ndarray

    @property
    def name(self) -> str:
        return self.params.name

    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    def leg_slice(self, leg: str) -> slice:
        """The three entries of ``leg`` in an 18-vector of joint values."""
        i = self.leg_index(leg)
        return slice(3 * i, 3 * i + 3)

    def leg_index(self, leg: str) -> int:
        try:
            return self.leg_names.index(leg)
        except ValueError:
            raise ValueError(
                f"{leg!r} is not a leg of {self.name} (legs: {', '.join(self.leg_names)})"
            ) from None

    def tripod(self, group: str) -> tuple[str, ...]:
        return self.params.tripods[group]

    # Stances -----------------------------------------------------------------------
    def standing_feet_lcs(self, body_height: float | None = None) -> dict[str, np.ndarray]:
        """Foot centres in each LCS for the nominal footprint at ``body_height``."""
        h = self.params.standing.body_height if body_height is None else body_height
        feet = {}
        for leg in self.leg_names:
            xy = self.params.standing.footprint[leg]
            hip = self.hip_positions[leg]
            feet[leg] = np.array(
                [xy[0] - hip[0], xy[1] - hip[1], self.params.foot_radius - h - hip[2]]
            )
        return feet

    def feet_to_joints(self, feet_lcs: dict[str, np.ndarray]) -> np.ndarray:
        """18 joint angles putting each foot at its LCS point (raises WorkspaceError)."""
        q = np.zeros(self.num_joints)
        for leg in self.leg_names:
            q[self.leg_slice(leg)] = self.legs[leg].inverse(feet_lcs[leg])
        return q

    def joints_to_feet(self, q: np.ndarray) -> dict[str, np.ndarray]:
        return {leg: self.legs[leg].forward(q[self.leg_slice(leg)]) for leg in self.leg_names}

    def feet_bcs(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """Foot centres in the BCS for joint angles q."""
        return {
            leg: self.hip_positions[leg] + self.legs[leg].forward(q[self.leg_slice(leg)])
            for leg in self.leg_names
        }

    def standing_joint_positions(self) -> np.ndarray:
        return self.feet_to_joints(self.standing_feet_lcs())

    @staticmethod
    def load(robot: str = DEFAULT_ROBOT) -> RobotDescription:
        """Reads the robot at ``robot`` (a package:// URL or a directory)."""
        params = load_robot_parameters(resolve_robot_directory(robot))
        plant = MultibodyPlant(0.0)
        instance = add_robot_to_plant(plant, params)
        plant.Finalize()
        return RobotDescription.from_plant(params, plant, instance)

    @staticmethod
    def from_plant(
        params: RobotParameters, plant: MultibodyPlant, instance: ModelInstanceIndex
    ) -> RobotDescription:
        context = plant.CreateDefaultContext()
        body = plant.GetBodyByName("body", instance)
        joint_names = leg_joint_names(params.leg_names)
        joints = [plant.GetJointByName(n, instance) for n in joint_names]
        for joint in joints:
            if joint.num_velocities() != 1:
                raise ValueError(f"joint {joint.name()} must be revolute")

        def pose_in_body(frame):
            return frame.CalcPose(context, body.body_frame())

        hips, legs = {}, {}
        for leg in params.leg_names:
            hip, thigh, shank = (plant.GetJointByName(f"{leg}_{k}", instance) for k in JOINT_KINDS)
            X_B_hip = pose_in_body(hip.frame_on_child())
            X_B_thigh = pose_in_body(thigh.frame_on_child())
            X_B_knee = pose_in_body(shank.frame_on_child())
            X_B_foot = pose_in_body(plant.GetFrameByName(f"{leg}_foot", instance))
            for joint, axis in ((hip, [1, 0, 0]), (thigh, [0, 1, 0]), (shank, [0, 1, 0])):
                axis_B = pose_in_body(joint.frame_on_child()).rotation() @ joint.revolute_axis()
                if not np.allclose(axis_B, axis, atol=1e-9):
                    raise ValueError(
                        f"joint {joint.name()}: axis {axis_B} in the BCS, expected {axis}"
                    )
            hip_p = X_B_hip.translation()
            offset = X_B_thigh.translation() - hip_p
            thigh_vec = X_B_knee.translation() - X_B_thigh.translation()
            shank_vec = X_B_foot.translation() - X_B_knee.translation()
            if not (
                abs(offset[0]) < 1e-9
                and abs(offset[2]) < 1e-9
                and np.allclose(thigh_vec[:2], 0, atol=1e-9)
                and np.allclose(shank_vec[:2], 0, atol=1e-9)
            ):
                raise ValueError(
                    f"leg {leg}: the model is not a hip-thigh-shank leg hanging down at "
                    "zero angles, which the closed-form kinematics assumes"
                )
            lower = np.array([j.position_lower_limits()[0] for j in (hip, thigh, shank)])
            upper = np.array([j.position_upper_limits()[0] for j in (hip, thigh, shank)])
            hips[leg] = hip_p.copy()
            legs[leg] = LegKinematics(
                name=leg,
                lateral_offset=float(offset[1]),
                thigh_length=float(-thigh_vec[2]),
                shank_length=float(-shank_vec[2]),
                lower=lower,
                upper=upper,
            )

        effort = np.zeros(len(joints))
        for i, joint in enumerate(joints):
            actuators = [
                plant.get_joint_actuator(a)
                for a in plant.GetJointActuatorIndices(instance)
                if plant.get_joint_actuator(a).joint().index() == joint.index()
            ]
            if not actuators:
                raise ValueError(f"joint {joint.name()} has no actuator in the model")
            effort[i] = actuators[0].effort_limit()
        total_mass = sum(plant.get_body(b).default_mass() for b in plant.GetBodyIndices(instance))
        return RobotDescription(
            params=params,
            leg_names=params.leg_names,
            joint_names=tuple(joint_names),
            hip_positions=hips,
            legs=legs,
            total_mass=float(total_mass),
            body_mass=float(body.default_mass()),
            effort_limits=effort,
            velocity_limits=np.array([j.velocity_upper_limits()[0] for j in joints]),
            position_lower=np.array([j.position_lower_limits()[0] for j in joints]),
            position_upper=np.array([j.position_upper_limits()[0] for j in joints]),
        )
