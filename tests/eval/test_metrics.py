"""The closed-loop metrics against hand-computed cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.sim.courses import straight_course
from vagn.eval.closed_loop import Trial
from vagn.eval.metrics import (
    arc_length_m,
    bin_clearances_m,
    clearance_by_context,
    demo_speed_at,
    footprint_clearance_m,
    footprint_clearances_m,
    hausdorff_m,
    hausdorff_where,
    mean_ci95,
    obstacle_contexts,
    path_progress_m,
    speed_difference_by_context,
    summarize,
    summarize_all,
    trial_metrics,
    wilson_interval,
)
from vagn.sim.course import Course

JACKAL = np.array([[-0.21, -0.165], [-0.21, 0.165], [0.21, 0.165], [0.21, -0.165]])


# ---------------------------------------------------------------------------------- Hausdorff
def test_hausdorff_of_two_polylines() -> None:
    a = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    b = np.array([[0.0, 1.0], [1.0, 1.0], [2.0, 3.0]])
    # a → b: 1, 1, √2 (from (2, 0) to (1, 1)); b → a: 1, 1, 3 (from (2, 3) to (2, 0))
    assert hausdorff_m(a, b) == pytest.approx(3.0)
    assert hausdorff_m(b, a) == pytest.approx(3.0)
    # one direction dominated by the other: a short trajectory inside a long one
    assert hausdorff_m(a[:1], a) == pytest.approx(2.0)
    assert hausdorff_m(a, a[::-1]) == 0.0
    assert math.isnan(hausdorff_m(a, np.zeros((0, 2))))


def test_hausdorff_names_the_demonstrated_sample_that_sets_it() -> None:
    demo = np.array([[0.0, 0.0], [2.0, 0.0], [4.0, 0.0]])
    # the trial strays to (1.8, 2.5): it sets the distance, and its nearest demo sample is (2, 0)
    strays = np.array([[0.0, 0.0], [1.8, 2.5], [2.0, 0.0], [3.0, 0.0], [4.0, 0.0]])
    assert hausdorff_where(strays, demo) == pytest.approx((math.hypot(0.2, 2.5), 1))
    # the trial cuts the demonstration short: the demo sample it never came near sets it
    assert hausdorff_where(demo[:2], demo) == pytest.approx((2.0, 2))
    assert hausdorff_where(demo, np.zeros((0, 2)))[1] == -1


# ---------------------------------------------------------------------------------- clearance
def test_footprint_to_circle_clearance() -> None:
    at_origin = np.array([[0.0, 0.0, 0.0]])
    # straight ahead: 1 − 0.21 (half length) − 0.2 (radius)
    assert footprint_clearance_m(at_origin, JACKAL, (1.0, 0.0), 0.2) == pytest.approx(0.59)
    # turned by 90°: the side faces the circle, 1 − 0.165 − 0.2
    turned = np.array([[0.0, 0.0, math.pi / 2]])
    assert footprint_clearance_m(turned, JACKAL, (1.0, 0.0), 0.2) == pytest.approx(0.635)
    # off the corner (0.21, 0.165): a 3-4-5 triangle of 0.5, minus the radius
    assert footprint_clearance_m(at_origin, JACKAL, (0.51, 0.565), 0.1) == pytest.approx(0.4)
    # the minimum over a trajectory
    traj = np.array([[0.0, 0.0, 0.0], [0.3, 0.0, 0.0], [0.1, 0.0, 0.0]])
    assert footprint_clearance_m(traj, JACKAL, (1.0, 0.0), 0.2) == pytest.approx(0.29)
    # overlap is negative: 1 − 0.7 − 0.21 − 0.2
    into = np.array([[0.7, 0.0, 0.0]])
    assert footprint_clearance_m(into, JACKAL, (1.0, 0.0), 0.2) == pytest.approx(-0.11)
    # a circle wholly inside the footprint: −(0.16 to the front edge) − 0.05
    assert footprint_clearance_m(at_origin, JACKAL, (0.05, 0.0), 0.05) == pytest.approx(-0.21)
    assert footprint_clearance_m(np.zeros((0, 3)), JACKAL, (1.0, 0.0), 0.2) == math.inf
    both = footprint_clearances_m(traj, JACKAL, np.array([[1.0, 0.0, 0.2], [0.0, 1.0, 0.1]]))
    assert both.shape == (3, 2)
    assert both[0] == pytest.approx([0.59, 1 - 0.165 - 0.1])


def _along(y: float, x0: float, x1: float) -> np.ndarray:
    xs = np.arange(x0, x1 + 1e-9, 0.05)
    return np.column_stack([xs, np.full_like(xs, y), np.zeros_like(xs)])


def test_clearance_per_obstacle_context_on_the_straight_course() -> None:
    course = straight_course()  # bins (2.5, 1.65) in GH and (6.2, 1.35) in CN, both r = 0.2
    poses = _along(0.8, 0.8, 7.4)  # the footprint's left side at y = 0.965
    assert obstacle_contexts(course) == ("GH", "CN")
    assert bin_clearances_m(poses, JACKAL, course) == pytest.approx([0.485, 0.185])
    assert clearance_by_context(poses, JACKAL, course) == pytest.approx(
        {"GH": 0.485, "CN": 0.185}
    )


def test_clearance_is_the_mean_over_a_context_bins() -> None:
    course = Course.from_yaml()  # GH holds the bins (4.5, 1.65) and (7.1, 1.35)
    poses = _along(0.8, 3.0, 8.0)
    assert obstacle_contexts(course) == ("GH", "GN", "CH", "CN")
    got = clearance_by_context(poses, JACKAL, course)
    assert set(got) == {"GH", "GN", "CH", "CN"}
    assert got["GH"] == pytest.approx((0.485 + 0.185) / 2)


# ---------------------------------------------------------------------------------- speed
def test_progress_along_a_path() -> None:
    path = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]])
    assert arc_length_m(path) == pytest.approx([0.0, 2.0, 4.0])
    pts = np.array([[2.5, 1.0], [1.0, -0.5], [3.0, -1.0], [-1.0, 0.0], [2.0, 5.0]])
    # the nearest path point: (2, 1) on the second leg, (1, 0), the corner, the ends
    assert path_progress_m(path, pts) == pytest.approx([3.0, 1.0, 2.0, 0.0, 4.0])


def test_demo_speed_is_interpolated_over_arc_length() -> None:
    # the demonstrator stands still at the start (two samples at s = 0), then speeds up
    xy = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    speed = np.array([0.0, 0.3, 1.0, 2.0])
    got = demo_speed_at(xy, speed, np.array([0.0, 0.5, 1.25, 2.0, 3.0]))
    assert got == pytest.approx([0.0, 0.5, 1.25, 2.0, 2.0])


def test_speed_difference_on_a_known_profile() -> None:
    # demonstrated: a straight line, sampled every 0.1 m, at speed 0.1·s
    xs = np.linspace(0.0, 10.0, 101)
    demo_xy = np.column_stack([xs, np.zeros_like(xs)])
    demo_speed = 0.1 * xs
    executed = np.array([[2.05, 0.3], [5.0, -0.2], [7.5, 0.0]])
    speeds = np.array([0.5, -0.5, 0.5])  # speeds are magnitudes: −0.5 counts as 0.5
    contexts = np.array([0, 0, 1])
    got = speed_difference_by_context(executed, speeds, contexts, demo_xy, demo_speed,
                                      ("A", "B", "C"))
    # demonstrated at the same progress: 0.205, 0.5, 0.75
    assert got["A"] == pytest.approx((0.295 + 0.0) / 2)
    assert got["B"] == pytest.approx(0.25)
    assert math.isnan(got["C"])


# ---------------------------------------------------------------------------------- trials
def _trial(poses: np.ndarray, speeds: np.ndarray, course: Course, outcome: str = "goal",
           method: str = "m", seed: int = 0) -> Trial:
    n = len(poses)
    return Trial(
        method=method, seed=seed, outcome=outcome, context_names=course.context_names,
        times_s=np.arange(n) * 0.05, poses=poses,
        velocities=np.column_stack([speeds, np.zeros(n)]),
        commands=np.column_stack([speeds, np.zeros(n)]),
        contexts=course.context_at(poses[:, :2]), active_sets=("default",) * n,
    )


def test_trial_metrics_against_hand_computed_values() -> None:
    course = straight_course()
    demo_poses = _along(1.5, 0.8, 7.4)
    demo = _trial(demo_poses, np.full(len(demo_poses), 0.5), course, method="demonstration")
    executed = _along(0.8, 0.8, 7.4)  # the same line, 0.7 m to the right, at 0.4 m/s
    trial = _trial(executed, np.full(len(executed), 0.4), course)
    m = trial_metrics(trial, demo, course, JACKAL)
    assert m.success and m.outcome == "goal"
    assert m.hausdorff_m == pytest.approx(0.7)
    assert m.clearance_m == pytest.approx({"GH": 0.485, "CN": 0.185})
    assert set(m.speed_diff_mps) == set(course.context_names)
    assert all(v == pytest.approx(0.1) for v in m.speed_diff_mps.values())
    assert m.duration_s == pytest.approx(0.05 * (len(executed) - 1))
    assert m.path_length_m == pytest.approx(6.6)
    row = m.row()
    assert row["hausdorff_context"] == m.hausdorff_context and "hausdorff_context" not in m.values()
    assert row["clearance_m.GH"] == pytest.approx(0.485)
    assert row["speed_diff_mps.CO"] == pytest.approx(0.1)
    # the demonstration against itself
    same = trial_metrics(demo, demo, course, JACKAL)
    assert same.hausdorff_m == 0.0
    assert all(v == pytest.approx(0.0) for v in same.speed_diff_mps.values())


def test_the_context_where_the_hausdorff_distance_is_set() -> None:
    course = straight_course()  # GH: x in [1.5, 3.5]; CN: [5.2, 7.2]
    demo_poses = _along(1.5, 0.8, 7.4)
    demo = _trial(demo_poses, np.full(len(demo_poses), 0.5), course)

    def detour(at_x: float, seed: int) -> Trial:
        poses = demo_poses.copy()
        poses[:, 1] += 0.6 * np.exp(-(((poses[:, 0] - at_x) / 0.3) ** 2))
        return _trial(poses, np.full(len(poses), 0.5), course, seed=seed)

    runs = [detour(2.5, 1), detour(6.2, 2), detour(2.4, 3)]
    metrics = [trial_metrics(t, demo, course, JACKAL) for t in runs]
    assert [m.hausdorff_context for m in metrics] == ["GH", "CN", "GH"]
    assert all(m.hausdorff_m == pytest.approx(0.6, abs=1e-3) for m in metrics)
    assert summarize(metrics).hausdorff_contexts == {"GH": 2, "CN": 1}
    failed = _trial(_along(0.4, 0.8, 3.0), np.full(45, 0.5), course, "timeout", seed=4)
    with_failure = [*metrics, trial_metrics(failed, demo, course, JACKAL)]
    assert summarize(with_failure).hausdorff_contexts == {"GH": 2, "CN": 1}  # successes only


def test_summary_averages_successful_trials_only() -> None:
    course = straight_course()
    demo_poses = _along(1.5, 0.8, 7.4)
    demo = _trial(demo_poses, np.full(len(demo_poses), 0.5), course)
    runs = [
        _trial(_along(1.0, 0.8, 7.4), np.full(len(demo_poses), 0.5), course, seed=1),
        _trial(_along(1.2, 0.8, 7.4), np.full(len(demo_poses), 0.5), course, seed=2),
        _trial(_along(0.4, 0.8, 3.0), np.full(45, 0.5), course, "timeout", seed=3),
    ]
    metrics = [trial_metrics(t, demo, course, JACKAL) for t in runs]
    s = summarize(metrics)
    assert (s.method, s.n_trials, s.n_success) == ("m", 3, 2)
    assert s.success_rate == pytest.approx(2 / 3)
    assert s.mean["hausdorff_m"] == pytest.approx((0.5 + 0.3) / 2)
    assert s.std["hausdorff_m"] == pytest.approx(np.std([0.5, 0.3], ddof=1))
    assert s.row()["success_rate"] == pytest.approx(2 / 3)
    # two values: t(0.975, 1) = 12.706; the half-width is t · std / sqrt(2)
    assert s.ci95["hausdorff_m"] == pytest.approx(12.7062 * np.std([0.5, 0.3], ddof=1)
                                                  / math.sqrt(2), rel=1e-4)
    assert s.row()["hausdorff_m.ci95"] == s.ci95["hausdorff_m"]
    assert s.success_ci95 == wilson_interval(2, 3)
    one = summarize(metrics[:1])
    assert one.mean["hausdorff_m"] == pytest.approx(0.5) and math.isnan(one.std["hausdorff_m"])
    assert math.isnan(one.ci95["hausdorff_m"])
    none = summarize(metrics[2:])
    assert none.success_rate == 0.0 and math.isnan(none.mean["hausdorff_m"])
    assert list(summarize_all(metrics)) == ["m"]


def test_metrics_are_keyed_by_the_courses_own_contexts() -> None:
    from tests.sim.courses import straight_course_dict

    data = straight_course_dict()
    names = {"GO": "lawn_open", "CO": "hall_open", "GH": "lawn_near_cones",
             "CN": "hall_near_boxes"}
    data["contexts"]["names"] = [names[n] for n in data["contexts"]["names"]]
    data["contexts"]["open"] = {t: names[c] for t, c in data["contexts"]["open"].items()}
    for region in data["contexts"]["regions"]:
        region["context"] = names[region["context"]]
    course = Course.from_dict(data)
    demo_poses = _along(1.5, 0.8, 7.4)
    demo = _trial(demo_poses, np.full(len(demo_poses), 0.5), course, method="demonstration")
    executed = _along(0.8, 0.8, 7.4)
    m = trial_metrics(_trial(executed, np.full(len(executed), 0.4), course), demo, course, JACKAL)
    # the same figures as on the straight course's GH and CN, under the course's own names
    assert obstacle_contexts(course) == ("lawn_near_cones", "hall_near_boxes")
    assert m.clearance_m == pytest.approx({"lawn_near_cones": 0.485, "hall_near_boxes": 0.185})
    assert set(m.speed_diff_mps) == set(names.values())
    assert all(v == pytest.approx(0.1) for v in m.speed_diff_mps.values())


def test_the_confidence_interval_of_a_mean_against_a_table_value() -> None:
    # 20 values 0, 1, ..., 19: std = 5.9161; t(0.975, 19) = 2.0930 (a t table)
    values = np.arange(20, dtype=np.float64)
    assert mean_ci95(values) == pytest.approx(2.0930 * 5.9161 / math.sqrt(20), rel=1e-4)
    assert math.isnan(mean_ci95(values[:1]))


def test_wilson_interval_against_hand_computed_values() -> None:
    # 20 of 20: the lower end is n / (n + z²) = 20 / 23.8415, the upper end 1 (not 1 ± 0 as
    # the normal approximation would say)
    lo, hi = wilson_interval(20, 20)
    assert lo == pytest.approx(20 / (20 + 1.959964 ** 2), rel=1e-6) and hi == 1.0
    # 10 of 20: symmetric about 0.5, half-width z·sqrt(0.25/20 + z²/1600) / (1 + z²/20)
    z = 1.959964
    half = z * math.sqrt(0.25 / 20 + z * z / 1600) / (1 + z * z / 20)
    assert wilson_interval(10, 20) == pytest.approx((0.5 - half, 0.5 + half), rel=1e-6)
    assert wilson_interval(0, 20)[0] == 0.0
    assert all(math.isnan(v) for v in wilson_interval(0, 0))
