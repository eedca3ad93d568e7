"""The plan as move_base hands it to the local planner, and the 1 m local goal.

`clip_plan` follows base_local_planner's transformGlobalPlan (goal_functions.cpp): skip plan
points until the first one within R of the robot, then keep points up to and including the first
one beyond R, where R is half the larger side of the local costmap. prunePlan and everything after
it belong to the planner models (`vagn.planners`), which receive this clipped plan.
"""

from __future__ import annotations

import numpy as np


def clip_plan(plan_xyyaw: np.ndarray, robot_xy: tuple[float, float], radius_m: float) -> np.ndarray:
    """transformGlobalPlan's window: the part of the plan move_base passes to the planner."""
    if len(plan_xyyaw) == 0:
        return plan_xyyaw
    d2 = (plan_xyyaw[:, 0] - robot_xy[0]) ** 2 + (plan_xyyaw[:, 1] - robot_xy[1]) ** 2
    inside = d2 <= radius_m * radius_m
    if not inside.any():
        return plan_xyyaw[:0]
    first = int(np.argmax(inside))
    beyond = np.flatnonzero(~inside[first:])
    last = first + int(beyond[0]) if len(beyond) else len(plan_xyyaw) - 1
    return plan_xyyaw[first : last + 1]


def local_goal(
    plan_xy: np.ndarray, pose_xyyaw: tuple[float, float, float], lookahead_m: float
) -> np.ndarray:
    """The point `lookahead_m` along the plan from the plan point nearest the robot, in the robot
    frame (x forward, y left); the plan's end when it is shorter; the robot's own position when
    the plan is empty."""
    x, y, yaw = pose_xyyaw
    if len(plan_xy) == 0:
        return np.zeros(2)
    pts = plan_xy[:, :2]
    nearest = int(np.argmin((pts[:, 0] - x) ** 2 + (pts[:, 1] - y) ** 2))
    rest = pts[nearest:]
    seg = np.hypot(*np.diff(rest, axis=0).T) if len(rest) > 1 else np.zeros(0)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    if cum[-1] <= lookahead_m:
        goal = rest[-1]
    else:
        k = int(np.searchsorted(cum, lookahead_m, side="right")) - 1
        a = (lookahead_m - cum[k]) / seg[k] if seg[k] > 0 else 0.0
        goal = rest[k] + a * (rest[k + 1] - rest[k])
    dx, dy = goal[0] - x, goal[1] - y
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([c * dx + s * dy, -s * dx + c * dy])
