"""Stations: the robot behind a fixed set of ports, simulated (MakeStation) or the real
robot over the link (MakeStation(..., hardware=True)), with the same port names."""

from smartgait.messages import StationPorts
from smartgait.station.sim_station import MakeStation

__all__ = ["MakeStation", "StationPorts"]
