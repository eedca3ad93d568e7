# vagn configuration for a Clearpath Jackal (the paper's robot).
# Every key is checked on load: an unknown or misspelt key is an error.

robot:
  name: jackal
  base_frame: base_link            # used when the odometry names no child frame
  # The footprint polygon (m, robot frame) shared by the planners, the simulator and the
  # demonstrator: the Jackal's 0.42 m × 0.33 m body, as in jackal_navigation.
  footprint: [[-0.21, -0.165], [-0.21, 0.165], [0.21, 0.165], [0.21, -0.165]]
  footprint_padding_m: 0.1         # costmap_2d's footprint_padding (Jackal; ROS default 0.01)
  max_vel_x_mps: 2.0               # the Jackal's top speed
  min_vel_x_mps: 0.0
  max_vel_theta_radps: 4.0
  acc_lim_x_mps2: 10.0             # jackal_navigation's base_local_planner limits
  acc_lim_theta_radps2: 20.0

topics:                            # null: auto-detect by message type (see README)
  scan: null
  image: null
  cmd: null                        # the human's command; a *teleop*/cmd_vel topic is preferred
  odom: null
  plan: null
  planner_cmd: null                # move_base's own output, kept to check replay against

ingest:
  rate_hz: null                    # null: one step per scan
  image_size: [96, 120]            # stored H × W (the paper downsamples 256×320)
  max_age:                         # a stream's latest message older than this is stale
    scan_s: 0.2
    image_s: 0.25
    cmd_s: 0.5
    odom_s: 0.2                    # odometry: farther than this from the step on either side
    planner_cmd_s: 0.5
    period_factor: 1.5             # a slower stream's bound: 1.5 × its median period ...
    period_cap_s: 1.0              # ... at most 1 s (0 factor: the bounds above as they are)
  tf_tolerance_s: 0.5              # extrapolation allowed past the ends of a /tf stream, and
                                   # how far odometry is held past its last message
  local_goal_lookahead_m: 1.0      # the end-to-end baselines' local goal
  pointcloud:                      # PointCloud2 → scan, as pointcloud_to_laserscan
    target_frame: null             # null: the robot's base frame
    min_height_m: -0.1
    max_height_m: 0.5
    angle_min_rad: -3.14159265
    angle_max_rad: 3.14159265
    angle_increment_rad: 0.00872665
    range_min_m: 0.3
    range_max_m: 30.0

segment:                           # vagn segment --auto: how the camera sees ground and bins
  # The simulator's look and camera mount; for a robot's camera see the README (vagn segment).
  ground_rows: [0.75, 1.0]         # the image band (fractions of the height, 0 the top) ...
  ground_cols: [0.2, 0.8]          # ... and of the width whose ground gives the terrain
  lookahead_m: 0.8                 # how far ahead of the robot centre that band sees the ground
  ground_hue_deg: 120.0            # the hue that tells the terrains apart (120: grass green)
  bin_hues_deg: [[8.0, 28.0], [200.0, 260.0]]   # the two kinds of bin: orange, blue (HSV °;
                                   # [from, to], from > to wraps through 0: red [340, 20])
  min_saturation: 128              # a bin pixel is at least this saturated ...
  min_value: 60                    # ... and this bright (0-255): the sky is blue, but pale
  view_half_angle_rad: 0.7853981633974483   # a bin this near straight ahead is in view (45°)

local_costmap:                     # move_base's local costmap (rolling window)
  width_m: 6.0                     # half of it is how far ahead the planner takes the plan:
  height_m: 6.0                    # 10 m reaches round a U-turn's wall (see config.py)
  resolution_m: 0.05
  obstacle_range_m: 2.5            # obstacle layer: returns nearer than this mark lethal cells
  raytrace_range_m: 3.0            # ... and rays clear up to this far
  cost_scaling_factor: 10.0        # inflation layer
  inflation_radius_m: 0.30         # used when inflation_radius is not tuned
  inflation_layer: inflater_layer  # the inflation plugin's name on the robot
  obstacle_layer: obstacles_layer  # the obstacle plugin's name (the costmap resets match it)
  min_obstacle_height_m: -2.0      # the Jackal/BARN scan source's height band
  max_obstacle_height_m: 2.0

