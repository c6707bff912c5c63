"""Offline sweeps: executors shared by the module A and module B builds."""
