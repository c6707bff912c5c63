"""The desired body trajectory: the velocity command integrated at the walking height (the
nominal one, lowered beside known forbidden ground)."""

from __future__ import annotations

import math

import numpy as np

from smartgait.gait.crossing_height import CrossingHeight
from smartgait.geometry import finite_or_zero, heading_to_world
from smartgait.messages import BODY_STATE_SIZE, BodyState
from smartgait.timing import TimedLeafSystem

BODY_REFERENCE_SIZE = 12
"""[position (3), roll pitch yaw (3), linear velocity (3), angular velocity (3)], WCS."""
MAX_YAW_ERROR = 0.2  # the yaw target stays within this of the estimate [rad]


class BodyTrajectoryPlanner(TimedLeafSystem):
    """Desired body pose and twist from the velocity command (in the heading frame).

    The horizontal position and yaw targets integrate the command; they are kept within
    ``max_position_error`` (and 0.2 rad) of the estimate, so a push or a stumble does not
    wind the target up into a lunge. Height is ``body_height``, or with ``crossing`` the
    CrossingHeight at the target's position (lowered beside known forbidden ground, so
    the legs stride across it), the target moving at most MAX_HEIGHT_RATE from
    ``body_height`` at the anchor (crossing_height.MAX_HEIGHT_RATE), with its vertical
    velocity; roll and pitch are zero. Held in discrete state; the first update anchors
    it at the estimate, and so does every update in which the optional ``reset``
    counter (the estimator's ``resets``) has gone up. ``body_height`` is the height
    target alone (for the scheduler's foothold rule).

    ::

                            +-----------------------+
        command (3) ------->|                       |
        body_state (13) --->| BodyTrajectoryPlanner |--> body_reference (12)
        reset (1) --------->|                       |--> body_height (1)
                            +-----------------------+
    """

    def __init__(
        self,
        body_height: float,
        max_position_error: float,
        period: float,
        crossing: CrossingHeight | None = None,
    ):
        super().__init__()
        self.set_name("body_planner")
        self._height = body_height
        self._crossing = crossing if crossing else None
        if self._crossing and self._crossing.nominal != body_height:
            raise ValueError(
                f"body_height = {body_height} m: the crossing height's nominal height is "
                f"{self._crossing.nominal} m (the robot's poses.standing.body_height)"
            )
        self._max_error = max_position_error
        self._dt = period
        self._command = self.DeclareVectorInputPort("command", 3)
        self._body = self.DeclareVectorInputPort("body_state", BODY_STATE_SIZE)
        self._reference = self.DeclareDiscreteState(BODY_REFERENCE_SIZE)
        self._reset = self.DeclareVectorInputPort("reset", 1)
        # [anchored (1/0), the reset count it anchored at]
        self._anchored = self.DeclareDiscreteState(2)
        self.DeclareStateOutputPort("body_reference", self._reference)
        # The height target alone, for the scheduler's foothold rule (CrossingHeight).
        self.DeclareVectorOutputPort(
            "body_height",
            1,
            lambda context, output: output.SetAtIndex(
                0, context.get_discrete_state(self._reference).GetAtIndex(2)
            ),
            prerequisites_of_calc={self.discrete_state_ticket(self._reference)},
        )
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    def _update(self, context, discrete_state) -> None:
        body = BodyState.from_vector(self._body.Eval(context))
        reference = context.get_discrete_state(self._reference).get_value().copy()
        anchored, resets = context.get_discrete_state(self._anchored).get_value()
        reset = self._reset.Eval(context)[0] if self._reset.HasValue(context) else 0.0
        if anchored < 0.5 or reset > resets:
            reference[:2] = body.position[:2]
            reference[2] = self._height
            reference[5] = body.yaw
            discrete_state.set_value(self._anchored, [1.0, reset])
        command = finite_or_zero(self._command.Eval(context))
        yaw = float(reference[5])
        vx, vy = heading_to_world(yaw, float(command[0]), float(command[1]))
        x = float(reference[0]) + vx * self._dt
        y = float(reference[1]) + vy * self._dt
        ex, ey = x - float(body.position[0]), y - float(body.position[1])
        norm = math.hypot(ex, ey)
        if norm > self._max_error:  # keep the target within reach of the estimate
            scale = self._max_error / norm
            x, y = float(body.position[0]) + ex * scale, float(body.position[1]) + ey * scale
        body_yaw = body.yaw
        yaw_next = yaw + float(command[2]) * self._dt
        yaw_error = math.atan2(math.sin(yaw_next - body_yaw), math.cos(yaw_next - body_yaw))
        yaw_next = body_yaw + min(max(yaw_error, -MAX_YAW_ERROR), MAX_YAW_ERROR)
        height, vz = self._height, 0.0
        if self._crossing:
            previous = float(reference[2])
            height = self._crossing.planned(x, y, previous, self._dt)
            vz = (height - previous) / self._dt
        reference = np.array(
            [x, y, height, 0.0, 0.0, yaw_next, vx, vy, vz, 0.0, 0.0, float(command[2])]
        )
        discrete_state.set_value(self._reference, reference)
