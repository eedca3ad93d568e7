"""base_local_planner's goal_functions: the global plan cut to the local costmap, and pruned."""

from __future__ import annotations

import math

import numpy as np

from vagn.planners.costmap import Grid
from vagn.planners.plan import clip_windows


def transform_global_plan(plan: np.ndarray, x: float, y: float, grid: Grid) -> np.ndarray:
    """transformGlobalPlan (plan already in the costmap frame): from the first pose within R of
    the robot up to and including the first one beyond R, R = half the costmap's larger side."""
    radius = max(grid.size_x * grid.resolution / 2.0, grid.size_y * grid.resolution / 2.0)
    first, last = clip_windows(plan[:, :2], np.array([[x, y]]), radius)
    return plan[first[0] : last[0] + 1]


def prune_plan(plan: np.ndarray, x: float, y: float) -> np.ndarray:
    """prunePlan: drop poses from the front until one is closer than 1 m (all, if none is)."""
    sq = (x - plan[:, 0]) * (x - plan[:, 0]) + (y - plan[:, 1]) * (y - plan[:, 1])
    near = np.flatnonzero(sq < 1.0)
    return plan[int(near[0]) :] if len(near) else plan[:0]


def sign(v: float) -> float:
    """base_local_planner's sign(): +1 for 0."""
    return -1.0 if v < 0.0 else 1.0


def shortest_angular_distance(from_rad: float, to_rad: float) -> float:
    """angles::shortest_angular_distance: to − from, wrapped into (−π, π]."""
    d = math.fmod(math.fmod(to_rad - from_rad, 2.0 * math.pi) + 2.0 * math.pi, 2.0 * math.pi)
    return d - 2.0 * math.pi if d > math.pi else d
