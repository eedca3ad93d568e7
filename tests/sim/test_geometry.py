from __future__ import annotations

import math

import numpy as np
import pytest

from vagn.sim.geometry import circle_clearance, collides, footprint_at, wall_clearance

JACKAL = np.array([[-0.21, -0.165], [-0.21, 0.165], [0.21, 0.165], [0.21, -0.165]])


def _boundary_points(polygon: np.ndarray, n: int = 400) -> np.ndarray:
    """The slow, obvious reference: the polygon's outline sampled densely."""
    pts = []
    for a, b in zip(polygon, np.roll(polygon, -1, axis=0)):
        t = np.linspace(0.0, 1.0, n)[:, None]
        pts.append(a + t * (b - a))
    return np.concatenate(pts)


def test_clearance_to_a_bin_ahead_and_beside() -> None:
    circles = np.array([[1.0, 0.0, 0.2], [0.0, 1.0, 0.3]])
    c = circle_clearance(np.zeros((1, 3)), JACKAL, circles)[0]
    assert c == pytest.approx([1.0 - 0.21 - 0.2, 1.0 - 0.165 - 0.3])
    # turned by 90°, the long side faces the other way
    c = circle_clearance(np.array([[0.0, 0.0, math.pi / 2]]), JACKAL, circles)[0]
    assert c == pytest.approx([1.0 - 0.165 - 0.2, 1.0 - 0.21 - 0.3])


def test_clearance_is_negative_when_overlapping_or_inside() -> None:
    circles = np.array([[0.3, 0.0, 0.2], [0.0, 0.0, 0.05]])
    c = circle_clearance(np.zeros((1, 3)), JACKAL, circles)[0]
    assert c[0] == pytest.approx(0.09 - 0.2)
    assert c[1] < 0


def test_clearance_matches_a_sampled_reference() -> None:
    rng = np.random.default_rng(4)
    poses = np.column_stack([rng.uniform(-2, 2, 30), rng.uniform(-2, 2, 30),
                             rng.uniform(-np.pi, np.pi, 30)])
    circles = np.column_stack([rng.uniform(-3, 3, 7), rng.uniform(-3, 3, 7),
                               rng.uniform(0.1, 0.4, 7)])
    fast = circle_clearance(poses, JACKAL, circles)
    feet = footprint_at(poses, JACKAL)
    for n in range(len(poses)):
        outline = _boundary_points(feet[n])
        for k, (x, y, r) in enumerate(circles):
            ref = np.hypot(outline[:, 0] - x, outline[:, 1] - y).min() - r
            if fast[n, k] >= 0:  # outside: distance to the outline
                assert fast[n, k] == pytest.approx(ref, abs=2e-3)


def test_walls_and_collisions() -> None:
    walls = np.array([[-1.0, 0.5, 1.0, 0.5], [2.0, -1.0, 2.0, 1.0]])
    assert wall_clearance(np.zeros((1, 3)), JACKAL, walls)[0] == pytest.approx(0.5 - 0.165)
    assert wall_clearance(np.array([[1.7, 0.0, 0.0]]), JACKAL, walls)[0] == pytest.approx(
        0.3 - 0.21)
    touching = np.array([[0.0, 0.4, 0.0]])
    assert wall_clearance(touching, JACKAL, walls)[0] == 0.0
    assert collides(touching[0], JACKAL, np.zeros((0, 3)), walls)
    assert not collides(np.zeros(3), JACKAL, np.zeros((0, 3)), walls)
    # a wall end poking into the footprint without crossing an edge counts
    stub = np.array([[0.0, 0.0, 0.0, 0.05]])
    assert collides(np.zeros(3), JACKAL, np.zeros((0, 3)), stub)
    assert collides(np.zeros(3), JACKAL, np.array([[0.3, 0.0, 0.1]]), np.zeros((0, 4)))
