"""Planner models faithful to ROS Noetic's TrajectoryPlannerROS (dwa mode) and dwa_local_planner,
their shared local costmap machinery, their parameter spaces, and the move_base loop around
them (`vagn.planners.move_base`: the closed loop every world drives)."""
