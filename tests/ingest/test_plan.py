from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vagn.ingest.plan import clip_plan, local_goal


def transform_global_plan_reference(
    plan: np.ndarray, robot: tuple[float, float], r: float
) -> np.ndarray:
    """base_local_planner::transformGlobalPlan's two loops, one point at a time."""
    sq_threshold = r * r
    i, sq = 0, 0.0
    while i < len(plan):
        sq = (robot[0] - plan[i, 0]) ** 2 + (robot[1] - plan[i, 1]) ** 2
        if sq <= sq_threshold:
            break
        i += 1
    kept = []
    while i < len(plan) and sq <= sq_threshold:
        kept.append(plan[i])
        sq = (robot[0] - plan[i, 0]) ** 2 + (robot[1] - plan[i, 1]) ** 2
        i += 1
    return np.asarray(kept).reshape(-1, 3)


coords = st.floats(-10, 10, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(coords, coords), max_size=40), coords, coords, st.floats(0.5, 6.0))
def test_clip_plan_matches_transform_global_plan(
    pts: list[tuple[float, float]], rx: float, ry: float, r: float
) -> None:
    plan = np.array([(x, y, 0.0) for x, y in pts]).reshape(-1, 3)
    np.testing.assert_array_equal(
        clip_plan(plan, (rx, ry), r), transform_global_plan_reference(plan, (rx, ry), r)
    )


def test_clip_keeps_the_first_point_beyond_the_radius() -> None:
    plan = np.column_stack([np.arange(-8.0, 9.0), np.zeros(17), np.zeros(17)])
    clipped = clip_plan(plan, (0.0, 0.0), 5.0)
    assert clipped[0, 0] == -5.0 and clipped[-1, 0] == 6.0


def test_local_goal_one_metre_ahead_in_robot_frame() -> None:
    xs = np.linspace(0.0, 5.0, 101)
    plan = np.column_stack([xs, np.zeros_like(xs), np.zeros_like(xs)])
    # robot at (1, 0.5) facing +y: the goal (2, 0) is 1 m to its right and 0.5 m behind
    goal = local_goal(plan, (1.0, 0.5, math.pi / 2), 1.0)
    assert goal == pytest.approx([-0.5, -1.0])
    # near the end the plan's last point is the goal
    assert local_goal(plan, (4.8, 0.0, 0.0), 1.0) == pytest.approx([0.2, 0.0])
    assert local_goal(plan[:0], (0.0, 0.0, 0.0), 1.0) == pytest.approx([0.0, 0.0])
