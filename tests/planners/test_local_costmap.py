"""The rolling-window obstacle layer: marking, clearing, footprint clearing, window shifts."""

from __future__ import annotations

import math

import numpy as np

from vagn.planners.costmap import inflate
from vagn.planners.local_costmap import RollingObstacleLayer, _raytrace

SQUARE = np.array([[-0.2, -0.2], [-0.2, 0.2], [0.2, 0.2], [0.2, -0.2]])


def layer(**kw: float) -> RollingObstacleLayer:
    return RollingObstacleLayer(4.0, 4.0, 0.05, **kw)  # type: ignore[arg-type]


def test_marks_only_returns_within_obstacle_range() -> None:
    lay = layer(obstacle_range_m=1.0, raytrace_range_m=3.0)
    pts = np.array([[0.8, 0.0, 0.2], [0.0, 1.2, 0.2], [0.5, 0.5, 3.0]])  # the last is too high
    w = lay.update((0.0, 0.0, 0.0), (0.0, 0.0, 0.2), pts, SQUARE)
    cells = {tuple(c) for c in np.argwhere(w.lethal)[:, ::-1]}
    assert cells == {w.grid.world_to_map(0.8, 0.0)}
    assert w.distance_cells[w.grid.world_to_map(0.8, 0.0)[::-1]] == 0.0


def test_obstacles_persist_until_a_ray_clears_them() -> None:
    lay = layer()
    w1 = lay.update((0.0, 0.0, 0.0), (0.0, 0.0, 0.2), np.array([[1.0, 0.0, 0.2]]), SQUARE)
    assert w1.lethal.sum() == 1
    # a later scan that sees nothing there keeps it (no ray passes through)...
    w2 = lay.update((0.0, 0.0, 0.0), (0.0, 0.0, 0.2), np.array([[0.0, 1.0, 0.2]]), SQUARE)
    assert w2.lethal.sum() == 2
    # ...until a return beyond it clears the cells on the way
    w3 = lay.update((0.0, 0.0, 0.0), (0.0, 0.0, 0.2), np.array([[1.5, 0.0, 0.2]]), SQUARE)
    assert not w3.lethal[w3.grid.world_to_map(1.0, 0.0)[::-1]]
    assert w3.lethal[w3.grid.world_to_map(1.5, 0.0)[::-1]]


def test_clearing_stops_at_raytrace_range() -> None:
    lay = layer(raytrace_range_m=0.5)
    lay.update((0.0, 0.0, 0.0), (0.0, 0.0, 0.2), np.array([[0.9, 0.0, 0.2]]), SQUARE)
    w = lay.update((0.0, 0.0, 0.0), (0.0, 0.0, 0.2), np.array([[1.8, 0.0, 0.2]]), SQUARE)
    assert w.lethal[w.grid.world_to_map(0.9, 0.0)[::-1]]  # 0.9 m is beyond the 0.5 m clearing


def test_the_footprint_is_cleared() -> None:
    lay = layer()
    w = lay.update((0.0, 0.0, 0.0), (0.0, 0.0, 0.2), np.array([[0.1, 0.05, 0.2]]), SQUARE)
    assert not w.lethal.any()


def test_the_window_follows_the_robot_in_whole_cells_and_keeps_the_overlap() -> None:
    lay = layer()
    lay.update((0.0, 0.0, 0.0), (0.0, 0.0, 0.2), np.array([[1.025, 0.525, 0.2]]), SQUARE)
    w = lay.update((0.73, -0.31, 0.0), (0.73, -0.31, 0.2), np.zeros((0, 3)), SQUARE)
    assert abs(w.grid.origin_x - (-2.0 + 0.7)) < 1e-9 and abs(w.grid.origin_y - (-2.0 - 0.3)) < 1e-9
    assert w.lethal[w.grid.world_to_map(1.025, 0.525)[::-1]]
    # the cell kept its world position: the grid geometry moved, the obstacle did not
    far = lay.update((10.0, 10.0, 0.0), (10.0, 10.0, 0.2), np.zeros((0, 3)), SQUARE)
    assert not far.lethal.any()


def test_single_scan_option_forgets_old_returns() -> None:
    lay = layer(single_scan=True)  # type: ignore[arg-type]
    lay.update((0.0, 0.0, 0.0), (0.0, 0.0, 0.2), np.array([[1.0, 0.0, 0.2]]), SQUARE)
    w = lay.update((0.0, 0.0, 0.0), (0.0, 0.0, 0.2), np.array([[0.0, 1.0, 0.2]]), SQUARE)
    assert w.lethal.sum() == 1


def test_raytrace_is_truncated_along_the_major_axis() -> None:
    cells = _raytrace(0, 0, 10, 3, 4)
    # at most 4 cells of Euclidean length: int(4/hypot(10, 3)·10) = 3 major steps
    assert cells[0] == (0, 0) and len(cells) == 4 and cells[-1][0] == 3
    assert _raytrace(0, 0, 3, 0, 10) == [(0, 0), (1, 0), (2, 0), (3, 0)]


def test_inflation_from_the_distance_map_equals_the_inflation_layer() -> None:
    from vagn.planners.replay import ReplayStep

    rng = np.random.default_rng(0)
    lay = layer()
    pts = np.column_stack([rng.uniform(-1.8, 1.8, (40, 2)), np.full(40, 0.2)])
    w = lay.update((0.0, 0.0, 0.0), (0.0, 0.0, 0.2), pts, SQUARE)
    step = ReplayStep(
        w,
        (0.0, 0.0, 0.0),
        (0.0, 0.0, 0.0),
        np.zeros((0, 3)),
        (0.0, 0.0),
        SQUARE,
        0.2,
        0.2 * math.sqrt(2),
    )
    master = np.where(w.lethal, 254, 0).astype(np.uint8)
    for radius in (0.0, 0.1, 0.19, 0.3, 0.5):
        np.testing.assert_array_equal(
            step.costs(radius, 10.0), inflate(master, 0.05, radius, 10.0, 0.2)
        )
