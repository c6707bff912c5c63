# Experiment 4.2's varying-velocity profile: speed up, cruise, slow down, a lateral part
# and a turn (turning counts as its equivalent translation for the period & duty table).
initial_pose: {kind: standing}
duration: 17.5
command: !Profile
  max_acceleration: [0.3, 0.3, 0.6]
  segments:
    - {duration: 4.0, velocity: [0.5, 0.0, 0.0]}    # speed up (1.7 s) and cruise
    - {duration: 3.0, velocity: [0.2, 0.0, 0.0]}    # slow down and walk slowly
    - {duration: 3.5, velocity: [0.0, 0.2, 0.0]}    # step sideways
    - {duration: 3.5, velocity: [0.0, 0.0, 0.4]}    # turn
    - {duration: 2.0, velocity: [0.0, 0.0, 0.0]}    # stop
gait: {pattern: tripod}
