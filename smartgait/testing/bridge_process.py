"""Starting smartgait-bridge beside a controller, for tests and benchmarks."""

from __future__ import annotations

import sys
from pathlib import Path


def bridge_command(
    metrics: Path, scenario_text: str, scenario_file: Path | None = None, *args: str
) -> list[str]:
    """The command line that starts smartgait-bridge with this interpreter, writing its
    metrics to ``metrics`` (for tests and benchmarks that run it beside a controller)."""
    command = [sys.executable, "-m", "smartgait.runs.bridge", "--scenario-text", scenario_text]
    if scenario_file is not None:
        command += ["--scenario", str(scenario_file)]
    return [*command, "--metrics", str(metrics), *args]
