"""Gait timing: the scheduler and the swing-foot planner."""
