"""Runs: one way to assemble a diagram (a station, a controller, loggers) and to run it,
in simulation or on the robot. Every job uses it: walking, standing, smartgait-bridge
and the benchmarks.

* :mod:`.assembly`: build_run_diagram and the pieces it adds to a builder.
* :mod:`.execution`: the simulator, a run on either clock, the logs read out.
* :mod:`.walk`, :mod:`.stand`: the walking and standing jobs (their metrics come from
  :mod:`smartgait.metrics`).
* :mod:`.cosimulation`: a walk co-simulated, the robot in a child process and the
  controller in this one, in parallel and in lockstep; :mod:`.lockstep`, its transport.
* :mod:`.bridge`: smartgait-bridge, the simulated robot behind the link.
* :mod:`.cli`: the command-line plumbing of the diagram scripts.
"""

from smartgait.runs.stand import StandRun, run_stand, run_stand_on_hardware
from smartgait.runs.walk import HardwareWalkRun, WalkRun, run_walk, run_walk_on_hardware

__all__ = [
    "HardwareWalkRun",
    "StandRun",
    "WalkRun",
    "run_stand",
    "run_stand_on_hardware",
    "run_walk",
    "run_walk_on_hardware",
]
