"""Meshcat replays and plots."""
