# depthnav navigate: the paper's barrel-forest benchmark. Keys documented in
# src/depthnav/config/navigate.py (NavigateConfig, ForestConfig, PlannerConfig). The robot, camera,
# trajectory family and labels are not here: they come from the --model files.
scenes: 50
barrels: [3, 5, 7]
seed: 0
goal_tolerance: 0.3     # m
timeout: 120.0          # s
stuck_time: 5.0         # s: STUCK when moved < stuck_distance in this long
stuck_distance: 0.05    # m
recovery: false         # the paper ran without recovery behaviours
recovery_turn: 0.6      # rad per rotate-in-place recovery
renderer: gl            # gl (MuJoCo offscreen OpenGL) | raycast (mj_multiRay, no OpenGL)
forest:
  world_x: [-1.0, 9.0]  # m: a 10 x 6 m world, the robot at the origin
  world_y: [-3.0, 3.0]
  goal: [8.0, 0.0]      # m: 8 m ahead
  spawn_x: [1.5, 6.5]
  spawn_y: [-2.5, 2.5]
  dense_spawn_x: [2.5, 5.5]   # the denser forest of the k sweep
  dense_spawn_y: [-1.5, 1.5]
  min_spacing: 1.0      # m between barrel centres
  barrel_radius: 0.229
  barrel_height: 0.737
planner:
  exhaustive_angles: 200
  dwa_speeds: 10        # 10 x 20 = 200 arcs
  dwa_turn_rates: 20
  dwa_window: 1.0       # s
  dwa_horizon: 3.0      # s
  k: 5
  sigma: 0.3            # rad, Gaussian goal bias
  integration_dt: 0.05  # s
  min_free_distance: 0.5  # m
  goal_heading: 1.0
  path_heading: 0.3
  path_distance: 0.3
  goal_distance: 1.0
  obstacle: 3.0
  cartesian_period: 1.0     # s
  perception_fraction: 0.6
  check_period: 0.5         # s
  costmap_resolution: 0.05  # m
