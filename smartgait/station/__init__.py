"""Stations: the robot behind a fixed set of ports (simulated here; hardware later)."""

from smartgait.station.ports import StationPorts
from smartgait.station.sim_station import MakeStation

__all__ = ["MakeStation", "StationPorts"]
