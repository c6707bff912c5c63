# A seeded random stroll: new velocity targets every 2.5 s, within 60% of the limits.
initial_pose: {kind: lying}
duration: 16.0
random_seed: 3
command: !Stroll
  segment_time: 2.5
  max_velocity: [0.5, 0.3, 0.6]
# The full Smart Gait: module C (the Gait Adaptor) decides which legs lift and when,
# module B's table gives the period and duty, module A's library the swings.
# (gait: {mode: !Periodic {}} walks the same stroll with the clocked tripod.)
gait: {mode: !Adaptive {}}
