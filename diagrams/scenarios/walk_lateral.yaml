# Tripod walk to the left at 0.2 m/s.
initial_pose: {kind: standing}
duration: 7.1   # 0.6 s stand-up, 0.5 s settle, then 6 s of walking
command: !Constant {velocity: [0.0, 0.2, 0.0]}
gait: {pattern: tripod, period_duty: !Fixed {period: 0.7, duty: 0.55}}
