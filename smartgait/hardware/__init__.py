"""The real robot: the link protocol (the hardware station and bridge are to come)."""
