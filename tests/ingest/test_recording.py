"""The simulation record on /vagn/simulation, carried from the bags into the demo's manifest."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.conftest import MS, SUFFIX, T0, Events, basic_events
from vagn.config import Config
from vagn.errors import VagnError
from vagn.ingest import Demo, ingest
from vagn.ingest.recording import SIMULATION_TOPIC, RecordedBy
from vagn.sim import messages as m
from vagn.sim.bagwrite import Storage

RECORD = RecordedBy(
    simulator="vagn",
    vagn_version="0.1.0",
    course="jackal_course",
    course_file="jackal_course.yaml",
    course_sha256="ab" * 32,
    seed=7,
    sim_config_sha256="cd" * 32,
)


def _with_record(text: str | None, duration_s: float = 2.0, start_ns: int = T0) -> Events:
    ev = basic_events(duration_s)
    if text is not None:
        ev.add(SIMULATION_TOPIC, start_ns, lambda ts: m.string(ts, text))
    return ev


def test_a_real_bag_has_no_record(tmp_path: Path) -> None:
    demo = Demo.load(ingest([basic_events().write(tmp_path / "r.bag")], tmp_path / "d", Config()).out)
    assert demo.manifest["recorded_by"] is None
    assert demo.recorded_by is None and demo.recorded_course is None
    assert demo.recorded_seed is None and demo.recorded_course_sha256 is None
    assert "recorded by: a robot" in demo.summary()


@pytest.mark.parametrize("storage", ["ros1", "ros2-sqlite3", "mcap-ros1", "mcap-ros2"])
def test_the_record_is_carried_into_the_manifest(tmp_path: Path, storage: Storage) -> None:
    bag = _with_record(RECORD.to_json()).write(tmp_path / f"s{SUFFIX[storage]}", storage)
    result = ingest([bag], tmp_path / "demo", Config())
    demo = Demo.load(result.out)
    assert demo.recorded_by == RECORD
    assert (demo.recorded_course, demo.recorded_seed) == ("jackal_course", 7)
    assert demo.recorded_course_sha256 == "ab" * 32
    assert demo.num_steps == 20  # nothing else changes: the String is no role's topic
    assert SIMULATION_TOPIC not in demo.manifest["topics"]
    assert "course 'jackal_course' (jackal_course.yaml)" in demo.summary()


def test_split_bags_of_one_run_keep_the_record_and_mixed_ones_drop_it(tmp_path: Path) -> None:
    a = _with_record(RECORD.to_json(), 1.0).write(tmp_path / "a.bag")
    b = _with_record(RECORD.to_json(), 1.0, T0 + 1000 * MS)
    b.items = [(tp, t + 1000 * MS, f) for tp, t, f in b.items if tp != "/tf_static"]
    b_path = b.write(tmp_path / "b.bag")
    assert Demo.load(ingest([a, b_path], tmp_path / "ab", Config()).out).recorded_by == RECORD
    other = RecordedBy(**{**RECORD.to_dict(), "seed": 8})
    c = _with_record(other.to_json(), 1.0, T0 + 1000 * MS)
    c.items = [(tp, t + 1000 * MS, f) for tp, t, f in c.items if tp != "/tf_static"]
    c_path = c.write(tmp_path / "c.bag")
    mixed = ingest([a, c_path], tmp_path / "ac", Config())
    assert Demo.load(mixed.out).recorded_by is None
    assert any("records disagree" in n for n in mixed.notes)
    real = basic_events(1.0)
    real.items = [(tp, t + 1000 * MS, f) for tp, t, f in real.items if tp != "/tf_static"]
    half = ingest([a, real.write(tmp_path / "real.bag")], tmp_path / "ar", Config())
    assert Demo.load(half.out).recorded_by is None


def test_a_damaged_record_is_ignored_with_a_note(tmp_path: Path) -> None:
    for text, why in (("{not json", "not valid JSON"), (json.dumps({"seed": "x"}), "must be")):
        bag = _with_record(text).write(tmp_path / f"bad{len(why)}.bag")
        result = ingest([bag], tmp_path / f"d{len(why)}", Config())
        assert Demo.load(result.out).recorded_by is None
        assert any(SIMULATION_TOPIC in n and why in n and "ignored" in n for n in result.notes)


def test_a_damaged_manifest_record_names_the_file(tmp_path: Path) -> None:
    out = ingest([_with_record(RECORD.to_json()).write(tmp_path / "s.bag")], tmp_path / "d", Config())
    manifest = out.out / "manifest.json"
    data = json.loads(manifest.read_text())
    data["recorded_by"]["seed"] = None
    manifest.write_text(json.dumps(data))
    with pytest.raises(VagnError, match=r"manifest.json: recorded_by: .*'seed' must be an integer"):
        _ = Demo.load(out.out).recorded_seed
