"""Opens an HTML file in headless Chromium, the way a person would, and reports what
they would see: a screenshot and every error the page printed or threw.

It speaks the DevTools protocol over ``--remote-debugging-pipe`` (file descriptors 3 and
4 of the browser), so it needs nothing but a Chromium binary.

    python -m smartgait.testing.browser out/stand.html --screenshot shot.png
"""

from __future__ import annotations

import argparse
import base64
import dataclasses
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "chrome")


def find_chromium() -> str | None:
    """Path of a Chromium-family browser on PATH, or None."""
    override = os.environ.get("SMARTGAIT_CHROMIUM")
    if override:
        return override
    for name in CHROMIUM_NAMES:
        path = shutil.which(name)
        if path:
            return path
    return None


@dataclasses.dataclass
class PageReport:
    screenshot_png: bytes
    errors: list[str]  # console.error/assert calls, uncaught exceptions, error log entries
    messages: list[str]  # every console message, for diagnosis


class _Pipe:
    """A DevTools connection: NUL-separated JSON messages over two pipes."""

    def __init__(self, read_fd: int, write_fd: int):
        self._read = os.fdopen(read_fd, "rb", buffering=0)
        self._write = os.fdopen(write_fd, "wb", buffering=0)
        self._buffer = b""
        self._next_id = 0
        self.events: list[dict] = []

    def send(self, method: str, params: dict | None = None, session: str | None = None) -> int:
        self._next_id += 1
        message = {"id": self._next_id, "method": method, "params": params or {}}
        if session:
            message["sessionId"] = session
        self._write.write(json.dumps(message).encode() + b"\0")
        return self._next_id

    def receive(self) -> dict:
        while b"\0" not in self._buffer:
            chunk = self._read.read(1 << 16)
            if not chunk:
                raise RuntimeError("the browser closed the DevTools pipe")
            self._buffer += chunk
        raw, self._buffer = self._buffer.split(b"\0", 1)
        return json.loads(raw)

    def call(self, method: str, params: dict | None = None, session: str | None = None) -> dict:
        wanted = self.send(method, params, session)
        while True:
            message = self.receive()
            if message.get("id") == wanted:
                if "error" in message:
                    raise RuntimeError(f"DevTools {method}: {message['error']}")
                return message.get("result", {})
            self.events.append(message)

    def wait_for(self, method: str, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        if any(e.get("method") == method for e in self.events):
            return
        while time.monotonic() < deadline:
            message = self.receive()
            self.events.append(message)
            if message.get("method") == method:
                return
        raise TimeoutError(f"no {method} within {timeout} s")


def _collect(events: list[dict]) -> tuple[list[str], list[str]]:
    errors, messages = [], []
    for event in events:
        method, params = event.get("method"), event.get("params", {})
        if method == "Runtime.consoleAPICalled":
            text = " ".join(str(a.get("value", a.get("description", ""))) for a in params["args"])
            messages.append(f"{params['type']}: {text}")
            if params["type"] in ("error", "assert"):
                errors.append(f"console.{params['type']}: {text}")
        elif method == "Runtime.exceptionThrown":
            details = params["exceptionDetails"]
            text = details.get("exception", {}).get("description", details.get("text"))
            errors.append(f"uncaught: {text}")
        elif method == "Log.entryAdded" and params["entry"]["level"] == "error":
            errors.append(f"log: {params['entry']['text']} ({params['entry'].get('url', '')})")
    return errors, messages


def render_page(
    path: str | Path,
    *,
    chromium: str | None = None,
    width: int = 1024,
    height: int = 768,
    settle_seconds: float = 3.0,
    timeout: float = 60.0,
) -> PageReport:
    """Loads ``path`` in headless Chromium, waits for it to settle, screenshots it."""
    chromium = chromium or find_chromium()
    if chromium is None:
        raise FileNotFoundError("no Chromium found (install Debian's chromium package)")
    url = Path(path).resolve().as_uri()
    to_browser_r, to_browser_w = os.pipe()
    from_browser_r, from_browser_w = os.pipe()

    def wire_pipes():  # runs in the child: the browser expects fds 3 (in) and 4 (out)
        os.dup2(to_browser_r, 3)
        os.dup2(from_browser_w, 4)

    args = [
        chromium,
        "--headless=new",
        "--remote-debugging-pipe",
        "--no-sandbox",
        "--no-first-run",
        "--no-default-browser-check",
        "--disable-dev-shm-usage",
        "--enable-unsafe-swiftshader",
        "--use-angle=swiftshader",
        f"--window-size={width},{height}",
        "about:blank",
    ]
    process = subprocess.Popen(
        args,
        preexec_fn=wire_pipes,
        pass_fds=(3, 4),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    os.close(to_browser_r)
    os.close(from_browser_w)
    pipe = _Pipe(from_browser_r, to_browser_w)
    try:
        target = pipe.call("Target.createTarget", {"url": "about:blank"})["targetId"]
        session = pipe.call("Target.attachToTarget", {"targetId": target, "flatten": True})[
            "sessionId"
        ]
        for domain in ("Runtime", "Log", "Page"):
            pipe.call(f"{domain}.enable", session=session)
        pipe.call(
            "Emulation.setDeviceMetricsOverride",
            {"width": width, "height": height, "deviceScaleFactor": 1, "mobile": False},
            session=session,
        )
        pipe.call("Page.navigate", {"url": url}, session=session)
        pipe.wait_for("Page.loadEventFired", timeout)
        end = time.monotonic() + settle_seconds
        while time.monotonic() < end:  # let the scene render; keep reading events
            pipe.call("Runtime.evaluate", {"expression": "1"}, session=session)
            time.sleep(0.2)
        shot = pipe.call("Page.captureScreenshot", {"format": "png"}, session=session)
        errors, messages = _collect(pipe.events)
        return PageReport(base64.b64decode(shot["data"]), errors, messages)
    finally:
        try:
            pipe.send("Browser.close")
        except OSError:
            pass
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("html", type=Path)
    parser.add_argument("--screenshot", type=Path, default=Path("screenshot.png"))
    args = parser.parse_args(argv)
    report = render_page(args.html)
    args.screenshot.write_bytes(report.screenshot_png)
    print(f"wrote {args.screenshot}")
    for error in report.errors:
        print(f"page error: {error}")
    return 1 if report.errors else 0


if __name__ == "__main__":
    sys.exit(main())
