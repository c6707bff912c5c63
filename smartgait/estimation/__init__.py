"""State estimation: the body's pose and twist from the robot's own sensors."""
