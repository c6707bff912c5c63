"""Run metrics: what a person checks after a run, as JSON-ready dicts (keys documented in
the README's "Metrics").

* :mod:`.ground_truth`: the simulated run's figures from the sim-only ground truth
  (falls, tracking, slip, energy) and the loggers they come from.
* :mod:`.walk`: a walk's phases, safety modes, WBC solves, gait events and estimator
  errors, from the controller's logs.
* :mod:`.link`: what smartgait-bridge saw of the robot link.
* :mod:`.terrain` and :mod:`.disturbance`: a trench crossing, a dragged foot's return.
"""

from smartgait.metrics.ground_truth import (
    CONTACT_FORCE,
    FALL_HEIGHT_FRACTION,
    FALL_TILT,
    RunLoggers,
    RunRecord,
    body_trajectory,
    compute_metrics,
    write_metrics,
)
from smartgait.metrics.link import link_metrics

__all__ = [
    "CONTACT_FORCE",
    "FALL_HEIGHT_FRACTION",
    "FALL_TILT",
    "RunLoggers",
    "RunRecord",
    "body_trajectory",
    "compute_metrics",
    "link_metrics",
    "write_metrics",
]
