# LittleStrong: the robot's parameter file.
#
# Every number that describes LittleStrong lives here (and in the model file generated
# from it, littlestrong.sdf). The code reads this file and the model; nothing outside
# models/littlestrong/ holds LittleStrong's numbers. README.md beside this file says where
# each value comes from. Units: SI, angles in radians.
#
# Regenerate the model after editing:  python -m smartgait.robot.model_generator models/littlestrong
name: littlestrong
model_file: littlestrong.sdf

body:
  size: [0.56, 0.22, 0.12]       # box, x y z [m]
  mass: 12.0                     # [kg]
  color: [0.30, 0.33, 0.38, 1.0]

# Leg order is the paper's (BR, BL, ML, FL, FR, MR) and is used everywhere.
legs:
  order: [BR, BL, ML, FL, FR, MR]
  # Hip (abduction) joint positions in the BCS [m].
  hips:
    BR: [-0.24, -0.11, 0.0]
    BL: [-0.24, 0.11, 0.0]
    ML: [0.0, 0.15, 0.0]
    FL: [0.24, 0.11, 0.0]
    FR: [0.24, -0.11, 0.0]
    MR: [0.0, -0.15, 0.0]
  tripods:
    A: [FL, MR, BL]
    B: [FR, ML, BR]
  # Periodic gaits: each leg's lift-off phase in the cycle [0, 1). A leg lifts when the
  # gait phase passes its offset and swings for (1 - duty) of the period.
  gaits:
    tripod:   {FL: 0.0, MR: 0.0, BL: 0.0, FR: 0.5, ML: 0.5, BR: 0.5}
    tetrapod: {FR: 0.0, ML: 0.0, BR: 0.3333333333, FL: 0.3333333333, MR: 0.6666666667, BL: 0.6666666667}
    wave:     {BR: 0.0, MR: 0.1666666667, FR: 0.3333333333, BL: 0.5, ML: 0.6666666667, FL: 0.8333333333}
  tripod_colors:
    A: [0.85, 0.33, 0.10, 1.0]
    B: [0.00, 0.45, 0.74, 1.0]

links:
  hip:   {length: 0.07, mass: 0.6, radius: 0.035}   # lateral offset hip -> thigh joint
  thigh: {length: 0.18, mass: 1.0, radius: 0.025}
  shank: {length: 0.18, mass: 0.3, radius: 0.015}
  foot_radius: 0.02

# Joint position limits [rad]. Thigh and shank pitch about the BCS y axis; a positive
# shank angle keeps the knee ahead of the hip-foot line (knees bend forward).
joint_limits:
  hip:   [-1.4, 1.4]
  thigh: [-2.0, 1.2]
  shank: [0.15, 2.7]
joint_damping: 0.05               # viscous friction at each joint [N m s/rad]

actuator:
  gear_ratio: 10.0
  rotor_inertia: 6.0e-5            # [kg m^2], reflected: gear_ratio^2 * rotor_inertia
  peak_torque: 45.0               # [N m] at the joint
  max_speed: 12.0                 # [rad/s] at the joint
  safe_damping: 2.5               # [N m s/rad] the drives' damping mode: the safe command

contact:
  friction: 0.8

