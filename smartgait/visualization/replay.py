"""Records a simulation in Meshcat and writes it as one self-contained HTML file.

The station draws into the Meshcat (robot, terrain, contact forces) as it simulates;
``MeshcatReplay`` turns those draws into a Meshcat animation and saves Meshcat's static
HTML, which opens in any browser with no server and plays back with the animation
controls.
"""

from __future__ import annotations

from pathlib import Path

from pydrake.geometry import Meshcat


class MeshcatReplay:
    """Meshcat recording around a simulation.

    Usage::

        replay = MeshcatReplay()
        station = MakeStation(scenario, meshcat=replay.meshcat)
        ...
        replay.start()
        simulator.AdvanceTo(duration)
        replay.write("run.html")
    """

    def __init__(self, meshcat: Meshcat | None = None, frames_per_second: float = 32.0):
        self.meshcat = meshcat or Meshcat()
        self._fps = frames_per_second
        self._recording = False

    def start(self) -> None:
        """Starts recording; call before the simulator first advances."""
        self.meshcat.StartRecording(
            frames_per_second=self._fps, set_visualizations_while_recording=False
        )
        self._recording = True

    def write(self, path: str | Path) -> Path:
        """Stops recording, publishes the animation and writes the static HTML file."""
        if not self._recording:
            raise RuntimeError("MeshcatReplay.write() before start(): nothing was recorded")
        self.meshcat.StopRecording()
        self.meshcat.PublishRecording()
        self._recording = False
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(self.meshcat.StaticHtml())
        return path
