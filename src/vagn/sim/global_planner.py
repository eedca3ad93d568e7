"""The global planner: a shortest path on the course's static map, as move_base's navfn makes it.

The map is a grid over the course bounds (its walls, and its bins when the config says the
static map holds them); every cell gets the inflation layer's cost from its
exact distance to the nearest wall or bin (lethal within the padded footprint's inscribed radius,
decaying exponentially to `inflation_radius_m`), and navfn's cell weight `neutral_cost +
cost_factor × cost`. Dijkstra (scipy's csgraph) on the 8-connected grid gives the path, which is
then smoothed (navfn descends an interpolated potential, so its paths are not staircase-shaped)
and resampled at the grid resolution with headings along the path.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from vagn.config import GlobalPlannerConfig, RobotConfig
from vagn.errors import VagnError
from vagn.planners.costmap import footprint_radii, padded_footprint
from vagn.sim.course import Course
from vagn.sim.geometry import point_segment_distance


def obstacle_distance_m(course: Course, xy: np.ndarray, bins: bool = True) -> np.ndarray:
    """Distance (m) from each point (N×2) to the nearest wall (or bin surface, negative inside
    a bin, when `bins`)."""
    d = np.full(len(xy), np.inf)
    if len(course.wall_segments):
        d = np.minimum(d, point_segment_distance(xy, course.wall_segments).min(axis=1))
    if bins and len(course.circles):
        c = course.circles
        centre = np.hypot(xy[:, None, 0] - c[None, :, 0], xy[:, None, 1] - c[None, :, 1])
        d = np.minimum(d, (centre - c[None, :, 2]).min(axis=1))
    return d


def plan_global_path(
    course: Course,
    robot: RobotConfig,
    planner: GlobalPlannerConfig,
    start_xy: tuple[float, float] | None = None,
    goal_xy: tuple[float, float] | None = None,
) -> np.ndarray:
    """The global plan from start to goal (course defaults): M×3 (x, y, yaw) in the map frame."""
    sx, sy = start_xy if start_xy is not None else course.start[:2]
    gx, gy = goal_xy if goal_xy is not None else course.goal
    res = planner.resolution_m
    x0, y0, x1, y1 = course.bounds
    nx, ny = math.ceil((x1 - x0) / res), math.ceil((y1 - y0) / res)
    xs, ys = x0 + (np.arange(nx) + 0.5) * res, y0 + (np.arange(ny) + 0.5) * res
    cx, cy = np.meshgrid(xs, ys)  # row = y, column = x
    dist = obstacle_distance_m(
        course, np.stack([cx.ravel(), cy.ravel()], axis=1), bins=planner.include_obstacles
    )
    inscribed = footprint_radii(padded_footprint(np.asarray(robot.footprint), robot.footprint_padding_m))[0]
    cost = np.where(
        dist < planner.inflation_radius_m,
        np.floor(252.0 * np.exp(-planner.cost_scaling_factor * (dist - inscribed))),
        0.0,
    )
    free = dist > inscribed
    weight = planner.neutral_cost + planner.cost_factor * np.minimum(cost, 252.0)

    def cell(x: float, y: float, label: str) -> int:
        i, j = int((y - y0) / res), int((x - x0) / res)
        if not (0 <= i < ny and 0 <= j < nx) or not free[i * nx + j]:
            raise VagnError(
                f"{course.source}: the {label} ({x:.2f}, {y:.2f}) is not free for the robot's "
                f"footprint (closer than {inscribed:.2f} m to a wall or bin)"
            )
        return i * nx + j

    start, goal = cell(sx, sy, "start"), cell(gx, gy, "goal")
    graph = _grid_graph(free.reshape(ny, nx), weight.reshape(ny, nx))
    dist_to, pred = dijkstra(graph, indices=start, return_predecessors=True)
    if not np.isfinite(dist_to[goal]):
        raise VagnError(f"{course.source}: no collision-free path from the start to the goal")
    cells = [goal]
    while cells[-1] != start:
        cells.append(int(pred[cells[-1]]))
    cells.reverse()
    idx = np.asarray(cells)
    pts = np.stack([xs[idx % nx], ys[idx // nx]], axis=1)
    pts[0], pts[-1] = (sx, sy), (gx, gy)
    return _smooth_resample(pts, res)


def _grid_graph(free: np.ndarray, weight: np.ndarray) -> csr_matrix:
    """8-connected graph between free cells; an edge costs its length × the mean cell weight."""
    ny, nx = free.shape
    index = np.arange(ny * nx).reshape(ny, nx)
    rows, cols, vals = [], [], []
    for di, dj in ((0, 1), (1, 0), (1, 1), (1, -1)):
        a = index[max(0, -di): ny - max(0, di), max(0, -dj): nx - max(0, dj)]
        b = index[max(0, di): ny + min(0, di) or None, max(0, dj): nx + min(0, dj) or None]
        a, b = a.ravel(), b.ravel()
        ok = free.ravel()[a] & free.ravel()[b]
        a, b = a[ok], b[ok]
        w = math.hypot(di, dj) * 0.5 * (weight.ravel()[a] + weight.ravel()[b])
        rows += [a, b]
        cols += [b, a]
        vals += [w, w]
    return csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
        shape=(ny * nx, ny * nx),
    )


def _smooth_resample(pts: np.ndarray, spacing_m: float) -> np.ndarray:
    """Smooth a staircase grid path, resample it every `spacing_m`, and add headings."""
    smooth = gaussian_filter1d(pts, sigma=3.0, axis=0, mode="nearest")
    smooth[0], smooth[-1] = pts[0], pts[-1]
    seg = np.hypot(*np.diff(smooth, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(2, int(s[-1] / spacing_m) + 1)
    si = np.linspace(0.0, s[-1], n)
    xy = np.stack([np.interp(si, s, smooth[:, 0]), np.interp(si, s, smooth[:, 1])], axis=1)
    d = np.gradient(xy, axis=0)
    yaw = np.arctan2(d[:, 1], d[:, 0])
    return np.column_stack([xy, yaw])
