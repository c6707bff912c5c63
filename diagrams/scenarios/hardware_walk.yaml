# Walk forward at 0.3 m/s for 4 s through the hardware station, against smartgait-bridge,
# in real time (hardware.real_time_rate 1, as on the robot).
initial_pose: {kind: standing}
duration: 5.3   # stance held at 0.6 s, walking from 1.3 s, then 4 s of walking
command: !Constant {velocity: [0.3, 0.0, 0.0]}
gait: {pattern: tripod, period_duty: !Fixed {period: 0.7, duty: 0.55}}
hardware: {real_time_rate: 1.0}
