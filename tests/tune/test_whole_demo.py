"""The whole demonstration in closed loop (issue 21 step 3): the monotone progress, the lagged
chooser against the runtime policy, the clearance against a brute-force reference, and drives
of a small demo in the world rebuilt from its scans."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from tests.sim.courses import simulated_bag
from vagn.config import Config
from vagn.errors import VagnError
from vagn.eval.metrics import path_progress_m
from vagn.ingest import Demo, ingest
from vagn.runtime.policy import ContextPolicy, PolicySettings
from vagn.segment.segments import Segmentation
from vagn.sim.geometry import circle_clearance
from vagn.sim.rebuilt import RebuiltWorld, build_world
from vagn.sim.robot import RobotState
from vagn.sim.world import Observation
from vagn.tune.whole_demo import (
    DemoPath,
    LaggedContextChoice,
    ProgressTracker,
    WholeDemoDrive,
    _clearance,
    drive_whole_demo,
    policy_lag_s,
    whole_demo_time_limit_s,
)

CFG = Config()
#: DWA's defaults need 31 s for the straight course's 9.4 s demo (they turn in place by the bins),
#: just over the default limit (3 × the demo, at least 30 s): the limit test_rebuilt drives with
TIME_LIMIT_S = 60.0


def observation(x: float, y: float = 0.0, yaw: float = 0.0) -> Observation:
    return Observation(step=0, stamp_ns=0, state=RobotState(x, y, yaw, 0.5, 0.0),
                       scan_ranges_m=np.zeros(0, np.float32), image=None, context=-1, terrain=-1)


def straight_path(length_m: float = 10.0, boundary_m: float = 5.0) -> DemoPath:
    x = np.arange(0.0, length_m + 1e-9, 0.05)
    return DemoPath(np.column_stack([x, np.zeros_like(x)]), (x >= boundary_m - 1e-9).astype(int))


def u_turn(leg_m: float = 4.0, gap_m: float = 1.0) -> np.ndarray:
    """Out along y = 0, a half circle of radius gap/2, back along y = gap (5 cm spacing)."""
    out = np.column_stack([np.arange(0.0, leg_m, 0.05), np.zeros(int(leg_m / 0.05))])
    r = gap_m / 2
    a = np.linspace(-math.pi / 2, math.pi / 2, int(math.pi * r / 0.05) + 1)
    turn = np.column_stack([leg_m + r * np.cos(a), r + r * np.sin(a)])
    back = np.column_stack([np.arange(leg_m, -1e-9, -0.05)[1:], np.full(int(leg_m / 0.05), gap_m)])
    return np.concatenate([out, turn, back])


# ---------------------------------------------------------------------------------- progress
def test_progress_on_the_path_is_its_arc_length() -> None:
    xy = u_turn()
    path = DemoPath(xy, np.zeros(len(xy), dtype=int))
    progress = ProgressTracker(path).track(xy)
    np.testing.assert_allclose(progress, path.s, atol=1e-9)


def test_progress_never_jumps_to_the_other_leg_of_a_u_turn() -> None:
    """A robot driving out 0.55 m off the outbound leg is nearer the way back (0.45 m): the
    nearest point of the whole path (eval's progress) jumps to it, the tracked one does not."""
    xy = u_turn()
    labels = np.zeros(len(xy), dtype=int)
    labels[np.arange(len(xy)) >= len(xy) // 2] = 1  # the way back is another context
    path = DemoPath(xy, labels)
    x = np.arange(0.0, 3.5, 0.05)
    robot = np.column_stack([x, np.full_like(x, 0.55)])
    tracked = ProgressTracker(path).track(robot)
    assert np.all(np.diff(tracked) >= 0)
    np.testing.assert_allclose(tracked, x, atol=1e-9)
    assert np.all(path.label_at(tracked) == 0)
    nearest = path_progress_m(xy, robot)
    assert (path.label_at(nearest) == 1).mean() > 0.9  # what the tracker avoids


def test_progress_stays_when_the_robot_backs_up() -> None:
    path = straight_path()
    tracker = ProgressTracker(path)
    for x in np.arange(0.0, 2.0, 0.05):
        tracker.update(float(x), 0.1)
    ahead = tracker.progress_m
    assert tracker.update(1.5, 0.1) == ahead
    assert ahead == pytest.approx(1.95)


# ---------------------------------------------------------------------------------- the chooser
def drive_straight(chooser: LaggedContextChoice, x0_m: float, speed_mps: float,
                   dt_s: float, until_s: float) -> list[tuple[float, str | None]]:
    """Ask the chooser at every step of a robot on x = x0 + v·t, as PlannerController does."""
    chooser.reset(0)
    out = []
    for k in range(int(round(until_s / dt_s)) + 1):
        t = k * dt_s
        out.append((t, chooser(observation(x0_m + speed_mps * t), t)))
    return out


def first_time(answers: list[tuple[float, str | None]], name: str | None) -> float:
    return next(t for t, a in answers if a == name)


def test_the_chooser_switches_exactly_the_lag_after_the_crossing() -> None:
    """The robot crosses into B at 9.94 s; with a lag of 0.4 s the chooser answers B on the
    first slot at or after 10.34 s: 10.35 s asked at every 0.05 s step, 10.4 s at 5 Hz."""
    path = straight_path()
    names, known = ("A", "B"), frozenset({"A", "B"})
    for rate_hz, switch_s in ((20.0, 10.35), (5.0, 10.4)):
        chooser = LaggedContextChoice(path, names, known, 0.4, rate_hz)
        answers = drive_straight(chooser, 0.03, 0.5, 0.05, 14.0)
        assert first_time(answers, "B") == pytest.approx(switch_s)
        # the default set until the lag has passed, then A, then B for good
        assert {a for t, a in answers if t < 0.4 - 1e-9} == {None}
        assert first_time(answers, "A") == pytest.approx(0.4)
        i = [a for _, a in answers].index("B")
        assert {a for _, a in answers[i:]} == {"B"}
    without = LaggedContextChoice(path, names, known, 0.0, 20.0)
    assert first_time(drive_straight(without, 0.03, 0.5, 0.05, 14.0), "B") == pytest.approx(9.95)


def test_the_chooser_answers_the_default_set_for_a_context_without_one() -> None:
    chooser = LaggedContextChoice(straight_path(), ("A", "B"), frozenset({"B"}), 0.4, 5.0)
    answers = drive_straight(chooser, 0.03, 0.5, 0.05, 14.0)
    assert {a for t, a in answers if t < 10.4 - 1e-9} == {None}
    assert {a for t, a in answers if t >= 10.4 - 1e-9} == {"B"}


def test_the_policy_lag_reproduces_the_runtime_policy_with_a_perfect_classifier() -> None:
    """The runtime policy fed the true context at the robot, slot by slot, with confidence 1,
    and the chooser delayed by `policy_lag_s` agree on every slot (segments longer than M
    slots): with the fixed M-frame hysteresis (fast_confidence null) and with the default
    shortening one, where a perfect classifier switches on its first slot."""
    for frames, rate_hz, fast, lag_s in ((3, 5.0, None, 0.4), (1, 5.0, None, 0.0),
                                         (4, 10.0, None, 0.3), (3, 5.0, 0.85, 0.0),
                                         (4, 10.0, 1.0, 0.0)):
        base = Config()  # with_overrides cannot set a None
        config = dataclasses.replace(base, context=dataclasses.replace(
            base.context, hysteresis_frames=frames, rate_hz=rate_hz, fast_confidence=fast))
        assert policy_lag_s(config) == pytest.approx(lag_s)
        x = np.arange(0.0, 12.0 + 1e-9, 0.05)
        labels = np.where(x < 3.0, 0, np.where(x < 7.3, 1, 2))
        path = DemoPath(np.column_stack([x, np.zeros_like(x)]), labels)
        names = ("A", "B", "C")
        chooser = LaggedContextChoice(path, names, frozenset(names), policy_lag_s(config),
                                      rate_hz)
        answers = drive_straight(chooser, 0.01, 0.5, 0.05, 22.0)
        policy = ContextPolicy(PolicySettings.from_context(config.context))
        period = 1.0 / rate_hz
        slots = [(t, a) for t, a in answers if abs(t / period - round(t / period)) < 1e-6]
        assert len(slots) > 100
        for t, a in slots:
            truth = names[int(path.label_at(0.01 + 0.5 * t))]
            assert policy.observe(truth, 1.0, t).context == a, (frames, rate_hz, fast, t)


def test_a_negative_lag_is_refused() -> None:
    with pytest.raises(VagnError, match="lag_s"):
        LaggedContextChoice(straight_path(), ("A", "B"), frozenset(), -0.1, 5.0)


# ---------------------------------------------------------------------------------- clearance
def test_the_clearance_equals_the_brute_force_minimum() -> None:
    rng = np.random.default_rng(4)
    footprint = np.asarray(CFG.robot.footprint, dtype=np.float64)
    returns = rng.uniform(-3.0, 3.0, (400, 2))
    poses = np.column_stack([rng.uniform(-2.5, 2.5, (60, 2)), rng.uniform(-3, 3, 60)])
    got = _clearance(poses, footprint, returns, cKDTree(returns))
    circles = np.column_stack([returns, np.zeros(len(returns))])
    want = float(circle_clearance(poses, footprint, circles).min())
    assert got == pytest.approx(want, abs=1e-12)
    assert _clearance(poses[:0], footprint, returns, cKDTree(returns)) == math.inf


# ---------------------------------------------------------------------------------- drives
@pytest.fixture(scope="module")
def small(tmp_path_factory: pytest.TempPathFactory) -> tuple[RebuiltWorld, np.ndarray,
                                                             tuple[str, ...]]:
    """The straight course's demo (GO, GH, CO, CN), its world and its true segments."""
    root = tmp_path_factory.mktemp("whole")
    sim = simulated_bag(root / "straight.bag", length_m=8.0, beams=360)
    demo = Demo.load(ingest([sim.bag], root / "demo", CFG).out)
    segments = Segmentation.load(sim.segments)
    world = RebuiltWorld(build_world(demo, CFG), demo, CFG)
    return world, segments.labels(demo.stamp_ns), segments.contexts


@pytest.fixture(scope="module")
def defaults(small: tuple[RebuiltWorld, np.ndarray, tuple[str, ...]]) -> WholeDemoDrive:
    world, labels, names = small
    return drive_whole_demo(world, labels, names, {}, CFG, lag_s=policy_lag_s(CFG), seed=0,
                            time_limit_s=TIME_LIMIT_S)


def test_dwa_defaults_drive_the_whole_demo_to_the_goal(
        small: tuple[RebuiltWorld, np.ndarray, tuple[str, ...]],
        defaults: WholeDemoDrive) -> None:
    _, labels, names = small
    r = defaults
    assert r.outcome == "goal" and not r.entered_unknown
    assert r.sets == () and r.switches == ((0.0, "default"),)
    assert r.time_limit_s == TIME_LIMIT_S
    assert r.progress_m == pytest.approx(r.demo_path_length_m, abs=CFG.sim.goal_tolerance_m)
    assert whole_demo_time_limit_s(r.demo_duration_s) == max(30.0, 3 * r.demo_duration_s)
    assert 0 < r.mean_distance_m <= r.hausdorff_m < 0.5
    assert [c.context for c in r.contexts] == list(names)
    for c in r.contexts:
        assert c.samples > 0 and c.parameter_set == "default" and not c.entered_unknown
        assert 0 < c.clearance_m < 1.5 and 0 < c.demo_clearance_m < 1.5
        assert math.isfinite(c.speed_diff_mps) and c.speed_mps > 0.1
    assert sum(c.samples for c in r.contexts) == len(r.rollout.times_s)
    # every boundary of the demo's labels, entered, near the demonstrated path, and the
    # chooser's decision the lag (plus the wait for its slot) after the entry
    changes = np.flatnonzero(np.diff(labels)) + 1
    assert [b.demo_step for b in r.boundaries] == changes.tolist()
    period = 1.0 / CFG.context.rate_hz
    for b in r.boundaries:
        assert b.entered == (b.progress_m <= r.progress_m)
        if not b.entered:  # at the goal before the demo's last segment
            assert b.progress_m > r.demo_path_length_m - CFG.sim.goal_tolerance_m
            continue
        assert abs(b.lateral_offset_m) < 0.3 and abs(b.heading_error_rad) < 0.5
        assert r.lag_s - 1e-6 <= b.switched_t_s - b.t_s <= r.lag_s + period + 1e-6
        assert b.to_context == names[labels[b.demo_step]]


def test_to_dict_is_plain_json_and_the_same_for_the_same_seed(
        small: tuple[RebuiltWorld, np.ndarray, tuple[str, ...]],
        defaults: WholeDemoDrive) -> None:
    world, labels, names = small
    again = drive_whole_demo(world, labels, names, {}, CFG, lag_s=policy_lag_s(CFG), seed=0,
                             time_limit_s=TIME_LIMIT_S)
    a, b = defaults.to_dict(), again.to_dict()
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)
    assert json.loads(json.dumps(a, allow_nan=False)) == a
    assert a["hausdorff_m"] == round(defaults.hausdorff_m, 4)
    assert set(a["contexts"]) == set(names) and len(a["boundaries"]) == len(defaults.boundaries)
    assert a["move_base_counts"] == dict(sorted(defaults.move_base_counts.items()))


def test_a_set_for_a_context_changes_its_speed_and_nothing_before_it(
        small: tuple[RebuiltWorld, np.ndarray, tuple[str, ...]],
        defaults: WholeDemoDrive) -> None:
    """A slow set for CO (the cement after the grass): CO is driven slower; GO and GH, all
    before it, exactly as with the defaults (the set takes over only once the robot is in
    CO)."""
    world, labels, names = small
    co = names.index("CO")
    first_co = int(np.flatnonzero(labels == co)[0])
    assert set(labels[:first_co].tolist()) == {names.index("GO"), names.index("GH")}
    slow = drive_whole_demo(world, labels, names, {"CO": {"max_vel_x": 0.25}}, CFG,
                            lag_s=policy_lag_s(CFG), seed=0, time_limit_s=TIME_LIMIT_S)
    assert slow.sets == ("CO",)
    assert [n for _, n in slow.switches][:3] == ["default", "CO", "default"]
    (on, _), (off, _) = slow.switches[1:3]
    t, v = slow.rollout.times_s, np.abs(slow.rollout.velocities[:, 0])
    held = (t > on + 0.1) & (t <= off)  # the set in force (a cycle to slow down)
    assert held.sum() > 20 and v[held].max() <= 0.25 + 1e-6 < v[t <= on].max()
    by = {c.context: c for c in slow.contexts}
    ref = {c.context: c for c in defaults.contexts}
    assert by["CO"].parameter_set == "CO"
    assert ref["CO"].speed_mps > by["CO"].speed_mps + 0.1
    assert by["CO"].speed_diff_mps != ref["CO"].speed_diff_mps
    assert by["CO"].time_s > ref["CO"].time_s
    for name in ("GO", "GH"):
        assert by[name] == ref[name]


def test_bad_input_is_one_clear_error(
        small: tuple[RebuiltWorld, np.ndarray, tuple[str, ...]]) -> None:
    world, labels, names = small
    lag = policy_lag_s(CFG)
    with pytest.raises(VagnError, match="labels: 3 for a demo"):
        drive_whole_demo(world, labels[:3], names, {}, CFG, lag_s=lag)
    with pytest.raises(VagnError, match="context indices"):
        drive_whole_demo(world, labels + len(names), names, {}, CFG, lag_s=lag)
    with pytest.raises(VagnError, match="'XX', which is not one of the contexts"):
        drive_whole_demo(world, labels, names, {"XX": {}}, CFG, lag_s=lag)
    with pytest.raises(VagnError, match="lag_s"):
        drive_whole_demo(world, labels, names, {}, CFG, lag_s=-1.0)


def test_a_demo_of_one_context_has_no_boundary() -> None:
    path = DemoPath(np.column_stack([np.arange(5.0), np.zeros(5)]), np.zeros(5, dtype=int))
    assert path.starts.tolist() == [0] and path.segment_at(10.0) == 0