sim:                               # the built-in simulator (vagn simulate, vagn evaluate)
  physics_rate_hz: 100.0
  scan_rate_hz: 20.0               # one planning step and one teleop command per scan
  camera_rate_hz: 20.0
  odom_rate_hz: 50.0
  goal_tolerance_m: 0.3
  lidar:                           # the VLP-16 projected to 2-D
    frame: front_laser
    mount_xyz_m: [0.12, 0.0, 0.3]
    angle_min_rad: -3.14159265
    angle_increment_rad: 0.00872665
    num_beams: 720
    range_min_m: 0.1
    range_max_m: 30.0
    noise_std_m: 0.01
  camera:                          # forward pinhole camera
    frame: camera
    mount_xyz_m: [0.2, 0.0, 0.45]
    pitch_rad: 0.2                 # downward tilt
    hfov_rad: 1.4                  # 80 degrees
    image_size: [96, 120]          # H × W, as ingest stores it (the paper's camera: 256×320)
    compressed: false              # true: /camera/image_raw/compressed (JPEG)
    lighting_variation: 0.15       # per-run brightness gain 1 ± this
    noise_std: 3.0                 # per-pixel noise (0-255)
  global_planner:                  # navfn-like shortest path on the inflated static map
    resolution_m: 0.05
    inflation_radius_m: 1.5         # wide, so that plans run mid-corridor
    cost_scaling_factor: 2.0
    neutral_cost: 50.0
    cost_factor: 0.8
    publish_period_s: 2.0          # republished, not replanned
    include_obstacles: false       # the static map holds the walls only: bins are for the lidar
    replan: false                  # true: re-plan from the robot's pose at every publication
  demonstrator:                    # the human-like teleoperator (not a DWA)
    speed_mps: {grass: 0.6, cement: 1.4}
    clearance_m: {hostile: 0.40, nonhostile: 0.10}   # footprint to bin surface
    wall_clearance_m: 0.35
    accel_mps2: 0.8
    speed_noise_mps: 0.03
    speed_noise_tau_s: 1.5
    turn_noise_radps: 0.05
    turn_noise_tau_s: 0.5
  odometry:                        # /odom drifts as a Jackal's EKF (wheels + gyro); sources in config.py
    enabled: false                 # true: /odom drifts (off by default for now: see README)
    distance_scale_std: 0.02       # per run: distance × (1 + N(0, σ)), uncalibrated wheel radius
    yaw_rate_scale_std: 0.01       # per run: gyro scale factor (MPU-9250: ±3 %, as 3σ)
    yaw_rate_bias_std_radps: 0.002 # per run: gyro bias left after calibration (~0.12 °/s)
    slip_std: 0.02                 # per 100 Hz tick: random slip on each distance increment
    yaw_rate_noise_std_radps: 0.0012   # per tick: gyro white noise (0.01 °/s/√Hz)
  localiser:                       # map→odom as AMCL would publish it
    enabled: false                 # true: a noisy localiser; false: map→odom is the start pose
    rate_hz: 10.0                  # once per scan of a 10 Hz VLP-16
    noise_xy_std_m: 0.05           # the estimate's error, Gauss–Markov, per axis
    noise_yaw_std_rad: 0.02
    noise_tau_s: 2.0               # its correlation time

planner:                           # the local planner that is tuned, replayed and exported
  name: trajectory_planner         # or dwa_local_planner
  trajectory_planner:              # TrajectoryPlannerROS in DWA mode (Jackal / BARN); not tuned
    dwa: true
    min_vel_x: 0.1
    min_in_place_vel_theta: 0.314
    holonomic_robot: false
    escape_vel: -0.5
    sim_time: 1.7
    sim_granularity: 0.05
    angular_sim_granularity: 0.05
    meter_scoring: true
    controller_frequency: 20.0
  dwa_local_planner:
    min_vel_x: 0.1
    sim_time: 1.7
    sim_granularity: 0.05
    angular_sim_granularity: 0.05
    controller_frequency: 20.0

