# Stand up from lying on the belly and hold the stance.
initial_pose:
  kind: lying
duration: 7.0
