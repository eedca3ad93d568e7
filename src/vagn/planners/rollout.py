"""Vectorized pieces shared by the planner models: footprint outline costs of many poses."""

from __future__ import annotations

import numpy as np

from vagn.planners.costmap import LETHAL, Grid

F64 = np.float64


def outline_max(
    grid: Grid,
    costs: np.ndarray,
    fx: np.ndarray,
    fy: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    th: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """CostmapModel::footprintCost for P poses, each with its own polygon (P × V vertices `fx`,
    `fy` in the robot frame): (max cost over the outline cells, valid).

    A pose is invalid when its centre or a vertex is off the map, or an outline cell is 254/255.
    Edges v_i → v_i+1 and v_last → v_0 are walked with base_local_planner's integer Bresenham,
    in closed form: the k-th cell of an edge is k steps along its major axis and
    floor((major//2 + k·minor) / major) steps along its minor axis. Edges are sorted by length,
    so that step k only touches the edges that have a k-th cell.
    """
    count, nv = fx.shape
    c, s = np.cos(th)[:, None], np.sin(th)[:, None]
    wx = x[:, None] + (fx * c - fy * s)
    wy = y[:, None] + (fx * s + fy * c)
    mx, my, on_map = grid.world_to_map_many(wx, wy)
    valid = on_map.all(axis=1) & grid.world_to_map_many(x, y)[2]
    rows = np.flatnonzero(valid)
    x0, y0 = mx[rows], my[rows]
    x1, y1 = np.roll(x0, -1, axis=1).ravel(), np.roll(y0, -1, axis=1).ravel()
    x0, y0 = x0.ravel(), y0.ravel()
    dx, dy = np.abs(x1 - x0), np.abs(y1 - y0)
    width = grid.size_x
    # steps in flat cell index along the major and the minor axis (a row is `width` cells)
    sx, sy = np.where(x1 >= x0, 1, -1), np.where(y1 >= y0, width, -width)
    x_major = dx >= dy
    major = np.maximum(dx, dy)
    order = np.argsort(-major, kind="stable")  # longest edges first
    major, minor = major[order], np.minimum(dx, dy)[order]
    along, across = np.where(x_major, sx, sy)[order], np.where(x_major, sy, sx)[order]
    first = (y0 * width + x0)[order]
    half, divisor = major // 2, np.maximum(major, 1)
    flat = costs.ravel()
    line_max = flat[first].astype(np.int64)
    # edges with at least k + 1 cells, for every k
    live = np.searchsorted(-major, -np.arange(int(major.max(initial=0)) + 1), "right")
    for k in range(1, len(live)):
        n = live[k]
        index = first[:n] + k * along[:n] + (half[:n] + k * minor[:n]) // divisor[:n] * across[:n]
        np.maximum(line_max[:n], flat[index], out=line_max[:n])
    per_edge = np.empty_like(line_max)
    per_edge[order] = line_max
    worst = np.zeros(count, dtype=np.int64)
    worst[rows] = per_edge.reshape(-1, nv).max(axis=1)
    valid &= worst < LETHAL  # a 254 or 255 cell on the outline
    return worst.astype(F64), valid
