"""base_local_planner's MapGrid: path- and goal-distance grids over the local costmap.

Distances are 4-connected hop counts in cells from the seeds. A cell of cost 253, 254 or 255
(unless marked `within_robot`) gets N = size_x·size_y when first reached and is not expanded;
cells never reached keep N + 1. ROS runs a FIFO breadth-first search; with unit steps that is
exactly a level-by-level wavefront, which is what `propagate` computes with whole-array steps.
Arrays are indexed [my, mx].
"""

from __future__ import annotations

import math

import numpy as np

from vagn.planners.costmap import INSCRIBED, NO_INFORMATION, Grid


def adjust_plan_resolution(plan_xy: np.ndarray, resolution: float) -> np.ndarray:
    """MapGrid::adjustPlanResolution: fill every gap longer than one cell with
    ceil(d/res) − 1 equally spaced points."""
    if len(plan_xy) == 0:
        return np.zeros((0, 2))
    out = [plan_xy[0]]
    last_x, last_y = float(plan_xy[0][0]), float(plan_xy[0][1])
    min_sq = resolution * resolution
    for px, py in plan_xy[1:, :2]:
        px, py = float(px), float(py)
        sq = (px - last_x) * (px - last_x) + (py - last_y) * (py - last_y)
        if sq > min_sq:
            steps = math.ceil(math.sqrt(sq) / resolution)
            dx, dy = (px - last_x) / steps, (py - last_y) / steps
            out.extend((last_x + j * dx, last_y + j * dy) for j in range(1, steps))
        out.append((px, py))
        last_x, last_y = px, py
    return np.asarray([(float(p[0]), float(p[1])) for p in out])


def plan_seed_cells(grid: Grid, costs: np.ndarray, plan_xy: np.ndarray) -> list[tuple[int, int]]:
    """The cells of the first run of plan points that are on the map and not unknown (255)."""
    adjusted = adjust_plan_resolution(plan_xy, grid.resolution)
    cells: list[tuple[int, int]] = []
    started = False
    for px, py in adjusted:
        cell = grid.world_to_map(float(px), float(py))
        if cell is not None and costs[cell[1], cell[0]] != NO_INFORMATION:
            cells.append(cell)
            started = True
        elif started:
            break
    return cells


def propagate(
    costs: np.ndarray, seeds: list[tuple[int, int]], within_robot: np.ndarray | None = None
) -> np.ndarray:
    """MapGrid::computeTargetDistance from `seeds` (all at 0): an int64 grid [my, mx]."""
    size_y, size_x = costs.shape
    n = size_x * size_y
    dist = np.full(costs.shape, n + 1, dtype=np.int64)
    if not seeds:
        return dist
    blocked = costs >= INSCRIBED
    if within_robot is not None:
        blocked &= ~within_robot
    visited = np.zeros(costs.shape, dtype=bool)
    xs = np.array([c[0] for c in seeds])
    ys = np.array([c[1] for c in seeds])
    visited[ys, xs] = True
    dist[ys, xs] = 0
    frontier = visited.copy()
    level = 0
    while frontier.any():
        ring = np.zeros_like(frontier)
        ring[:, :-1] |= frontier[:, 1:]
        ring[:, 1:] |= frontier[:, :-1]
        ring[:-1, :] |= frontier[1:, :]
        ring[1:, :] |= frontier[:-1, :]
        ring &= ~visited
        visited |= ring
        level += 1
        dist[ring & blocked] = n
        frontier = ring & ~blocked
        dist[frontier] = level
    return dist


def path_and_goal_grids(
    grid: Grid, costs: np.ndarray, plan_xy: np.ndarray, within_robot: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(path grid, goal grid): the path grid is seeded with the first run of plan cells, the goal
    grid with the last cell of that run (where the plan leaves the map, or its end)."""
    seeds = plan_seed_cells(grid, costs, plan_xy)
    path = propagate(costs, seeds, within_robot)
    goal = propagate(costs, seeds[-1:], None)
    return path, goal
