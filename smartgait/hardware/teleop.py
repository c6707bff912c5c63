"""smartgait-teleop: drive the robot from a terminal keyboard.

    smartgait-teleop --endpoint tcp://ROBOT:5603 \
        --key keys/teleop.key_secret --controller-key keys/controller.key

With ``--key`` (this teleop's secret certificate, whose public half is in the
controller's ``hardware.keys.teleops``) and ``--controller-key`` (the controller's public
certificate) the messages go over CurveZMQ; without them in the clear, which a
controller with keys refuses.

Keys: w/s forward/back, a/d left/right, q/e turn left/right, space stop, x quit. Each key
press steps the command by the step sizes; the command goes out 20 times a second as a
``velocity_command`` message (docs/hardware_protocol.md) to the controller's
RemoteCommandReceiver (``command: !Remote {}``). When this program stops, the messages
stop, and the controller brings the robot to a stop after ``remote_command_timeout``.
"""

from __future__ import annotations

import argparse
import select
import sys
import termios
import time
import tty

import numpy as np
import zmq

from smartgait.hardware.protocol import VelocityCommand, encode_velocity_command
from smartgait.hardware.security import connect_securely, load_certificate
from smartgait.scenario import HardwareConfig, ScenarioError

SEND_RATE = 20.0
"""Messages per second: well inside the default 0.5 s staleness limit."""
KEYS = {
    "w": np.array([1.0, 0.0, 0.0]),
    "s": np.array([-1.0, 0.0, 0.0]),
    "a": np.array([0.0, 1.0, 0.0]),
    "d": np.array([0.0, -1.0, 0.0]),
    "q": np.array([0.0, 0.0, 1.0]),
    "e": np.array([0.0, 0.0, -1.0]),
}


def apply_key(velocity: np.ndarray, key: str, steps: np.ndarray, limits: np.ndarray):
    """The command after ``key``; (velocity, quit)."""
    if key == " ":
        return np.zeros(3), False
    if key in ("x", "\x03"):  # x or ctrl-c
        return np.zeros(3), True
    if key in KEYS:
        return np.clip(velocity + KEYS[key] * steps, -limits, limits), False
    return velocity, False


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--endpoint", default=HardwareConfig().remote_command_endpoint)
    parser.add_argument(
        "--step", type=float, nargs=3, default=[0.05, 0.05, 0.1], help="per key press"
    )
    parser.add_argument(
        "--limit", type=float, nargs=3, default=[0.6, 0.3, 0.6], help="|vx| |vy| |wz| at most"
    )
    parser.add_argument("--key", help="this teleop's secret certificate (smartgait-keys)")
    parser.add_argument("--controller-key", help="the controller's public certificate")
    args = parser.parse_args(argv)
    if bool(args.key) != bool(args.controller_key):
        print("error: --key and --controller-key go together", file=sys.stderr)
        return 2
    steps, limits = np.asarray(args.step), np.asarray(args.limit)
    if not sys.stdin.isatty():
        print("error: smartgait-teleop needs a terminal for its keys", file=sys.stderr)
        return 2
    keys = None
    if args.key:
        try:
            keys = (
                load_certificate(args.key, "--key"),
                load_certificate(args.controller_key, "--controller-key"),
            )
            keys[0].require_secret("smartgait-teleop")
        except ScenarioError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
    context = zmq.Context()
    sock = context.socket(zmq.PUB)
    sock.setsockopt(zmq.LINGER, 0)
    if keys:
        connect_securely(sock, *keys, "smartgait-teleop")
    sock.connect(args.endpoint)
    velocity, seq = np.zeros(3), 0
    saved = termios.tcgetattr(sys.stdin)
    print(f"teleop to {args.endpoint}: w/s a/d q/e, space stops, x quits\r")
    try:
        tty.setcbreak(sys.stdin.fileno())
        done = False
        while not done:
            ready, _, _ = select.select([sys.stdin], [], [], 1.0 / SEND_RATE)
            if ready:
                velocity, done = apply_key(velocity, sys.stdin.read(1), steps, limits)
            seq += 1
            sock.send(encode_velocity_command(VelocityCommand(seq, time.monotonic(), velocity)))
            print(
                f"\rvx {velocity[0]:+.2f} m/s  vy {velocity[1]:+.2f} m/s  "
                f"wz {velocity[2]:+.2f} rad/s ",
                end="",
                flush=True,
            )
    finally:
        termios.tcsetattr(sys.stdin, termios.TCSADRAIN, saved)
        sock.close()
        context.term()
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
