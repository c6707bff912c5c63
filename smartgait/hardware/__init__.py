"""The real robot: the link protocol, the controller's end of the link (with its
watchdog), the robot-side bridge around the simulated robot, remote velocity commands
and the keyboard teleop. The hardware station itself is smartgait.station."""
