"""Planner models faithful to ROS Noetic's TrajectoryPlannerROS (dwa mode) and dwa_local_planner,
their shared local costmap machinery, and their parameter spaces."""
