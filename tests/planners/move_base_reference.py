"""Slow, obvious references for move_base's recovery behaviours (ROS Noetic's
clear_costmap_recovery, rotate_recovery and CostmapModel), one cell, angle or pass at a time."""

from __future__ import annotations

import math

import numpy as np

from vagn.planners.costmap import Grid, bresenham, oriented_footprint
from vagn.planners.goal_functions import shortest_angular_distance
from vagn.planners.recovery import RotateRecovery


def clear_area_reference(cells: np.ndarray, grid: Grid, x: float, y: float, reset: float,
                         invert: bool) -> np.ndarray:
    """ClearCostmapRecovery::clearMap + CostmapLayer::clearArea, cell by cell."""
    out = cells.copy()
    sx, sy = x - reset / 2, y - reset / 2
    ex, ey = sx + reset, sy + reset
    start_x = int((sx - grid.origin_x) / grid.resolution)  # worldToMapNoBounds: (int) casts
    start_y = int((sy - grid.origin_y) / grid.resolution)
    end_x = int((ex - grid.origin_x) / grid.resolution)
    end_y = int((ey - grid.origin_y) / grid.resolution)
    for cx in range(grid.size_x):
        xrange = start_x < cx < end_x
        for cy in range(grid.size_y):
            if (xrange and start_y < cy < end_y) != invert:
                continue
            out[cy, cx] = False  # NO_INFORMATION in the layer: free in the master grid
    return out


def sweep_blocked_reference(cells: np.ndarray, grid: Grid, x: float, y: float, start: float,
                            sweep: float, gran: float, footprint: np.ndarray) -> bool:
    """RotateRecovery's check with CostmapModel::footprintCost, one angle and edge at a time."""
    if grid.world_to_map(x, y) is None:
        return True
    angle = 0.0
    while angle < sweep:
        poly = oriented_footprint(footprint, x, y, start + angle)
        verts = [grid.world_to_map(float(px), float(py)) for px, py in poly]
        if any(v is None for v in verts):
            return True
        for i in range(len(verts)):
            a, b = verts[i], verts[(i + 1) % len(verts)]
            assert a is not None and b is not None
            if any(cells[cy, cx] for cx, cy in bresenham(a[0], a[1], b[0], b[1])):
                return True
        angle += gran
    return False


def rotation_reference(b: RotateRecovery, yaw0: float, dt: float) -> list[float]:
    """rotate_recovery.cpp's loop in free space, one pass per `dt`, the robot turning at
    the commanded rate: the commands it publishes."""
    start = current = yaw = yaw0
    got_180 = False
    out = []
    while not got_180 or abs(shortest_angular_distance(current, start)) > b.yaw_goal_tolerance:
        current = yaw
        if not got_180:
            to_180 = abs(shortest_angular_distance(current, start + math.pi))
            left = math.pi + to_180
            got_180 = to_180 < b.yaw_goal_tolerance
        else:
            left = abs(shortest_angular_distance(current, start))
        w = min(max(math.sqrt(2 * b.acc_lim_theta * left), b.min_in_place_vel_theta),
                b.max_vel_theta)
        out.append(w)
        yaw += w * dt
    return out
