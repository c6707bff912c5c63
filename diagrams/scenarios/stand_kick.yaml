# Stand (already standing) and take a sideways kick on the body.
initial_pose:
  kind: standing
duration: 4.0
disturbances:
  body_kicks:
    - time: 1.5
      direction: [0.0, 1.0, 0.0]
      impulse: 8.0        # N s: about 0.34 m/s of body velocity for a 23.4 kg robot
      duration: 0.05
