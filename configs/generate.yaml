# depthnav generate: the paper's setup (Smith et al. 2018) with the reference facts.
# Every key is documented in src/depthnav/config/generate.py; override any with --set key.sub=value.
samples: 10000          # the paper trained on about 8.6k images
seed: 0
split: train            # --split test gives a held-out set with disjoint scenes
renderer: analytic      # analytic (compiled, exact) | raycast (mj_multiRay, same images) | gl (MuJoCo OpenGL)
block_size: 50          # samples per work unit and per resumable part
compression_level: 3    # gzip level of the depth images (3: fast; 4 is 25% smaller, 2x slower to compress)
noise: none             # stored sensor noise: none | kinect | kinect_heavy | noise YAML (labels stay clean)

robot:                  # TurtleBot 2 / Kobuki solid model and limits
  radius: 0.178         # m
  height: 0.48          # m
  safety_expansion: 0.02  # m, added to the radius when checking
  floor_tolerance: 0.03   # m, the checked solid starts this high
  max_speed: 0.7        # m/s
  max_turn_rate: 3.141592653589793  # rad/s (180 deg/s)
  max_accel: 0.55       # m/s^2
  max_turn_accel: 1.78  # rad/s^2

camera:                 # simulated Kinect, 640x480 cropped to 560x480 and decimated by 4
  width: 140
  height: 120
  fx: 138.565           # px, 554.26 / 4
  fy: 138.565
  cx: 69.5              # px, (width - 1) / 2
  cy: 59.5
  mount_x: -0.087       # m, optical centre behind the base centre
  mount_z: 0.297        # m above the floor
  min_range: 0.4        # m, nearer returns are NaN
  max_range: 5.0        # m, farther returns are NaN
  # pitch: 0.0          # rad, optical axis tilted down (0.1745 = 10 deg; raycast or gl renderer)
  # roll: 0.0           # rad, about the optical axis (left side up); level cameras leave both out
  # Your own camera: `depthnav generate --camera-info CAMERA_INFO.yaml` sets width..cy from it.

scene:                  # three trash cans ahead of the robot
  n_cans: 3
  can_radius: [0.229, 0.229]   # m, uniform range (equal ends: fixed size)
  can_height: [0.737, 0.737]   # m
  x_range: [1.0, 5.0]          # m ahead
  y_range: [-3.0, 3.0]         # m to the left
  min_spacing: 0.0             # m between can surfaces
  robot_clearance: 0.1         # m between a can and the expanded start footprint
  max_attempts: 10000
  family: cans                 # cans (the paper's) | mixed (objects of the library, below)
  kinds: [can, cylinder, pole, box, table, low]   # mixed only: each object's kind, uniform
  min_objects: 1               # mixed only: objects per scene, uniform in [min, max]
  max_objects: 5
  backdrop: none               # none (open floor, the paper's) | walls (room walls behind and beside the objects)
  walls:                       # backdrop: walls only; a wall stands clear of every object and of the robot's
    back_distance: [2.5, 8.0]  # m, back wall's near face ahead, uniform (the camera sees it nearer than 4.9 m)
    side_distance: [1.0, 5.0]  # m, each side wall's near face aside (seen nearer than about 2.45 m)
    back_probability: 0.8      # chance a scene has the back wall
    side_probability: 0.5      # chance it has each side wall (left and right drawn apart)
    height: 2.5                # m
    thickness: 0.1             # m

trajectory:             # near-identity controller on the unicycle (PiPS trajectory family)
  n_angles: 51
  max_angle: 0.4        # rad; angles span [-0.4, 0.4]
  speed: 0.5            # m/s: 10 s reach about 5 m, past the 4 m threshold
  initial_speed: 0.0    # m/s, from rest
  horizon: 10.0         # s
  pose_dt: 0.1          # s, 101 poses
  integration_dt: 0.01  # s, RK4 step
  c_p: 1.0
  c_d: 5.0
  c_lambda: 1.0
  epsilon: 0.01         # m
  lambda0: 0.15         # m

labels:
  collision_free_threshold: 4.0  # m
  min_check_x: 0.05              # m, perception checks skip poses this close
