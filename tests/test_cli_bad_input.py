"""Bad input: exit code 2, one line naming the culprit, no traceback, nothing left behind."""

from __future__ import annotations

import json
import shutil
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import T0, basic_events, run_vagn
from vagn.ingest import Demo


def assert_bad_input(result: object, *fragments: str) -> None:
    assert result.returncode == 2, (result.stdout, result.stderr)  # type: ignore[attr-defined]
    err = result.stderr.strip()  # type: ignore[attr-defined]
    assert "Traceback" not in err
    assert err.startswith("error: ") and "\n" not in err, err
    for fragment in fragments:
        assert fragment in err, err


def assert_nothing_left(parent: Path, name: str = "demo") -> None:
    assert not (parent / name).exists()
    assert not [p for p in parent.iterdir() if p.name.startswith(f".{name}.")]


@pytest.fixture
def good_bag(tmp_path: Path) -> Path:
    return basic_events(2.0).write(tmp_path / "good.bag")


def test_missing_bag(tmp_path: Path) -> None:
    r = run_vagn("ingest", tmp_path / "nope.bag", "--out", tmp_path / "demo")
    assert_bad_input(r, "nope.bag")
    assert_nothing_left(tmp_path)


def test_not_a_bag(tmp_path: Path) -> None:
    (tmp_path / "notes.bag").write_text("these are my notes\n")
    r = run_vagn("ingest", tmp_path / "notes.bag", "--out", tmp_path / "demo")
    assert_bad_input(r, "notes.bag", "not a ROS bag")
    assert_nothing_left(tmp_path)


def test_truncated_ros1_bag(tmp_path: Path, good_bag: Path) -> None:
    data = good_bag.read_bytes()
    (tmp_path / "cut.bag").write_bytes(data[: len(data) // 2])
    r = run_vagn("ingest", tmp_path / "cut.bag", "--out", tmp_path / "demo")
    assert_bad_input(r, "cut.bag", "truncated", "rosbag reindex")
    assert_nothing_left(tmp_path)


def test_truncated_mcap(tmp_path: Path) -> None:
    bag = basic_events(2.0).write(tmp_path / "good.mcap", "mcap-ros2")
    data = bag.read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) // 2])
    r = run_vagn("ingest", tmp_path / "cut.mcap", "--out", tmp_path / "demo")
    assert_bad_input(r, "cut.mcap")
    assert_nothing_left(tmp_path)


def test_corrupted_ros2_sqlite_bag(tmp_path: Path) -> None:
    bag = basic_events(2.0).write(tmp_path / "ros2bag", "ros2-sqlite3")
    db = next(bag.glob("*.db3"))
    with sqlite3.connect(db) as con:  # garbage in the serialized messages
        con.execute("UPDATE messages SET data = X'0102' WHERE id % 3 = 0")
    r = run_vagn("ingest", bag, "--out", tmp_path / "demo")
    assert_bad_input(r, "ros2bag", "corrupted")
    assert_nothing_left(tmp_path)


def test_ros1_bag_format_1_2(tmp_path: Path) -> None:
    (tmp_path / "old.bag").write_bytes(b"#ROSBAG V1.2\n" + b"\0" * 64)
    r = run_vagn("ingest", tmp_path / "old.bag", "--out", tmp_path / "demo")
    assert_bad_input(r, "old.bag", "format 1.2")
    assert_nothing_left(tmp_path)


def test_required_topic_missing(tmp_path: Path) -> None:
    ev = basic_events(2.0)
    ev.drop(lambda topic, t: topic == "/odom")
    r = run_vagn("ingest", ev.write(tmp_path / "noodom.bag"), "--out", tmp_path / "demo")
    assert_bad_input(r, "Odometry", "--odom-topic")
    assert_nothing_left(tmp_path)


def test_given_topic_missing(tmp_path: Path, good_bag: Path) -> None:
    r = run_vagn("ingest", good_bag, "--out", tmp_path / "demo", "--scan-topic", "/front/scan")
    assert_bad_input(r, "/front/scan", "/scan")
    assert_nothing_left(tmp_path)


def test_unsupported_image_encoding(tmp_path: Path) -> None:
    ev = basic_events(2.0, image_encoding="yuv422")
    r = run_vagn("ingest", ev.write(tmp_path / "yuv.bag"), "--out", tmp_path / "demo")
    assert_bad_input(r, "/camera/image_raw", "yuv422")
    assert_nothing_left(tmp_path)


def test_zero_usable_steps(tmp_path: Path) -> None:
    ev = basic_events(2.0)
    ev.items = [(tp, t + (10**10 if tp == "/cmd_vel" else 0), b) for tp, t, b in ev.items]
    r = run_vagn("ingest", ev.write(tmp_path / "apart.bag"), "--out", tmp_path / "demo")
    assert_bad_input(r, "zero usable steps", "no_cmd 20")
    assert_nothing_left(tmp_path)


def test_nan_scan_ranges_are_no_obstacle_not_an_error(tmp_path: Path) -> None:
    from vagn.sim import messages as m

    ev = basic_events(1.0)
    ev.drop(lambda topic, t: topic == "/scan")
    ranges = np.full(90, np.nan, dtype=np.float32)
    ranges[::2] = np.inf
    ev.add(
        "/scan",
        T0 + 500_000_000,
        lambda ts: m.laser_scan(ts, T0 + 500_000_000, "laser", ranges, -3.1, 0.07, 0.1, 10),
    )
    r = run_vagn("ingest", ev.write(tmp_path / "nan.bag"), "--out", tmp_path / "demo")
    assert r.returncode == 0, r.stderr
    assert np.isinf(Demo.load(tmp_path / "demo").scan_ranges).all()


def test_existing_output_needs_force_and_survives_a_failed_run(
    tmp_path: Path, good_bag: Path
) -> None:
    out = tmp_path / "demo"
    assert run_vagn("ingest", good_bag, "--out", out).returncode == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    r = run_vagn("ingest", good_bag, "--out", out)
    assert_bad_input(r, "--force")
    (tmp_path / "junk.bag").write_text("junk")
    r = run_vagn("ingest", tmp_path / "junk.bag", "--out", out, "--force")
    assert_bad_input(r, "junk.bag")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".demo.")]
    # and --force with good input replaces it
    assert run_vagn("ingest", good_bag, "--out", out, "--force", "--rate", "5").returncode == 0
    assert Demo.load(out).manifest["step_source"] == "rate 5 Hz"


