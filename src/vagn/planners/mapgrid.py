"""base_local_planner's MapGrid: path- and goal-distance grids over the local costmap.

Distances are 4-connected hop counts in cells from the seeds. A cell of cost 253, 254 or 255
(unless marked `within_robot`) gets N = size_x·size_y when first reached and is not expanded;
cells never reached keep N + 1. ROS runs a FIFO breadth-first search, and so does `propagate`
(compiled with numba: the replay builds these grids for every step and inflation radius); with
unit steps that is exactly a level-by-level wavefront, which the tests' reference computes with
whole-array steps. Arrays are indexed [my, mx].
"""

from __future__ import annotations

import numba
import numpy as np

from vagn.planners.costmap import INSCRIBED, NO_INFORMATION, Grid


def adjust_plan_resolution(plan_xy: np.ndarray, resolution: float) -> np.ndarray:
    """MapGrid::adjustPlanResolution: fill every gap longer than one cell with
    ceil(d/res) − 1 equally spaced points."""
    if len(plan_xy) == 0:
        return np.zeros((0, 2))
    pts = np.asarray(plan_xy, dtype=np.float64)[:, :2]
    delta = np.diff(pts, axis=0)
    sq = delta[:, 0] * delta[:, 0] + delta[:, 1] * delta[:, 1]
    steps = np.where(sq > resolution * resolution,
                     np.ceil(np.sqrt(sq) / resolution), 1.0).astype(np.int64)
    # each gap contributes its start (j = 0) and its fill points (j = 1 .. steps − 1), in order:
    # last + j·(d / steps), as ROS computes them
    seg = np.repeat(np.arange(len(delta)), steps)
    j = np.arange(int(steps.sum())) - np.repeat(np.cumsum(steps) - steps, steps)
    step_xy = delta / steps[:, None]
    filled = pts[seg] + j[:, None] * step_xy[seg]
    filled[j == 0] = pts[seg[j == 0]]
    return np.concatenate([filled, pts[-1:]])


def plan_seed_cells(grid: Grid, costs: np.ndarray, plan_xy: np.ndarray) -> list[tuple[int, int]]:
    """The cells of the first run of plan points that are on the map and not unknown (255)."""
    adjusted = adjust_plan_resolution(plan_xy, grid.resolution)
    if len(adjusted) == 0:
        return []
    mx, my, valid = grid.world_to_map_many(adjusted[:, 0], adjusted[:, 1])
    good = valid & (costs[np.where(valid, my, 0), np.where(valid, mx, 0)] != NO_INFORMATION)
    if not good.any():
        return []
    first = int(np.argmax(good))
    bad_after = np.flatnonzero(~good[first:])
    end = first + int(bad_after[0]) if len(bad_after) else len(good)
    return list(zip(mx[first:end].tolist(), my[first:end].tolist()))


def propagate(
    costs: np.ndarray, seeds: list[tuple[int, int]], within_robot: np.ndarray | None = None
) -> np.ndarray:
    """MapGrid::computeTargetDistance from `seeds` (all at 0): an int64 grid [my, mx]."""
    size_y, size_x = costs.shape
    if not seeds:
        return np.full(costs.shape, size_x * size_y + 1, dtype=np.int64)
    blocked = costs >= INSCRIBED
    if within_robot is not None:
        blocked &= ~within_robot
    xs = np.array([c[0] for c in seeds], dtype=np.int64)
    ys = np.array([c[1] for c in seeds], dtype=np.int64)
    return _bfs(np.ascontiguousarray(blocked), xs, ys)


@numba.njit(cache=True, nogil=True)
def _bfs(blocked: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:  # pragma: no cover
    size_y, size_x = blocked.shape
    n = size_x * size_y
    flat_blocked = blocked.ravel()
    dist = np.full(n, n + 1, dtype=np.int64)
    queue = np.empty(n, dtype=np.int64)
    head = tail = 0
    for k in range(len(xs)):
        cell = ys[k] * size_x + xs[k]
        if dist[cell] != 0:
            dist[cell] = 0
            queue[tail] = cell
            tail += 1
    while head < tail:
        cell = queue[head]
        head += 1
        cx = cell % size_x
        d = dist[cell] + 1
        for k in range(4):
            if k == 0:
                if cx + 1 >= size_x:
                    continue
                nb = cell + 1
            elif k == 1:
                if cx == 0:
                    continue
                nb = cell - 1
            elif k == 2:
                nb = cell + size_x
                if nb >= n:
                    continue
            else:
                nb = cell - size_x
                if nb < 0:
                    continue
            if dist[nb] == n + 1:
                if flat_blocked[nb]:
                    dist[nb] = n
                else:
                    dist[nb] = d
                    queue[tail] = nb
                    tail += 1
    return dist.reshape(size_y, size_x)


def path_and_goal_grids(
    grid: Grid, costs: np.ndarray, plan_xy: np.ndarray, within_robot: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(path grid, goal grid): the path grid is seeded with the first run of plan cells, the goal
    grid with the last cell of that run (where the plan leaves the map, or its end)."""
    seeds = plan_seed_cells(grid, costs, plan_xy)
    path = propagate(costs, seeds, within_robot)
    goal = propagate(costs, seeds[-1:], None)
    return path, goal
