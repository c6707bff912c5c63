# Walk forward at 0.3 m/s for 4 s through the hardware station, against smartgait-bridge.
# This machine's controller is not real-time (README, "The real robot"), so both sides
# run on a robot clock at a fifth of the wall clock; on the robot, real_time_rate is 1.
initial_pose: {kind: standing}
duration: 5.3   # stance held at 0.6 s, walking from 1.3 s, then 4 s of walking
command: !Constant {velocity: [0.3, 0.0, 0.0]}
gait: {pattern: tripod, period_duty: !Fixed {period: 0.7, duty: 0.55}}
hardware: {real_time_rate: 0.2}
