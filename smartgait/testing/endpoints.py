"""Loopback endpoints for running the controller and smartgait-bridge side by side."""

from __future__ import annotations

import random
import socket

PORT_RANGE = (20000, 30999)
"""Below Linux's ephemeral range (32768-60999), so a port picked here is not taken, between
the pick and the bind, by some socket's outgoing connection."""


def loopback_endpoints() -> dict[str, str]:
    """Free loopback endpoints for the three streams, as HardwareConfig fields."""
    ports: list[int] = []
    while len(ports) < 3:
        port = random.randint(*PORT_RANGE)
        with socket.socket() as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
        if port not in ports:
            ports.append(port)
    names = ("state_endpoint", "command_endpoint", "remote_command_endpoint")
    return {name: f"tcp://127.0.0.1:{port}" for name, port in zip(names, ports, strict=True)}


def loopback_hardware_text(extra: str = "") -> str:
    """A ``hardware:`` scenario overlay with free loopback endpoints (and ``extra``
    fields, e.g. ``"connect_timeout: 0.3"``)."""
    fields = [f"{name}: '{endpoint}'" for name, endpoint in loopback_endpoints().items()]
    if extra:
        fields.append(extra)
    return "hardware: {" + ", ".join(fields) + "}"