move_base:                         # move_base around the local planner (vagn.planners.move_base)
  controller_frequency: 20.0       # Hz           (values: Jackal/BARN move_base_params.yaml)
  controller_patience_s: 15.0      # failed control cycles this long: recoveries
  planner_frequency: 20.0          # Hz (the simulator's plan stands for its replanning)
  planner_patience_s: 5.0          # failed global planning this long: recoveries
  max_planning_retries: -1         # -1: no limit (ROS default; BARN leaves it)
  oscillation_timeout_s: 0.0       # 0: off
  oscillation_distance_m: 0.5
  recovery_behavior_enabled: true  # conservative reset, rotation, aggressive reset, rotation
  clearing_rotation_allowed: true
  conservative_reset_dist_m: 3.0   # ROS default (BARN leaves it)
  circumscribed_radius_m: 0.46     # move_base's ~local_costmap/circumscribed_radius (ROS
                                   # default; BARN leaves it): aggressive_reset keeps 4× it
  conservative_reset:              # ClearCostmapRecovery, ROS defaults (BARN leaves them):
    layer_names: [obstacles]       # not the Jackal's obstacles_layer, so nothing is cleared
    invert_area_to_clear: false
    force_updating: false
    affected_maps: both
  aggressive_reset:
    layer_names: [obstacles]
    invert_area_to_clear: false
    force_updating: false
    affected_maps: both
  rotate_recovery:                 # RotateRecovery, ROS defaults; its velocity limits and
    sim_granularity_rad: 0.017     # yaw tolerance come from the planner section, as launched
    frequency: 20.0

harness:                           # vagn evaluate's own rules (not move_base's)
  stall_timeout_s: 15.0            # a robot within stall_distance_m of one spot this long
  stall_distance_m: 0.05           # is given up on (timeout, flagged stalled)

world:                             # the world rebuilt from a demo's own scans (vagn world)
  max_range_m: 5.0                 # returns farther are not mapped; +inf clears up to here
                                   # (the costmap's 3 m raytrace + 2 m off the demonstrated path)
  occupied_ratio: 0.25             # occupied: > this fraction of the rays reaching a cell end
                                   # there (gmapping's occ_thresh; a passer-by is passed through)
  min_hits: 2                      # ... and at least this many returns (one stray is no wall)
  point_spacing_m: 0.01            # the returns kept, one per square of this side
  min_scans: 20                    # fewer scans with a return: the world cannot be rebuilt

tune:                              # CMA-ES per context (Eq. 1)
  free: null                       # null: all eight (max_vel_x, max_vel_theta, vx_samples,
                                   # vtheta_samples — vth_samples for dwa_local_planner —,
                                   # occdist_scale, path/goal_distance_bias, inflation_radius)
  bounds: {}                       # e.g. {max_vel_x: [0.2, 1.5]}; default: APPLD's boxes
  start: {}                        # e.g. {max_vel_x: 0.8}; default: the Jackal/BARN set
  weight_v: 1.0                    # H: ||a - f||_H = sqrt(weight_v dv² + weight_w dω²)
  weight_w: 0.25
  budget: 1000                     # objective evaluations per context
  popsize: 16
  sigma0: 0.3                      # of each box's width
  min_steps: 30
  too_few_steps: error             # or: default (keep the default set, flagged in the library)
  closed_loop:                     # the refinement in closed loop (vagn.tune.closed_loop)
    enabled: false                 # off: exactly the Eq. 1 library; the pipeline turns it on
    free: null                     # what it moves (null: tune.free); the rest keeps Eq. 1's
    budget: 300                    # candidate sets per context (at least; whole generations)
    popsize: 16
    sigma0: 0.15                   # of each box's width, around Eq. 1's optimum
    start_every_s: 2.0             # starts: each segment's first step, then this often
    horizon_s: 3.0                 # a rollout's demonstrated stretch, at most ...
    past_obstacle_s: 0.5           # ... extended this far past a closest approach in it
    obstacle_clearance_m: 0.8      # closest approach: a local minimum of the demo's clearance
    min_start_s: 1.0               # a start needs this much of its segment ahead
    holdout_every: 3               # the 2nd, 5th, ... start of a context is held out
    finalists: 5                   # the search's best sets, tried on the held-out starts
    time_factor: 2.0               # a rollout's time limit: factor × the demo's time + slack
    time_slack_s: 1.0
    stall_timeout_s: 1.5           # a rollout that moved < 5 cm this long ends (stalled)
    clearance_cap_m: 1.0           # clearances compared up to this
    scan_noise_std_m: 0.0          # range noise on the rebuilt world's scans
    perturbations: 1               # states per start: the demonstrated one and moved ones ...
    perturb_xy_m: 0.05             # ... by up to this per axis
    perturb_yaw_rad: 0.05          # ... and this in heading (the same for every candidate)
    weights:                       # fixed before any result was reported
      path: 1.0                    # per m of mean path distance (both ways)
      speed: 1.0                   # per unit of sqrt(weight_v dv² + weight_w dω²)
      clearance: 1.0               # per m of clearance difference
      unknown: 1.0                 # × share of ticks in unknown space
      not_arrived: 2.0             # × share of the stretch not driven
      collision: 100.0             # per collided rollout

