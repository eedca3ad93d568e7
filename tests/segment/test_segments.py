from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from tests.conftest import run_vagn
from tests.sim.courses import simulated_bag
from vagn.config import Config
from vagn.errors import VagnError
from vagn.ingest import Demo, ingest
from vagn.segment import auto
from vagn.segment.core import match_to_truth, segment
from vagn.segment.segments import Segmentation, from_labels

T0 = 1_700_000_000.0
STAMPS = (np.arange(100) * 50_000_000 + int(T0 * 1e9)).astype(np.int64)  # 5 s at 20 Hz


def _seg(segments: list[dict], time: str | None = "ros", contexts=("A", "B")) -> Segmentation:
    data: dict = {"format_version": 1, "contexts": list(contexts), "segments": segments}
    if time is not None:
        data["time"] = time
    return Segmentation.from_dict(data)


def test_time_ranges_relative_times_and_steps_give_the_same_labels() -> None:
    ros = _seg([{"context": "A", "start_s": T0, "end_s": T0 + 2.0},
                {"context": "B", "start_s": T0 + 2.0, "end_s": T0 + 3.0},
                {"context": "A", "start_s": T0 + 3.0, "end_s": T0 + 4.95}])
    rel = _seg([{"context": "A", "start_s": 0.0, "end_s": 2.0},
                {"context": "B", "start_s": 2.0, "end_s": 3.0},
                {"context": "A", "start_s": 3.0, "end_s": 4.95}], time="relative")
    steps = _seg([{"context": "A", "start_step": 0, "end_step": 40},
                  {"context": "B", "start_step": 40, "end_step": 60},
                  {"context": "A", "start_step": 60, "end_step": 99}], time=None)
    expected = np.r_[np.zeros(40), np.ones(20), np.zeros(40)].astype(int)
    for s in (ros, rel, steps):
        assert np.array_equal(s.labels(STAMPS), expected)  # A recurs: one context


def test_from_labels_round_trips(tmp_path: Path) -> None:
    labels = np.r_[np.zeros(30), np.ones(50), np.zeros(20)].astype(int)
    seg = from_labels(("A", "B"), STAMPS, labels, 0.05, "test")
    seg.write(tmp_path / "s.yaml")
    again = Segmentation.load(tmp_path / "s.yaml")
    assert np.array_equal(again.labels(STAMPS), labels)
    assert [s.context for s in again.segments] == ["A", "B", "A"]


@pytest.mark.parametrize(
    ("segments", "message"),
    [
        ([{"context": "A", "start_s": T0, "end_s": T0 + 2},
          {"context": "B", "start_s": T0 + 2.5, "end_s": T0 + 5}], "a gap"),
        ([{"context": "A", "start_s": T0, "end_s": T0 + 3},
          {"context": "B", "start_s": T0 + 2.5, "end_s": T0 + 5}], "overlap"),
        ([{"context": "C", "start_s": T0, "end_s": T0 + 5}], "unknown context 'C'"),
        ([{"context": "A", "start_s": T0 + 3, "end_s": T0 + 1}], "ends before it starts"),
        ([{"context": "A", "start_s": T0, "end_s": T0 + 5},
          {"context": "B", "start_step": 1, "end_step": 2}], "needs context and|mix"),
        ([{"context": "A", "start": 0, "end": 1}], "needs context and start_s"),
    ],
)
def test_bad_segment_files(segments: list[dict], message: str) -> None:
    with pytest.raises(VagnError, match=message):
        _seg(segments)


@pytest.mark.parametrize(
    ("segments", "message"),
    [
        ([{"context": "A", "start_s": T0 + 1, "end_s": T0 + 4},
          {"context": "B", "start_s": T0 + 4, "end_s": T0 + 5}], "every step needs a context"),
        ([{"context": "A", "start_s": T0 - 30, "end_s": T0 + 4},
          {"context": "B", "start_s": T0 + 4, "end_s": T0 + 5}], "reach outside the demo"),
        ([{"context": "A", "start_s": T0, "end_s": T0 + 5}], "context 'B' has no step"),
    ],
)
def test_segments_that_do_not_fit_the_demo(segments: list[dict], message: str) -> None:
    with pytest.raises(VagnError, match=message):
        _seg(segments).labels(STAMPS)


def test_hungarian_matching() -> None:
    truth = np.r_[np.zeros(10), np.ones(10), np.full(10, 2)].astype(int)
    found = np.r_[np.full(10, 2), np.zeros(12), np.ones(8)].astype(int)
    agreement, names = match_to_truth(found, truth, ("GO", "CO", "GH"))
    assert agreement == pytest.approx(28 / 30)
    assert names == ["CO", "GH", "GO"]


@pytest.fixture(scope="module")
def sim_demo(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("seg")
    result = simulated_bag(root / "s.bag", length_m=8.0)
    return ingest([result.bag], root / "demo", Config()).out, result.segments


def test_manual_segmentation_of_a_simulated_demo(sim_demo: tuple[Path, Path]) -> None:
    demo_dir, truth = sim_demo
    result = segment(demo_dir, manual=truth)
    assert result.path == demo_dir / "segments.yaml" and result.plot.is_file()
    demo = Demo.load(demo_dir)
    written = Segmentation.load(result.path)
    assert np.array_equal(written.labels(demo.stamp_ns),
                          Segmentation.load(truth).labels(demo.stamp_ns))
    assert written.contexts == ("GO", "CO", "GH", "CN")


def test_automatic_segmentation_takes_the_config_s_segment_settings(
        sim_demo: tuple[Path, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    demo_dir, _ = sim_demo
    seen = []
    real = auto.segment_automatically

    def spy(*args: Any, **kwargs: Any) -> auto.AutoSegmentation:
        seen.append(kwargs.get("settings"))
        return real(*args, **kwargs)

    monkeypatch.setattr(auto, "segment_automatically", spy)
    settings = dataclasses.replace(Config().segment, lookahead_m=0.5)
    copy = tmp_path / "demo"  # the module's demo keeps its segments
    shutil.copytree(demo_dir, copy)
    segment(copy, auto=True, num_contexts=3, settings=settings)
    assert seen == [settings]


def test_cli_segment_bad_input(sim_demo: tuple[Path, Path], tmp_path: Path) -> None:
    demo_dir, truth = sim_demo
    bad = tmp_path / "bad.yaml"
    data = yaml.safe_load(truth.read_text())
    data["segments"][1]["context"] = "XX"
    bad.write_text(yaml.safe_dump(data))
    before = (demo_dir / "segments.yaml").read_bytes() if (demo_dir / "segments.yaml").exists() \
        else None
    bad_config = tmp_path / "config.yaml"
    bad_config.write_text("segment:\n  lookahead_m: -1.0\n")
    for args in (["--manual", str(bad)], ["--manual", str(tmp_path / "none.yaml")], [],
                 ["--manual", str(truth), "--auto"], ["--auto", "--config", str(bad_config)]):
        r = run_vagn("segment", str(demo_dir), *args)
        assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert "segment.lookahead_m" in r.stderr  # the last: the config's segment: section is read
    after = (demo_dir / "segments.yaml").read_bytes() if (demo_dir / "segments.yaml").exists() \
        else None
    assert before == after  # nothing already written is lost
    r = run_vagn("segment", str(demo_dir), "--manual", str(truth))
    assert r.returncode == 0 and "4 contexts" in r.stdout
