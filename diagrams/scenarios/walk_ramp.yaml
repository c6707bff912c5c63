# Speed ramp: up to 0.8 m/s (limited by the command's 1 m/s^2), cruise, back to rest.
# A fixed 0.7 s period would need a 0.31 m stance stroke at 0.8 m/s, beyond the legs'
# reach, so this walk uses 0.45 s (module B's table picks the period per speed).
initial_pose: {kind: standing}
duration: 7.5
command: !Profile
  max_acceleration: [0.5, 0.5, 1.0]
  segments:
    - {duration: 4.0, velocity: [0.8, 0.0, 0.0]}   # ramp (1.6 s) and cruise
    - {duration: 2.0, velocity: [0.0, 0.0, 0.0]}   # ramp down and rest
gait: {pattern: tripod, period_duty: !Fixed {period: 0.45, duty: 0.55}}
