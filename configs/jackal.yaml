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
    odom_s: 0.2
    planner_cmd_s: 0.5
  tf_tolerance_s: 0.5              # extrapolation allowed past the ends of a /tf stream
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

local_costmap:                     # move_base's local costmap (rolling window)
  width_m: 10.0
  height_m: 10.0
  resolution_m: 0.05
  obstacle_range_m: 2.5            # obstacle layer: returns nearer than this mark lethal cells
  raytrace_range_m: 3.0            # ... and rays clear up to this far
  cost_scaling_factor: 10.0        # inflation layer
  inflation_radius_m: 0.30         # used when inflation_radius is not tuned
  inflation_layer: inflater_layer  # the inflation plugin's name on the robot
