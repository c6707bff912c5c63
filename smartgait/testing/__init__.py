"""Tooling for the tests and benchmarks, not for a robot: loopback endpoints for a
controller and smartgait-bridge side by side, the bridge's command line as a process,
and a headless browser check of the Meshcat replays."""
