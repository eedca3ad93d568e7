"""A real robot's slow odometry (issue 19): a Neato-like bag, scans and odometry both at ~4.5 Hz,
each odometry message stamped 1 ms after its scan."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import MS, T0, basic_events, run_vagn
from tests.ingest.recordings import slow_odometry_events, slow_odometry_truth
from vagn.config import Config
from vagn.errors import VagnError
from vagn.ingest import Demo, ingest
from vagn.ingest.sync import latest_not_newer
from vagn.sim import messages as m


@pytest.fixture(scope="module")
def neato_bag(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[int], list[int]]:
    ev, scans, odoms = slow_odometry_events()
    bag = ev.write(tmp_path_factory.mktemp("neato") / "neato", "ros2-sqlite3")
    return bag, scans, odoms


def reference_pose(step: int, odoms: list[int], bound_ns: float) -> tuple[float, ...] | None:
    """The odometry at `step`, one message pair at a time: interpolated between the messages on
    both sides within the bound, else the one side's message held."""
    before = [t for t in odoms if t <= step and step - t <= bound_ns]
    after = [t for t in odoms if t > step and t - step <= bound_ns]
    if before and after:
        t0, t1 = before[-1], after[0]
        a, b = slow_odometry_truth(t0), slow_odometry_truth(t1)
        f = (step - t0) / (t1 - t0)
        d = math.atan2(math.sin(b[2] - a[2]), math.cos(b[2] - a[2]))
        yaw = math.atan2(math.sin(a[2] + f * d), math.cos(a[2] + f * d))
        return a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), yaw
    if before or after:
        return slow_odometry_truth((before or after)[-1 if before else 0])[:3]
    return None


def test_the_recording_has_the_real_bags_problem(neato_bag: tuple[Path, list[int], list[int]]) -> None:
    """Under the old rule (latest odometry not newer than the scan, 0.2 s) few steps survive."""
    _, scans, odoms = neato_bag
    old = latest_not_newer(np.asarray(odoms), np.asarray(scans), 200 * MS)
    assert (old >= 0).mean() < 0.10
    ages = np.asarray(scans[1:]) - np.asarray(odoms[:-1])
    assert np.median(ages) / 1e9 == pytest.approx(0.221, abs=0.005)  # one period old


def test_slow_odometry_keeps_every_step_with_the_pose_interpolated(
    neato_bag: tuple[Path, list[int], list[int]], tmp_path: Path
) -> None:
    bag, scans, odoms = neato_bag
    result = ingest([bag], tmp_path / "demo", Config.from_yaml())
    demo = Demo.load(result.out)
    assert demo.stamp_ns.tolist() == scans  # all 185 kept
    assert result.drop_report is None
    odom = demo.manifest["streams"]["odom"]
    bound = odom["max_age"]
    assert bound["scaled"] and bound["configured_s"] == 0.2
    assert bound["median_period_s"] == pytest.approx(1 / 4.5, abs=0.005)
    assert bound["effective_s"] == pytest.approx(1.5 * bound["median_period_s"])
    assert "scaled" in bound["why"] and "ingest.max_age.odom_s" in bound["why"]
    # the first scan has odometry only after it (1 ms): held; every other is interpolated
    assert odom["alignment"]["interpolated_steps"] == len(scans) - 1
    assert odom["alignment"]["held_steps"] == 1
    for k, step in enumerate(scans):
        want = reference_pose(step, odoms, bound["effective_s"] * 1e9)
        assert want is not None
        assert demo.pose[k, :2] == pytest.approx(want[:2], abs=1e-9)
        assert math.cos(demo.pose[k, 2] - want[2]) == pytest.approx(1.0, abs=1e-12)
    # the interpolated pose is the robot's at the scan: 1 ms from the truth, not a period
    truth = np.asarray([slow_odometry_truth(t) for t in scans])
    assert np.abs(demo.pose[:, :2] - truth[:, :2]).max() < 1e-3
    yaw_error = np.abs(np.angle(np.exp(1j * (demo.pose[:, 2] - truth[:, 2]))))
    assert yaw_error.max() < 1e-3
    # the velocity is the nearer message's: here the one 1 ms after the scan
    assert demo.velocity.tolist() == [list(slow_odometry_truth(t + MS)[3:]) for t in scans]
    # commands are still the latest not newer than the step (10 Hz, record time)
    cmd_times = list(range(T0, scans[-1] + 100 * MS, 100 * MS))
    latest = [max(t for t in cmd_times if t <= s) for s in scans]
    assert demo.command[:, 0] == pytest.approx([0.25 + 0.01 * (t - T0) / 1e9 for t in latest])


