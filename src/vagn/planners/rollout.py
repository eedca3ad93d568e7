"""Vectorized pieces shared by the planner models: footprint outline costs of many poses."""

from __future__ import annotations

import numpy as np

from vagn.planners.costmap import LETHAL, NO_INFORMATION, Grid


def outline_costs(
    grid: Grid,
    costs: np.ndarray,
    footprint: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    theta: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """CostmapModel::footprintCost for P poses at once: (max outline cost, valid).

    The polygon is placed at each pose, each edge (last → first included) is walked with
    base_local_planner's integer Bresenham; a pose is invalid when a vertex is off the map or the
    outline crosses a lethal (254) or unknown (255) cell. 253 is allowed. The interior is not
    checked, as in ROS.
    """
    c, s = np.cos(theta)[:, None], np.sin(theta)[:, None]
    wx = x[:, None] + (footprint[None, :, 0] * c - footprint[None, :, 1] * s)
    wy = y[:, None] + (footprint[None, :, 0] * s + footprint[None, :, 1] * c)
    mx, my, on_map = grid.world_to_map_many(wx, wy)
    valid = on_map.all(axis=1)
    x0, y0 = np.where(on_map, mx, 0), np.where(on_map, my, 0)
    x1, y1 = np.roll(x0, -1, axis=1), np.roll(y0, -1, axis=1)
    dx, dy = np.abs(x1 - x0), np.abs(y1 - y0)
    step_x, step_y = np.where(x1 >= x0, 1, -1), np.where(y1 >= y0, 1, -1)
    x_major = dx >= dy
    den = np.where(x_major, dx, dy)
    num = den // 2
    numadd = np.where(x_major, dy, dx)
    # the major axis moves every step, the minor one when the numerator overflows
    x_always, y_always = np.where(x_major, step_x, 0), np.where(x_major, 0, step_y)
    x_over, y_over = np.where(x_major, 0, step_x), np.where(x_major, step_y, 0)
    cx, cy = x0.copy(), y0.copy()
    worst = np.zeros(x0.shape, dtype=np.int64)
    hit = np.zeros(len(x), dtype=bool)
    for k in range(int(den.max(initial=-1)) + 1):
        active = k <= den
        # edges that are done keep stepping past their end: clip, they are masked anyway
        cell = costs[np.clip(cy, 0, grid.size_y - 1), np.clip(cx, 0, grid.size_x - 1)].astype(
            np.int64
        )
        bad = active & ((cell == LETHAL) | (cell == NO_INFORMATION))
        hit |= bad.any(axis=1)
        worst = np.maximum(worst, np.where(active, cell, 0))
        num = num + numadd
        over = num >= den
        num = np.where(over, num - den, num)
        cx = cx + x_always + np.where(over, x_over, 0)
        cy = cy + y_always + np.where(over, y_over, 0)
    valid &= ~hit
    return worst.max(axis=1).astype(np.float64), valid
