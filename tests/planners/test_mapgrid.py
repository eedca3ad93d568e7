"""The compiled breadth-first search against the obvious whole-array wavefront."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vagn.planners.costmap import INSCRIBED, NO_INFORMATION, Grid
from vagn.planners.mapgrid import adjust_plan_resolution, plan_seed_cells, propagate


def wavefront_reference(
    costs: np.ndarray, seeds: list[tuple[int, int]], within_robot: np.ndarray | None = None
) -> np.ndarray:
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


@pytest.mark.parametrize("seed", range(12))
def test_bfs_equals_the_wavefront(seed: int) -> None:
    rng = np.random.default_rng(seed)
    h, w = rng.integers(3, 40, 2)
    costs = np.where(rng.random((h, w)) < 0.3, rng.choice([253, 254, 255], (h, w)),
                     rng.integers(0, 253, (h, w))).astype(np.uint8)
    seeds = [(int(rng.integers(w)), int(rng.integers(h))) for _ in range(rng.integers(0, 6))]
    within = rng.random((h, w)) < 0.1 if seed % 2 else None
    np.testing.assert_array_equal(propagate(costs, seeds, within),
                                  wavefront_reference(costs, seeds, within))


def adjust_plan_resolution_reference(plan_xy: np.ndarray, resolution: float) -> np.ndarray:
    """MapGrid::adjustPlanResolution, one point at a time."""
    out = [tuple(plan_xy[0])]
    last_x, last_y = float(plan_xy[0][0]), float(plan_xy[0][1])
    for px, py in plan_xy[1:, :2]:
        px, py = float(px), float(py)
        sq = (px - last_x) * (px - last_x) + (py - last_y) * (py - last_y)
        if sq > resolution * resolution:
            steps = math.ceil(math.sqrt(sq) / resolution)
            dx, dy = (px - last_x) / steps, (py - last_y) / steps
            out.extend((last_x + j * dx, last_y + j * dy) for j in range(1, steps))
        out.append((px, py))
        last_x, last_y = px, py
    return np.asarray(out, dtype=np.float64)


def plan_seed_cells_reference(grid: Grid, costs: np.ndarray, plan_xy: np.ndarray) -> list:
    cells, started = [], False
    for px, py in adjust_plan_resolution_reference(plan_xy, grid.resolution):
        cell = grid.world_to_map(float(px), float(py))
        if cell is not None and costs[cell[1], cell[0]] != NO_INFORMATION:
            cells.append(cell)
            started = True
        elif started:
            break
    return cells


@pytest.mark.parametrize("seed", range(20))
def test_vectorized_plan_seeding_equals_the_loop(seed: int) -> None:
    rng = np.random.default_rng(seed)
    plan = np.cumsum(rng.normal(0.0, 0.08, (int(rng.integers(1, 60)), 2)), axis=0) + 1.0
    if seed % 4 == 0:
        plan = np.repeat(plan, 2, axis=0)  # repeated points
    np.testing.assert_array_equal(adjust_plan_resolution(plan, 0.05),
                                  adjust_plan_resolution_reference(plan, 0.05))
    grid = Grid(40, 40, 0.05, float(rng.uniform(-0.5, 1.0)), float(rng.uniform(-0.5, 1.0)))
    costs = np.where(rng.random((40, 40)) < 0.2, NO_INFORMATION, 0).astype(np.uint8)
    assert plan_seed_cells(grid, costs, plan) == plan_seed_cells_reference(grid, costs, plan)
