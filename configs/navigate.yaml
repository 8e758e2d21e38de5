# depthnav navigate: the paper's barrel-forest benchmark and its Sector Worlds. Keys documented in
# src/depthnav/config/navigate.py (NavigateConfig, ForestConfig, SectorConfig, PlannerConfig). The
# robot, camera, trajectory family and labels are not here: they come from the --model files.
world: forest           # forest | sector_sparse | sector_dense | a YAML world file
knowledge: [perception, costmap]  # each checked planner runs with each
record_states: true     # RUN/states.h5: every replanning's pose, v, w and the worlds (generate --from-run)
threads: 1              # intra-op inference threads per worker process (workers x threads <= cores)
sensor_noise: none       # the robot's depth sensor: none | kinect | kinect_heavy | noise YAML
scenes: 50
barrels: [3, 5, 7]
seed: 0
goal_tolerance: 0.3     # m
timeout: 120.0          # s
stuck_time: 5.0         # s: STUCK when moved < stuck_distance in this long
stuck_distance: 0.05    # m
renderer: analytic      # analytic (compiled, exact) | raycast (mj_multiRay, same images) | gl (MuJoCo OpenGL)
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
  wall_thickness: 0.1   # m: walls just outside world_x x world_y; touching one is a collision
  wall_height: 1.0
sector:                 # the Sector Worlds (sector_sparse = world A, sector_dense = world B)
  sectors_x: 3          # a 3 x 3 grid of 4 m sectors: 12 x 12 m
  sectors_y: 3
  sector_size: 4.0      # m
  door_width: 1.2       # m, one door in each wall between two sectors
  wall_thickness: 0.1
  wall_height: 1.0
  centre_clearance: 0.75  # m: no object this near a sector centre (episodes start and end there)
  door_clearance: 0.7     # m: nor this near a door
  object_spacing: 0.4     # m between object footprints
  sparse_objects: 3       # per sector
  dense_objects: 6
  sparse_kinds: [box, cylinder, pole]
  dense_kinds: [box, cylinder, pole, table, low, can]
  pairs: 35               # start/goal sector pairs per world (the paper's 35)
  world_seed: 0           # the static layout's seed
planner:                  # one section per part; each planner is built from its own
  integration_dt: 0.05      # s: RK4 step of the planners' trajectories
  cartesian_period: 1.0     # s: cost-map planners replan this often
  perception_fraction: 0.6  # perception-space planners replan at this share of the trajectory
  check_period: 0.5         # s: ... and look for a collision on it this often
  goal_approach: true       # face an off-heading goal in every world; a candidate reaching the goal ends there
  global_map: walls         # walls (the paper's floor plan) | seen (walls + what the robot's images marked)
  recovery: none            # none (the paper's) | nav2 (clear, spin, wait, back up) | visual (scan, face the freest)
  memory: none              # none (PiPS on the newest image) | egocylindrical (a 360 deg range image of all so far)
  score:                    # the critics every sampling planner and MPPI share
    goal_heading: 1.0
    path_heading: 0.3
    path_distance: 0.3
    goal_distance: 1.0
    obstacle: 3.0
    min_free_distance: 0.5  # m: a candidate survives with at least this much free
  exhaustive:
    angles: 200
  dwa:
    speeds: 10              # 10 x 20 = 200 arcs
    turn_rates: 20
    window: 1.0             # s
    horizon: 3.0            # s
  learned:
    k: 5
    fallback: none          # none (the paper's) | widen | exhaustive: when every learned candidate is rejected
    sigma: 0.3              # rad, Gaussian goal bias
  mppi:
    samples: 1000           # control sequences per replanning (Nav2's batch)
    horizon: 2.8            # s
    noise_v: 0.2            # m/s
    noise_w: 0.4            # rad/s
    temperature: 0.03       # on costs normalised to [0, 1]
  costmap:
    resolution: 0.05        # m
    obstacle_range: 5.0     # m: farther points are not marked (Nav2's obstacle_max_range)
    min_height: 0.0         # m: marked from max(robot.floor_tolerance, this); 0.05-0.1 for a noisy sensor
    clearing_range: 0.0     # m: ray-traced clearing up to this far (0: never clear; Nav2's 3.0)
  route:
    lookahead: 2.0          # m: the carrot's distance along the global path
    resolution: 0.05        # m: the global planner's grid
    rotate_threshold: 1.0   # rad: turn in place first towards a carrot this far off the heading
    clearance: 0.2          # m: the global path's extra distance from the walls
    replan_period: 1.0      # s: with global_map seen, the global path is replanned this often (Nav2: 1 Hz)
  nav2:                     # Nav2's default recoveries (planner.recovery: nav2)
    spin_dist: 1.57         # rad
    wait_duration: 5.0      # s
    backup_dist: 0.30       # m
    backup_speed: 0.05      # m/s
    retries: 6              # recoveries per episode, then STUCK
  visual:                   # depthnav's visual recovery (planner.recovery: visual)
    step: 0.8               # rad between looks of the scan
    free_range: 3.0         # m: depths scored up to this far
    path_weight: 0.5        # score bonus towards the global path
    backup_dist: 0.30       # m: backed up when the scan finds nothing
    backup_speed: 0.1       # m/s
    retries: 6
  egocylindrical:           # the 360 deg range image of planner.memory: egocylindrical
    width: 2048             # columns over the full circle
    height: 320             # rows
    vertical_fov: 1.5708    # rad
    max_age: 60.0           # s: points not seen again for this long are forgotten
    max_distance: 5.0       # m: farther points are forgotten
    clear_tolerance: 0.05   # m: a point is seen gone when its pixels show empty space this far beyond it
