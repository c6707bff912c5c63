"""Command-line plumbing shared by the diagram scripts in ``diagrams/`` and smartgait-bridge."""

from __future__ import annotations

import argparse
import functools
import sys
import traceback
from pathlib import Path

from smartgait.cycle.table import StaleTableError
from smartgait.metrics import write_metrics
from smartgait.scenario import Scenario, ScenarioError, load_scenario
from smartgait.swing.library import MissingLibraryError, StaleLibraryError

USER_ERRORS = (ScenarioError, StaleLibraryError, StaleTableError, MissingLibraryError)
"""What a user fixes (a scenario, an offline library to build or rebuild): one line."""


def reports_user_errors(main):
    """Wraps a script's ``main(argv)``: a user error (USER_ERRORS) ends it with one line
    that names the fix, and status 2; ``--debug`` shows the traceback too."""

    @functools.wraps(main)
    def wrapped(argv: list[str] | None = None) -> int:
        try:
            return main(argv)
        except USER_ERRORS as e:
            if "--debug" in (sys.argv[1:] if argv is None else argv):  # allow_abbrev off
                traceback.print_exc()
            kind = "bad scenario" if isinstance(e, ScenarioError) else type(e).__name__
            print(f"error: {kind}: {e}", file=sys.stderr)
            return 2

    return wrapped


def make_argument_parser(
    description: str, default_scenario: Path | None
) -> argparse.ArgumentParser:
    """The arguments every diagram script takes: scenario, overrides, replay, metrics."""
    # No abbreviations: reports_user_errors looks for --debug itself.
    parser = argparse.ArgumentParser(description=description, allow_abbrev=False)
    parser.add_argument(
        "--scenario",
        type=Path,
        default=default_scenario,
        help=f"scenario YAML file (default: {default_scenario})",
    )
    parser.add_argument(
        "--scenario-text",
        default="",
        help='YAML laid over the scenario, e.g. "duration: 4.0" or "initial_pose: {kind: lying}"',
    )
    parser.add_argument(
        "--replay",
        type=Path,
        metavar="FILE.html",
        help="record the run and write Meshcat's static HTML replay here",
    )
    parser.add_argument(
        "--metrics", type=Path, metavar="FILE.json", help="write the run's metrics here"
    )
    parser.add_argument(
        "--debug", action="store_true", help="show the traceback of a user error too"
    )
    return parser


def scenario_from_args(args: argparse.Namespace) -> Scenario:
    """Loads the scenario (a bad one raises ScenarioError: reports_user_errors says it in
    one line, with status 2)."""
    return load_scenario(filename=args.scenario, text=args.scenario_text)


def write_outputs(args: argparse.Namespace, metrics: dict) -> None:
    """Reports the replay and writes the metrics file, as the user asked on the command line."""
    if args.replay:
        print(f"wrote replay {args.replay}")
    if args.metrics:
        write_metrics(metrics, args.metrics)
        print(f"wrote metrics {args.metrics}")
