"""Module A: swing-leg trajectory optimization and the swing library."""
