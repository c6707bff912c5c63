# Tripod walk forward at 0.3 m/s, optimized swings (module A), fixed period and duty.
initial_pose: {kind: standing}
duration: 7.1   # 0.6 s stand-up, 0.5 s settle, then 6 s of walking
command: !Constant {velocity: [0.3, 0.0, 0.0]}
gait: {pattern: tripod, period_duty: !Fixed {period: 0.7, duty: 0.55}}
