"""Module B: gait period and duty optimization, and the period & duty table."""