def test_wrong_config_key(tmp_path: Path, good_bag: Path) -> None:
    cfg = tmp_path / "bad.yaml"
    cfg.write_text("ingest:\n  rate_hzz: 5\n")
    r = run_vagn("ingest", good_bag, "--out", tmp_path / "demo", "--config", cfg)
    assert_bad_input(r, "bad.yaml", "ingest.rate_hzz")
    assert_nothing_left(tmp_path)


def test_bad_image_size_flag(tmp_path: Path, good_bag: Path) -> None:
    r = run_vagn("ingest", good_bag, "--out", tmp_path / "demo", "--image-size", "big")
    assert_bad_input(r, "--image-size")


def test_info_on_bags_and_demos(tmp_path: Path, good_bag: Path) -> None:
    r = run_vagn("info", good_bag)
    assert r.returncode == 0
    assert (
        "storage: ros1" in r.stdout
        and "/scan" in r.stdout
        and "sensor_msgs/msg/LaserScan" in r.stdout
    )
    assert run_vagn("ingest", good_bag, "--out", tmp_path / "demo").returncode == 0
    r = run_vagn("info", tmp_path / "demo")
    assert r.returncode == 0 and "steps: 20" in r.stdout
    assert_bad_input(run_vagn("info", tmp_path / "missing"), "missing")


def test_damaged_demo_is_reported_naming_the_file(tmp_path: Path, good_bag: Path) -> None:
    out = tmp_path / "demo"
    assert run_vagn("ingest", good_bag, "--out", out).returncode == 0
    shutil.copy(out / "command.npy", tmp_path / "backup.npy")
    np.save(out / "command.npy", np.zeros((3, 2)))
    assert_bad_input(run_vagn("info", out), "command.npy", "num_steps=20")


# ---------------------------------------------------------------------------------- evaluate
ROOT = Path(__file__).resolve().parents[1]
COURSES = ROOT / "configs" / "courses"


def _evaluate_demo(tmp_path: Path, bag: Path, recorded_by: object) -> Path:
    """A demo ingested from `bag`, its manifest's `recorded_by` as given (what `vagn simulate`
    records and `vagn ingest` carries over; null for a real robot's bag)."""
    from vagn.config import Config
    from vagn.ingest import ingest

    demo = ingest([bag], tmp_path / "demo", Config()).out
    manifest = json.loads((demo / "manifest.json").read_text())
    manifest["recorded_by"] = recorded_by
    (demo / "manifest.json").write_text(json.dumps(manifest))
    return demo


@pytest.mark.parametrize("options", [(), ("--course", COURSES / "jackal_course.yaml"),
                                     ("--demonstrator-seed", "0")])
def test_evaluate_refuses_a_real_bags_demo_without_course_and_demonstrator(
        tmp_path: Path, good_bag: Path, options: tuple[str | Path, ...]) -> None:
    demo = _evaluate_demo(tmp_path, good_bag, None)
    r = run_vagn("evaluate", demo, "--out", tmp_path / "report", "--methods", "DWA", *options)
    assert_bad_input(r, str(demo), "records no simulator course", "--course",
                     "--demonstrator-seed")
    assert_nothing_left(tmp_path, "report")


def test_evaluate_refuses_a_demo_recorded_on_another_course(
        tmp_path: Path, good_bag: Path) -> None:
    from vagn.sim.course import Course, course_sha256

    jackal = Course.from_yaml(COURSES / "jackal_course.yaml")
    demo = _evaluate_demo(tmp_path, good_bag, {
        "course": jackal.name, "course_sha256": course_sha256(jackal), "seed": 0})
    r = run_vagn("evaluate", demo, "--out", tmp_path / "report", "--methods", "DWA",
                 "--course", COURSES / "l_course.yaml")
    assert_bad_input(r, "recorded on course 'jackal_course'", "l_course.yaml",
                     "--demonstrator-seed")
    assert_nothing_left(tmp_path, "report")


@pytest.mark.parametrize("seed", ["-1", str(2**62)])
def test_evaluate_refuses_a_demonstrator_seed_among_the_trial_seeds(
        tmp_path: Path, good_bag: Path, seed: str) -> None:
    demo = _evaluate_demo(tmp_path, good_bag, None)
    r = run_vagn("evaluate", demo, "--out", tmp_path / "report", "--methods", "DWA",
                 "--course", COURSES / "l_course.yaml", "--demonstrator-seed", seed)
    assert_bad_input(r, "--demonstrator-seed", "[0, 2^62)")
    assert_nothing_left(tmp_path, "report")