def test_without_scaling_the_steps_are_kept_but_the_pose_is_held(
    neato_bag: tuple[Path, list[int], list[int]], tmp_path: Path
) -> None:
    """period_factor 0 keeps the 0.2 s bound: the odometry before most scans is too old to
    interpolate, so the message 1 ms after the scan is held (as tf holds a transform)."""
    bag, scans, odoms = neato_bag
    cfg = Config.from_yaml().with_overrides(ingest={"max_age": {"period_factor": 0.0}})
    demo = Demo.load(ingest([bag], tmp_path / "demo", cfg).out)
    assert demo.num_steps == len(scans)
    odom = demo.manifest["streams"]["odom"]
    assert not odom["max_age"]["scaled"] and odom["max_age"]["effective_s"] == 0.2
    old = latest_not_newer(np.asarray(odoms), np.asarray(scans), 200 * MS)
    assert odom["alignment"]["interpolated_steps"] == int((old >= 0).sum())
    assert odom["alignment"]["held_steps"] == len(scans) - int((old >= 0).sum())
    for k, step in enumerate(scans):
        want = reference_pose(step, odoms, 0.2e9)
        assert want is not None and demo.pose[k, :2] == pytest.approx(want[:2], abs=1e-9)


def test_a_hold_never_reaches_past_the_tf_tolerance(tmp_path: Path) -> None:
    """Odometry at 1/5 the scan rate: the scaled bound interpolates between messages a second
    apart, but a scan with odometry on one side only holds it no farther than tf_tolerance_s."""
    ev, scans, odoms = slow_odometry_events()
    kept = set(odoms[::5])
    ev.drop(lambda topic, t: topic == "/odom" and t - 2 * MS not in kept)
    bag = ev.write(tmp_path / "rare", "ros2-sqlite3")
    cfg = Config.from_yaml().with_overrides(ingest={"tf_tolerance_s": 0.3})
    demo = Demo.load(ingest([bag], tmp_path / "demo", cfg).out)
    odom = demo.manifest["streams"]["odom"]
    assert odom["max_age"]["effective_s"] == 1.0  # 1.5 × 1.1 s, capped
    assert "held up to 0.300 s" in odom["alignment"]["method"]
    # after the last odometry message, scans within 0.3 s of it are kept, later ones dropped
    last = max(kept)
    tail = [s for s in scans if s > last]
    assert demo.stamp_ns[-1] == max(s for s in tail if s - last <= 300 * MS)
    assert demo.manifest["dropped_steps"]["no_odom"] == sum(s - last > 300 * MS for s in tail)


def test_many_dropped_steps_say_which_stream_and_option(tmp_path: Path) -> None:
    ev = basic_events(3.0)
    ev.drop(lambda topic, t: topic == "/odom" and T0 + 500 * MS < t < T0 + 2000 * MS)
    bag = ev.write(tmp_path / "gap.bag")
    result = ingest([bag], tmp_path / "demo", Config.from_yaml())
    assert result.dropped["no_odom"] == 11 and result.num_steps == 19
    report = result.drop_report
    assert report is not None
    lines = report.splitlines()
    assert lines[0] == "ingest dropped 11 of 30 steps (37 %):"
    assert lines[1].startswith("  11 without odometry (/odom) within 0.200 s on either side")
    assert "ingest.max_age.odom_s" in lines[1] and len(lines) == 2
    assert Demo.load(result.out).manifest["drop_report"] == report
    r = run_vagn("ingest", bag, "--out", tmp_path / "cli")
    assert r.returncode == 0, r.stderr
    assert "ingest dropped 11 of 30 steps" in r.stderr and "ingest.max_age.odom_s" in r.stderr
    # a fifth or fewer dropped: no report
    few = basic_events(3.0)
    few.drop(lambda topic, t: topic == "/odom" and T0 + 500 * MS < t < T0 + 1200 * MS)
    quiet = ingest([few.write(tmp_path / "few.bag")], tmp_path / "few", Config.from_yaml())
    assert 0 < quiet.dropped["total"] <= 6 and quiet.drop_report is None


def test_negative_staleness_settings_are_rejected() -> None:
    with pytest.raises(VagnError, match="ingest.max_age.period_factor must not be negative"):
        Config.from_dict({"ingest": {"max_age": {"period_factor": -1.0}}})
    with pytest.raises(VagnError, match="unknown key 'ingest.max_age.period_s'"):
        Config.from_dict({"ingest": {"max_age": {"period_s": 1.0}}})


def test_steps_before_the_first_plan_name_the_plan_topic(tmp_path: Path) -> None:
    ev = basic_events(2.0, plan=False)
    xs = np.linspace(0.0, 8.0, 161)
    plan = np.column_stack([xs, np.zeros_like(xs), np.zeros_like(xs)])
    late = T0 + 1200 * MS
    ev.add("/move_base/NavfnROS/plan", late, lambda ts: m.path(ts, late, "odom", plan))
    result = ingest([ev.write(tmp_path / "p.bag")], tmp_path / "demo", Config.from_yaml())
    assert result.drop_report is not None
    assert result.drop_report.splitlines()[1] == (
        "  12 before the first plan on /move_base/NavfnROS/plan (1.193 s after the first step)"
        " → --plan-topic names another Path topic"
    )