# Sensors: what the simulated robot's readings get wrong (README.md beside this file,
# "Sensors", says where each value comes from). A scenario's `sensors: {ideal: true}`
# turns all of it off.
sensors:
  imu:                              # a MEMS IMU with its own attitude filter, on EtherCAT
    rate: 1000.0                    # samples per second [Hz]
    delay_samples: 1                # samples after the bus cycle that carries it: read 2 ms old
    gyro_noise_density: 1.2e-4      # white noise [rad/s/sqrt(Hz)] (0.007 deg/s/sqrt(Hz))
    gyro_bias_random_walk: 4.8e-6   # [rad/s/sqrt(s)]: 10 deg/h in-run bias stability in 100 s
    gyro_turn_on_bias: 3.0e-4       # each axis's bias at start-up, 1 sigma [rad/s] (1 deg/min)
    accel_noise_density: 1.2e-3     # white noise [m/s^2/sqrt(Hz)] (120 ug/sqrt(Hz))
    accel_bias_random_walk: 3.0e-5  # [m/s^2/sqrt(s)]: 0.03 mg bias stability in 100 s
    accel_turn_on_bias: 0.01        # each axis's bias at start-up, 1 sigma [m/s^2] (1 mg)
    tilt_error: 0.0087              # roll and pitch error of the attitude filter, 1 sigma [rad] (0.5 deg)
    tilt_error_time: 5.0            # ...and how long it stays correlated [s]
  encoders:                         # on the motor shaft, before the gearbox
    rate: 1000.0                    # samples per second [Hz]; joint velocity by differencing
    counts_per_motor_turn: 16384    # a 14-bit magnetic encoder

# The commands the robot walks (diagrams/envelope.py measures them: README.md beside
# this file, "Walking limits"). A command beyond them is refused where it is given.
walking:
  max_forward_speed: 0.9            # [m/s] 1.0 m/s forward: no period and duty keeps the rear legs in reach
  max_backward_speed: 0.9           # [m/s] -1.0 m/s: 0.87 on the realistic sensors (0.90 ideal)
  max_lateral_speed: 0.5            # [m/s]
  max_yaw_rate: 1.0                 # [rad/s]
  max_combined_share: 1.6           # vx, vy, yaw rate shares of the limits summed: 0.8/0.3/0.5 (1.9) failed

# Poses the stand-up controller and the scenarios use.
poses:
  # Nominal stance: body centre height above the ground and footprint in the BCS.
  standing:
    body_height: 0.33
    # Beside forbidden ground the controller knows (a trench), the body walks this low:
    # a stride spans 0.51 m here against 0.32 m at 0.33 (smartgait/gait/crossing_height.py).
    crossing_height: 0.26
    footprint:
      BR: [-0.30, -0.18]
      BL: [-0.30, 0.18]
      ML: [0.0, 0.22]
      FL: [0.30, 0.18]
      FR: [0.30, -0.18]
      MR: [0.0, -0.22]
  # Lying on the belly, feet spread out and lifted off the ground (a robot switched off).
  lying:
    body_height: 0.062
    lateral_spread: 0.12          # feet this much farther out than in the footprint [m]
    foot_lift: 0.03               # feet this much above the ground [m]
  # Held in the air with the legs hanging straight down.
  hanging:
    clearance: 0.05               # lowest foot this much above the ground [m]

# Stand-up controller (start-up mode and safe fallback): joint-space PD about foot
# targets from inverse kinematics, with a static feed-forward (leg gravity plus the
# body weight distributed over the supporting feet).
standup:
  kp: 150.0                       # [N m/rad]
  kd: 2.5                         # [N m s/rad]
  control_period: 0.002           # [s]
  crouch_time: 1.0                # feet from the start pose to the ground, spread [s]
  rise_time: 1.2                  # each of the two rises [s]
  intermediate_height: 0.17       # body height at which the feet are brought in [m]
  step_time: 0.5                  # each tripod's repositioning step [s]
  step_height: 0.05               # [m]
  direct_time: 0.6                # legs-extended start: straight to the stance [s]
  # Levelling (a body tilted on a slope or an obstacle, by the IMU): the body is brought
  # level with its feet fixed on the ground, the feet stepped onto the footprint, at the
  # nominal height above the mean foot height where the downhill legs reach it.
  level_time: 1.0                 # a standing body brought level [s]
  level_min_height: 0.25          # lowest level stance; steeper ground is refused [m]
  reach_margin: 0.01              # every leg this far inside its reach [m]
  touch_force: 15.0               # a foot pressed this hard [N] has touched the ground
  touchdown_speed: 0.1            # feet lowered to the ground at most this fast [m/s]
  touchdown_depth: 0.25           # ...and at most this far down from the crouch [m]
  belly_clearance: 0.02           # the body rises this far clear of what it lay on [m]
