"""The stand-up motion: a timed sequence of joint or foot targets with support loads.

Two plans, picked from the joint angles measured at start-up:

* **full** (the robot is lying: its feet are not below the body): bring the feet, in joint
  space, to the ground spread wide around the belly; push the body up to an intermediate
  height with the feet fixed on the ground; step each tripod in turn to the nominal
  footprint; rise to the nominal height.
* **direct** (the legs already point down: standing, or hanging in the air): go straight
  to the nominal stance in joint space, then, unless it started there, step each tripod
  onto the footprint (the feet landed while the legs were moving).

Feet are never dragged: every change of a foot's ground position is a step with the leg
unloaded. Each segment also says how much of the robot's weight the feet carry (0 while
the belly rests on the ground) and how it is shared (a stepping leg is unloaded before it
lifts and loaded again after it lands); the controller turns that into feed-forward.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from smartgait.robot.description import RobotDescription
from smartgait.robot.poses import spread_feet_lcs

SETTLED_TOLERANCE = 0.05
"""A start this close to the stance in every joint [rad] needs no settling steps."""

UNLOAD_FRACTION = 0.2
"""Share of a step segment spent unloading the leg before lift-off (and loading after)."""


def smoothstep(s: float) -> tuple[float, float]:
    """Quintic 0->1 blend with zero speed and acceleration at the ends, and its slope."""
    s = min(max(s, 0.0), 1.0)
    return s**3 * (10 - 15 * s + 6 * s * s), 30 * s * s * (1 - s) ** 2


@dataclasses.dataclass(frozen=True)
class Segment:
    """One timed piece of the plan.

    Joint-space segments set ``q_start``/``q_end``; foot-space segments set
    ``feet_start``/``feet_end`` (LCS) and list the ``stepping`` legs.
    """

    name: str
    duration: float
    load: tuple[float, float]  # share of the weight on the feet at start and end
    q_start: np.ndarray | None = None
    q_end: np.ndarray | None = None
    feet_start: dict[str, np.ndarray] | None = None
    feet_end: dict[str, np.ndarray] | None = None
    stepping: tuple[str, ...] = ()
    step_height: float = 0.0


@dataclasses.dataclass(frozen=True)
class Reference:
    """What the plan asks for at one instant."""

    q: np.ndarray  # 18 joint angles
    qdot: np.ndarray  # 18 joint speeds
    load: float  # share of the robot's weight on the feet
    support_weights: dict[str, float]  # leg -> 0 (unloaded) .. 1 (fully supporting)
    segment: int  # index of the current segment; len(segments) when holding
    progress: float  # 0..1 within the segment


def planned_standup_duration(robot: RobotDescription, pose_kind: str) -> float:
    """Seconds the stand-up takes from a named start pose (``lying``, ``hanging``,
    ``standing``) before the robot holds its stance."""
    from smartgait.robot.poses import named_pose

    return StandUpPlan(robot, named_pose(robot, pose_kind).joint_positions).duration


class StandUpPlan:
    """A stand-up plan for ``robot`` starting from the joint angles ``q_start``."""

    def __init__(self, robot: RobotDescription, q_start: np.ndarray):
        self.robot = robot
        p = robot.params
        self.q_stand = robot.standing_joint_positions()
        feet_now = robot.joints_to_feet(np.asarray(q_start, float))
        h_nominal = p.standing.body_height
        legs_down = all(
            feet_now[leg][2] < -0.5 * (h_nominal - p.foot_radius) for leg in robot.leg_names
        )
        s = p.standup
        if legs_down:
            self.kind = "direct"
            self.segments = [
                Segment(
                    "to_stance",
                    s.direct_time,
                    (1.0, 1.0),
                    q_start=np.asarray(q_start, float),
                    q_end=self.q_stand,
                )
            ]
            if np.max(np.abs(q_start - self.q_stand)) > SETTLED_TOLERANCE:
                # The feet touched down while the legs were still moving, so they stand
                # off the footprint and the legs fight each other through the ground:
                # step each tripod onto the footprint to let go of that stress.
                stand = robot.standing_feet_lcs()
                self.segments += self._tripod_steps(stand, stand)
        else:
            self.kind = "full"
            self.segments = self._full_plan(np.asarray(q_start, float))
        self.duration = sum(seg.duration for seg in self.segments)

    def __deepcopy__(self, memo) -> StandUpPlan:
        # A plan never changes once built: contexts may share it (Drake copies abstract
        # state every update).
        return self

    def _full_plan(self, q_start: np.ndarray) -> list[Segment]:
        robot, p = self.robot, self.robot.params
        s = p.standup
        spread = p.lying.lateral_spread
        crouch = spread_feet_lcs(robot, p.lying.body_height, spread)
        wide_mid = spread_feet_lcs(robot, s.intermediate_height, spread)
        narrow_mid = robot.standing_feet_lcs(s.intermediate_height)
        stand = robot.standing_feet_lcs()
        segments = [
            Segment(
                "crouch",
                s.crouch_time,
                (0.0, 0.0),
                q_start=q_start,
                q_end=robot.feet_to_joints(crouch),
            ),
            Segment("rise_wide", s.rise_time, (0.0, 1.0), feet_start=crouch, feet_end=wide_mid),
        ]
        segments += self._tripod_steps(wide_mid, narrow_mid)
        segments.append(
            Segment("rise", s.rise_time, (1.0, 1.0), feet_start=narrow_mid, feet_end=stand)
        )
        # Fail now, not mid-motion, if a robot's numbers put a target out of reach.
        for seg in segments[1:]:
            for u in np.linspace(0.0, 1.0, 11):
                self._foot_segment(seg, u * seg.duration)
        return segments

    def _tripod_steps(self, feet_from: dict, feet_to: dict) -> list[Segment]:
        """One step per tripod group, in turn, moving its feet from feet_from to feet_to."""
        s = self.robot.params.standup
        segments, feet = [], dict(feet_from)
        for group, legs in self.robot.params.tripods.items():
            target = {leg: (feet_to[leg] if leg in legs else feet[leg]) for leg in feet}
            segments.append(
                Segment(
                    f"step_{group}",
                    s.step_time,
                    (1.0, 1.0),
                    feet_start=feet,
                    feet_end=target,
                    stepping=tuple(legs),
                    step_height=s.step_height,
                )
            )
            feet = target
        return segments

    def _foot_segment(self, seg: Segment, tau: float):
        robot = self.robot
        s = tau / seg.duration
        blend, slope = smoothstep(s)
        q = np.zeros(robot.num_joints)
        qdot = np.zeros(robot.num_joints)
        weights = {}
        for leg in robot.leg_names:
            p0, p1 = seg.feet_start[leg], seg.feet_end[leg]
            if leg in seg.stepping:
                u = (s - UNLOAD_FRACTION) / (1 - 2 * UNLOAD_FRACTION)
                b, db = smoothstep(u)
                inside = 0.0 < u < 1.0
                du = 1.0 / ((1 - 2 * UNLOAD_FRACTION) * seg.duration) if inside else 0.0
                arc = 0.5 * (1 - np.cos(2 * np.pi * min(max(u, 0.0), 1.0)))
                darc = np.pi * np.sin(2 * np.pi * u) if inside else 0.0
                pos = p0 + (p1 - p0) * b + np.array([0, 0, seg.step_height * arc])
                vel = ((p1 - p0) * db + np.array([0, 0, seg.step_height * darc])) * du
                if s < UNLOAD_FRACTION:
                    weights[leg] = 1.0 - smoothstep(s / UNLOAD_FRACTION)[0]
                elif s > 1 - UNLOAD_FRACTION:
                    weights[leg] = smoothstep((s - 1 + UNLOAD_FRACTION) / UNLOAD_FRACTION)[0]
                else:
                    weights[leg] = 0.0
            else:
                pos = p0 + (p1 - p0) * blend
                vel = (p1 - p0) * slope / seg.duration
                weights[leg] = 1.0
            kin = robot.legs[leg]
            q_leg = kin.inverse(pos)
            q[robot.leg_slice(leg)] = q_leg
            qdot[robot.leg_slice(leg)] = np.linalg.solve(kin.jacobian(q_leg), vel)
        return q, qdot, weights

    def reference(self, t: float) -> Reference:
        """The plan at ``t`` seconds after start-up (held at the end once done)."""
        t = max(t, 0.0)
        begin = 0.0
        for index, seg in enumerate(self.segments):
            if t < begin + seg.duration:
                tau = t - begin
                s = tau / seg.duration
                blend, slope = smoothstep(s)
                load = seg.load[0] + (seg.load[1] - seg.load[0]) * blend
                if seg.q_start is not None:
                    q = seg.q_start + (seg.q_end - seg.q_start) * blend
                    qdot = (seg.q_end - seg.q_start) * slope / seg.duration
                    weights = {leg: 1.0 for leg in self.robot.leg_names}
                else:
                    q, qdot, weights = self._foot_segment(seg, tau)
                return Reference(q, qdot, load, weights, index, s)
            begin += seg.duration
        return Reference(
            self.q_stand,
            np.zeros_like(self.q_stand),
            1.0,
            {leg: 1.0 for leg in self.robot.leg_names},
            len(self.segments),
            1.0,
        )
