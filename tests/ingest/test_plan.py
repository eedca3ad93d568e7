from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vagn.ingest.plan import clip_windows, local_goals, pruned_starts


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
    return np.asarray(kept).reshape(-1, 2)


def local_goal_reference(
    window: np.ndarray, pose: tuple[float, float, float], lookahead: float
) -> np.ndarray:
    """Walk the window from its point nearest the robot, one segment at a time."""
    x, y, yaw = pose
    if len(window) == 0:
        return np.zeros(2)
    i = min(range(len(window)), key=lambda j: (window[j, 0] - x) ** 2 + (window[j, 1] - y) ** 2)
    left = lookahead
    goal = window[-1]
    while i + 1 < len(window):
        seg = math.hypot(*(window[i + 1] - window[i]))
        if seg >= left and seg > 0:
            goal = window[i] + (left / seg) * (window[i + 1] - window[i])
            break
        left -= seg
        i += 1
    dx, dy = goal[0] - x, goal[1] - y
    return np.array(
        [math.cos(yaw) * dx + math.sin(yaw) * dy, -math.sin(yaw) * dx + math.cos(yaw) * dy]
    )


coords = st.floats(-10, 10, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(
    st.lists(st.tuples(coords, coords), max_size=40),
    st.lists(st.tuples(coords, coords, st.floats(-3.2, 3.2)), min_size=1, max_size=5),
    st.floats(0.5, 6.0),
    st.floats(0.1, 3.0),
)
def test_windows_and_goals_match_the_references(
    pts: list[tuple[float, float]],
    robots: list[tuple[float, float, float]],
    r: float,
    lookahead: float,
) -> None:
    plan = np.array(pts, dtype=np.float64).reshape(-1, 2)
    poses = np.array(robots)
    first, last = clip_windows(plan, poses[:, :2], r)
    goals = local_goals(plan, first, last, poses, lookahead)
    for k, (x, y, yaw) in enumerate(robots):
        want = transform_global_plan_reference(plan, (x, y), r)
        np.testing.assert_array_equal(plan[first[k] : last[k] + 1], want)
        np.testing.assert_allclose(
            goals[k], local_goal_reference(want, (x, y, yaw), lookahead), atol=1e-9
        )


def test_clip_keeps_the_first_point_beyond_the_radius() -> None:
    plan = np.column_stack([np.arange(-8.0, 9.0), np.zeros(17)])
    first, last = clip_windows(plan, np.zeros((1, 2)), 5.0)
    assert plan[first[0], 0] == -5.0 and plan[last[0], 0] == 6.0


def test_local_goal_one_metre_ahead_in_robot_frame() -> None:
    xs = np.linspace(0.0, 5.0, 101)
    plan = np.column_stack([xs, np.zeros_like(xs)])
    poses = np.array([[1.0, 0.5, math.pi / 2], [4.8, 0.0, 0.0]])
    first, last = clip_windows(plan, poses[:, :2], 5.0)
    goals = local_goals(plan, first, last, poses, 1.0)
    # facing +y at (1, 0.5): the goal (2, 0) is 1 m to the right and 0.5 m behind
    assert goals[0] == pytest.approx([-0.5, -1.0])
    assert goals[1] == pytest.approx([0.2, 0.0])  # near the end: the plan's last point
    first, last = clip_windows(plan, np.array([[50.0, 0.0]]), 5.0)
    assert last[0] < first[0]
    assert local_goals(plan, first, last, np.array([[50.0, 0.0, 0.0]]), 1.0) == pytest.approx(
        np.zeros((1, 2))
    )


def _u_plan() -> np.ndarray:
    """Out along y=0 for 8 m, round a half circle of radius 1.5, back along y=3."""
    out = np.column_stack([np.arange(0.0, 8.0, 0.05), np.zeros(160)])
    a = np.linspace(-np.pi / 2, np.pi / 2, 95)
    turn = np.column_stack([8.0 + 1.5 * np.cos(a), 1.5 + 1.5 * np.sin(a)])
    back = np.column_stack([np.arange(8.0, 0.0, -0.05), np.full(160, 3.0)])
    return np.concatenate([out, turn, back])


def test_pruning_history_keeps_the_driven_leg_out_of_the_window() -> None:
    plan = _u_plan()
    # the robot drives the plan, then is on the way back, 3 m from the leg it drove
    robots = plan[::10]
    starts = pruned_starts(plan, robots)
    assert np.all(np.diff(starts) >= 0)
    back = robots[:, 1] > 2.9
    first, _ = clip_windows(plan, robots, 5.0, starts)
    assert np.all(plan[first[back], 1] > 2.0)  # the window starts on the leg back
    # without the history, transformGlobalPlan alone starts on the first leg
    first_only, _ = clip_windows(plan, robots, 5.0)
    assert np.any(plan[first_only[back], 1] < 1.0)


def test_pruning_keeps_its_start_while_the_robot_strays() -> None:
    plan = _u_plan()
    robots = np.array([[2.0, 0.0], [4.0, 1.4], [5.0, 0.0]])  # 1.4 m off the plan, then back
    assert list(pruned_starts(plan, robots)) == [21, 21, 81]
    assert list(pruned_starts(plan, robots[2:], start=100)) == [100]  # never backwards
