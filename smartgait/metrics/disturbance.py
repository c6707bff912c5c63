"""Ground-truth figures of a recovery from a disturbance: where a dragged foot ended up,
and which legs stepped after the disturbance began."""

from __future__ import annotations

import numpy as np

from smartgait.control.static_support import make_control_plant
from smartgait.geometry import world_to_heading
from smartgait.messages import BodyState
from smartgait.metrics.ground_truth import RunRecord
from smartgait.metrics.terrain import feet_positions
from smartgait.robot.description import RobotDescription
from smartgait.scenario import FootDrag


def dragged_foot_metrics(
    robot: RobotDescription, drag: FootDrag, record: RunRecord, gait_events: dict
) -> dict:
    """``foot_return_error_m``: how far the dragged foot ended from its nominal place
    under the body (the heading frame, horizontal) [m]; ``legs_lifted``: each leg that
    lifted at or after the drag began, with its first lift [s] (``gait_events``: the walk
    metrics' ``gait_events``)."""
    i = robot.leg_index(drag.leg)
    last = record.state[-1:]
    foot = feet_positions(make_control_plant(robot), robot, last)[0, i]
    body = BodyState.from_plant_state(last[0])
    local = np.array(world_to_heading(body.yaw, *(foot[:2] - body.position[:2])))
    nominal = np.asarray(robot.params.standing.footprint[drag.leg], float)
    lifted = {}
    for leg, events in gait_events.items():
        after = [t for t in events["lift_off_s"] if t >= drag.start]
        if after:
            lifted[leg] = after[0]
    return {"foot_return_error_m": float(np.linalg.norm(local - nominal)), "legs_lifted": lifted}
