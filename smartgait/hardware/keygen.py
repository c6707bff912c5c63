"""smartgait-keys: make the CurveZMQ certificates of the robot link.

    smartgait-keys keys/                      # robot, controller and teleop
    smartgait-keys keys/ --name teleop-bench  # one more teleop

Each name gets ``NAME.key`` (the public certificate, to hand to the other parties) and
``NAME.key_secret`` (the secret one, readable by its owner only: it stays on the
machine it identifies). It refuses to overwrite a certificate. The scenario's
``hardware.keys`` names the files (docs/hardware_protocol.md, "Security").
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from smartgait.hardware.security import ROLES, generate_keys


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("directory", type=Path, help="where the certificates go")
    parser.add_argument(
        "--name",
        action="append",
        help=f"a certificate to make (repeatable; default: {', '.join(ROLES)})",
    )
    args = parser.parse_args(argv)
    names = tuple(args.name) if args.name else ROLES
    try:
        made = generate_keys(args.directory, names)
    except (OSError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    for path in made:
        print(path)
    d = args.directory
    if set(ROLES) <= set(names):
        print(
            "\nOn the controller:\n"
            f"  hardware: {{keys: {{robot: {d}/robot.key, controller: "
            f"{d}/controller.key_secret, teleops: [{d}/teleop.key]}}}}\n"
            "On the robot (smartgait-bridge):\n"
            f"  hardware: {{keys: {{robot: {d}/robot.key_secret, controller: "
            f"{d}/controller.key}}}}\n"
            "The teleop:\n"
            f"  smartgait-teleop --key {d}/teleop.key_secret --controller-key "
            f"{d}/controller.key --endpoint tcp://CONTROLLER:5603"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