context:                           # the context predictor (vagn train; the runtime predictor)
  input_size: [96, 120]            # network input H × W; camera images are resized to it
  scan_beams: 180                  # VG: the scan min-pooled to this many beams
  scan_clip_m: 5.0                 # ranges (and +inf, NaN) clipped here, scaled to [0, 1]
  epochs: 40
  batch_size: 32
  learning_rate: 0.001
  weight_decay: 0.0001
  val_fraction: 0.2                # a contiguous validation block inside every segment
  guard_steps: 5                   # frames between training and validation blocks, in neither
  patience: 8                      # early stopping on the validation loss
  refit: true                      # then the same schedule on every frame up to the best
                                   # epoch: that model is exported (validation: the first)
  augment:                         # outdoor jitter (± fractions; crop: shift in pixels)
    brightness: 0.25
    contrast: 0.2
    colour: 0.05                   # small: bins differ only in colour
    crop_px: 6
    shadow: 0.4                    # a random vertical band (shadow, sunlit wall) × 1 ± this
  memory_m: 0.95                   # the network also sees the frame from this many metres of
                                   # travel back (odometry); 0: the paper's single-frame nets
  memory_range_m: [0.8, 1.1]       # distances back the runtime meets at 5 Hz (≤ 1.5 m/s);
                                   # training draws from it, the runtime uses nothing outside
  memory_max_age_s: 3.0            # an older past frame is not used (stopped, turned, backed up)
  memory_missing_p: 0.15           # training: share of frames with no past frame (the start)
  rate_hz: 5.0                     # runtime: predictions per second (the paper's 5 Hz)
  hysteresis_frames: 3             # M: a marginal new context must win M consecutive predictions
  confidence_threshold: 0.6        # below it the predictor is unsure ...
  unsure_hold_s: 2.0               # ... and keeps the current set T s, then the default set
  fast_confidence: 0.85            # from here on one prediction switches (between: 1/M … 1 of
                                   # a switch each); null: always M frames (0.4 s at 5 Hz)

runtime:                           # the robot node (vagn export writes it into the bundle)
  move_base: /move_base            # move_base's namespace: its planner and costmap servers
  image_topic: /camera/image_raw   # a name ending in /compressed: sensor_msgs/CompressedImage
  scan_topic: /front/scan          # VG models: the LaserScan
  odom_topic: /odometry/filtered   # memory models: nav_msgs/Odometry (the distance travelled)
  image_timeout_s: 1.0             # no image (VG: no scan) this long: the default set
  odom_timeout_s: 0.5              # older odometry: single-frame mode (a stale distance picks
                                   # the wrong past frame; 0.5 s takes odometry down to ~4 Hz)
  min_reconfigure_interval_s: 0.5  # at most one update per server this often
  server_timeout_s: 5.0            # how long to wait for a server before retrying
  restore_default_on_exit: true    # put the default set back when the node stops
  nav2_inflation_layer: inflation_layer  # the Nav2 local costmap's inflation plugin
