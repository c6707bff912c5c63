"""Generates a hexapod's SDFormat model from its parameter file.

Usage::

    python -m smartgait.robot.model_generator models/littlestrong          # write
    python -m smartgait.robot.model_generator models/littlestrong --check  # compare

Each leg is a serial chain body -> hip link (abduction about the BCS x axis) -> thigh
(pitch about y) -> shank (pitch about y), with a ``<LEG>_foot`` frame at the centre of the
foot sphere. All link frames are parallel to the BCS at zero joint angles, so with every
joint at zero the leg hangs straight down. Actuators carry Drake's ``drake:gear_ratio`` and
``drake:rotor_inertia``; the effort limit in ``<limit>`` is what makes Drake create them.
The generated file is committed; a test checks it equals what this script writes.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from xml.sax.saxutils import escape

import numpy as np

from smartgait.robot.parameters import LinkParameters, RobotParameters, load_robot_parameters

FOOT_COLOR = [0.1, 0.1, 0.1, 1.0]


def _f(x: float) -> str:
    """Formats a number compactly and reproducibly."""
    return f"{float(x):.9g}"


def _vec(values) -> str:
    return " ".join(_f(v) for v in values)


def _cylinder_inertia(mass: float, radius: float, length: float, axis: int) -> np.ndarray:
    """Principal moments of a solid cylinder about its centre, axis 0/1/2 = x/y/z."""
    axial = 0.5 * mass * radius**2
    transverse = mass * (3 * radius**2 + length**2) / 12.0
    moments = np.full(3, transverse)
    moments[axis] = axial
    return moments


def _inertial(mass: float, com, moments) -> str:
    return (
        "      <inertial>\n"
        f"        <pose>{_vec(com)} 0 0 0</pose>\n"
        f"        <mass>{_f(mass)}</mass>\n"
        "        <inertia>\n"
        f"          <ixx>{_f(moments[0])}</ixx><iyy>{_f(moments[1])}</iyy>"
        f"<izz>{_f(moments[2])}</izz>\n"
        "          <ixy>0</ixy><ixz>0</ixz><iyz>0</iyz>\n"
        "        </inertia>\n"
        "      </inertial>\n"
    )


def _material(color) -> str:
    return f"<material><diffuse>{_vec(color)}</diffuse></material>"


def _cylinder_visual(name: str, center, rpy, radius: float, length: float, color) -> str:
    return (
        f'      <visual name="{name}">\n'
        f"        <pose>{_vec(center)} {_vec(rpy)}</pose>\n"
        f"        <geometry><cylinder><radius>{_f(radius)}</radius>"
        f"<length>{_f(length)}</length></cylinder></geometry>\n"
        f"        {_material(color)}\n"
        "      </visual>\n"
    )


def _proximity(friction: float) -> str:
    return (
        "        <drake:proximity_properties>\n"
        f"          <drake:mu_dynamic>{_f(friction)}</drake:mu_dynamic>\n"
        f"          <drake:mu_static>{_f(friction)}</drake:mu_static>\n"
        "        </drake:proximity_properties>\n"
    )


def _joint(name: str, parent: str, child: str, axis, limits, p: RobotParameters) -> str:
    lower, upper = limits
    return (
        f'    <joint name="{name}" type="revolute">\n'
        f"      <parent>{parent}</parent>\n"
        f"      <child>{child}</child>\n"
        "      <axis>\n"
        f"        <xyz>{_vec(axis)}</xyz>\n"
        f"        <limit><lower>{_f(lower)}</lower><upper>{_f(upper)}</upper>"
        f"<effort>{_f(p.peak_torque)}</effort><velocity>{_f(p.max_speed)}</velocity></limit>\n"
        f"        <dynamics><damping>{_f(p.joint_damping)}</damping></dynamics>\n"
        "      </axis>\n"
        f"      <drake:rotor_inertia>{_f(p.rotor_inertia)}</drake:rotor_inertia>\n"
        f"      <drake:gear_ratio>{_f(p.gear_ratio)}</drake:gear_ratio>\n"
        "    </joint>\n"
    )


def _rod_link(name: str, parent: str, offset, link: LinkParameters, color, extra: str = "") -> str:
    """A link hanging down its own -z axis from its joint at the link origin."""
    moments = _cylinder_inertia(link.mass, link.radius, link.length, axis=2)
    half = -0.5 * link.length
    return (
        f'    <link name="{name}">\n'
        f'      <pose relative_to="{parent}">{_vec(offset)} 0 0 0</pose>\n'
        + _inertial(link.mass, [0, 0, half], moments)
        + _cylinder_visual("rod", [0, 0, half], [0, 0, 0], link.radius, link.length, color)
        + _cylinder_visual(
            "motor",
            [0, 0, 0],
            [np.pi / 2, 0, 0],
            link.radius * 1.3,
            link.radius * 2.2,
            [0.2, 0.2, 0.2, 1.0],
        )
        + extra
        + "    </link>\n"
    )


def _leg(leg: str, p: RobotParameters) -> str:
    side = p.side(leg)
    color = p.tripod_colors.get(p.tripod_of(leg), [0.6, 0.6, 0.6, 1.0])
    hip = p.hip_link
    hip_moments = _cylinder_inertia(hip.mass, hip.radius, hip.length, axis=1)
    hip_link = (
        f'    <link name="{leg}_hip_link">\n'
        f'      <pose relative_to="body">{_vec(p.hips[leg])} 0 0 0</pose>\n'
        + _inertial(hip.mass, [0, side * hip.length / 2, 0], hip_moments)
        + _cylinder_visual(
            "motor",
            [0, 0, 0],
            [0, np.pi / 2, 0],
            hip.radius,
            hip.radius * 2.0,
            [0.2, 0.2, 0.2, 1.0],
        )
        + _cylinder_visual(
            "link",
            [0, side * hip.length / 2, 0],
            [np.pi / 2, 0, 0],
            hip.radius * 0.7,
            hip.length,
            color,
        )
        + "    </link>\n"
    )
    foot_z = -p.shank.length
    foot = (
        f'      <visual name="foot">\n'
        f"        <pose>0 0 {_f(foot_z)} 0 0 0</pose>\n"
        f"        <geometry><sphere><radius>{_f(p.foot_radius)}</radius></sphere></geometry>\n"
        f"        {_material(FOOT_COLOR)}\n"
        "      </visual>\n"
        f'      <collision name="foot">\n'
        f"        <pose>0 0 {_f(foot_z)} 0 0 0</pose>\n"
        f"        <geometry><sphere><radius>{_f(p.foot_radius)}</radius></sphere></geometry>\n"
        + _proximity(p.friction)
        + "      </collision>\n"
    )
    lo = p.joint_limits
    return (
        f"    <!-- {escape(leg)} leg, tripod {escape(p.tripod_of(leg))} -->\n"
        + hip_link
        + _joint(f"{leg}_hip", "body", f"{leg}_hip_link", [1, 0, 0], lo["hip"], p)
        + _rod_link(
            f"{leg}_thigh_link", f"{leg}_hip_link", [0, side * hip.length, 0], p.thigh, color
        )
        + _joint(f"{leg}_thigh", f"{leg}_hip_link", f"{leg}_thigh_link", [0, 1, 0], lo["thigh"], p)
        + _rod_link(
            f"{leg}_shank_link",
            f"{leg}_thigh_link",
            [0, 0, -p.thigh.length],
            p.shank,
            color,
            extra=foot,
        )
        + _joint(
            f"{leg}_shank", f"{leg}_thigh_link", f"{leg}_shank_link", [0, 1, 0], lo["shank"], p
        )
        + f'    <frame name="{leg}_foot" attached_to="{leg}_shank_link">\n'
        f'      <pose relative_to="{leg}_shank_link">0 0 {_f(foot_z)} 0 0 0</pose>\n'
        "    </frame>\n"
    )


def generate_sdf(p: RobotParameters) -> str:
    """Returns the SDFormat text of the robot described by ``p``."""
    size = p.body_size
    box_moments = (
        p.body_mass
        / 12.0
        * np.array(
            [size[1] ** 2 + size[2] ** 2, size[0] ** 2 + size[2] ** 2, size[0] ** 2 + size[1] ** 2]
        )
    )
    body = (
        '    <link name="body">\n'
        + _inertial(p.body_mass, [0, 0, 0], box_moments)
        + '      <visual name="body">\n'
        f"        <geometry><box><size>{_vec(size)}</size></box></geometry>\n"
        f"        {_material(p.body_color)}\n"
        "      </visual>\n"
        # A marker on the front face so heading reads at a glance in Meshcat.
        '      <visual name="front_marker">\n'
        f"        <pose>{_f(size[0] / 2)} 0 {_f(size[2] / 4)} 0 0 0</pose>\n"
        "        <geometry><sphere><radius>0.02</radius></sphere></geometry>\n"
        "        <material><diffuse>0.95 0.85 0.1 1</diffuse></material>\n"
        "      </visual>\n"
        '      <collision name="body">\n'
        f"        <geometry><box><size>{_vec(size)}</size></box></geometry>\n"
        + _proximity(p.friction)
        + "      </collision>\n"
        "    </link>\n"
        '    <frame name="imu" attached_to="body"><pose relative_to="body">0 0 0 0 0 0</pose>'
        "</frame>\n"
    )
    legs = "".join(_leg(leg, p) for leg in p.leg_names)
    return (
        '<?xml version="1.0"?>\n'
        f"<!-- Generated by smartgait.robot.model_generator from {PARAMETER_NOTE}.\n"
        "     Do not edit by hand: edit the parameter file and regenerate. -->\n"
        '<sdf version="1.9" xmlns:drake="http://drake.mit.edu">\n'
        f'  <model name="{escape(p.name)}">\n' + body + legs + "  </model>\n"
        "</sdf>\n"
    )


PARAMETER_NOTE = "robot.yaml"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model_directory", type=Path, help="e.g. models/littlestrong")
    parser.add_argument(
        "--check",
        action="store_true",
        help="exit 1 if the committed model differs from what the parameters give",
    )
    args = parser.parse_args(argv)
    params = load_robot_parameters(args.model_directory)
    text = generate_sdf(params)
    if args.check:
        current = params.model_path.read_text() if params.model_path.exists() else ""
        if current != text:
            print(f"{params.model_path} is stale: regenerate it", file=sys.stderr)
            return 1
        print(f"{params.model_path} matches {args.model_directory / 'robot.yaml'}")
        return 0
    params.model_path.write_text(text)
    print(f"wrote {params.model_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
