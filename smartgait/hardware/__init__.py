"""The real robot's link: the protocol (docs/hardware_protocol.md), the controller's end
of the link with its watchdog (RobotLink), remote velocity commands and the keyboard
teleop. The hardware station is in smartgait.station; the simulated robot behind the
link (smartgait-bridge) in smartgait.runs.bridge."""
