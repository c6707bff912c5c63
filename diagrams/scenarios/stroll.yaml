# A seeded random stroll: new velocity targets every 2.5 s, within 60% of the limits.
initial_pose: {kind: lying}
duration: 16.0
random_seed: 3
command: !Stroll
  segment_time: 2.5
  max_velocity: [0.5, 0.3, 0.6]
gait: {pattern: tripod}   # period and duty from the module B table
