"""Demo.load validates everything and names the file at fault."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import basic_events
from vagn.config import Config
from vagn.errors import VagnError
from vagn.ingest import Demo, ingest


@pytest.fixture
def demo_dir(tmp_path: Path, small_config: Path) -> Path:
    ingest(
        [basic_events(2.0).write(tmp_path / "a.bag")],
        tmp_path / "demo",
        Config.from_yaml(small_config),
    )
    return tmp_path / "demo"


def test_load_roundtrip(demo_dir: Path) -> None:
    demo = Demo.load(demo_dir)
    assert demo.num_steps == 20
    assert demo.time_s[0] == 0.0 and demo.time_s[-1] == pytest.approx(1.9)
    assert demo.images is not None and demo.images.shape == (20, 12, 16, 3)
    m = demo.manifest
    for key in (
        "format_version",
        "num_steps",
        "sources",
        "topics",
        "rate_hz",
        "image_size",
        "dropped_steps",
        "config",
    ):
        assert key in m
    assert len(m["sources"][0]["sha256"]) == 64 and m["sources"][0]["storage"] == "ros1"
    assert m["config"]["ingest"]["image_size"] == [12, 16]
    assert Demo.load(demo_dir, mmap=False).command == pytest.approx(np.asarray(demo.command))


def corrupt(demo_dir: Path, name: str, value: np.ndarray) -> None:
    np.save(demo_dir / f"{name}.npy", value)


@pytest.mark.parametrize(
    ("name", "make", "message"),
    [
        (
            "pose",
            lambda a: np.where(np.arange(len(a))[:, None] == 3, np.nan, a),
            "pose.npy: contains NaN",
        ),
        ("command", lambda a: a[:-1], "command.npy: shape"),
        ("stamp_ns", lambda a: a[::-1].copy(), "not strictly increasing"),
        ("scan_ranges", lambda a: a.astype(np.float64), "dtype float64"),
        ("plan_offsets", lambda a: a * 2, "offsets do not index"),
        ("images", lambda a: a[:, :6], "images"),
    ],
)
def test_load_rejects_damaged_arrays(demo_dir: Path, name: str, make: object, message: str) -> None:
    arr = np.load(demo_dir / f"{name}.npy")
    corrupt(demo_dir, name, make(arr))  # type: ignore[operator]
    with pytest.raises(VagnError, match=message) as err:
        Demo.load(demo_dir)
    assert str(demo_dir) in str(err.value)


def test_load_rejects_a_bad_manifest(demo_dir: Path) -> None:
    path = demo_dir / "manifest.json"
    m = json.loads(path.read_text())
    path.write_text(json.dumps({**m, "format_version": 99}))
    with pytest.raises(VagnError, match="format_version 99"):
        Demo.load(demo_dir)
    del m["topics"]
    path.write_text(json.dumps(m))
    with pytest.raises(VagnError, match="missing key 'topics'"):
        Demo.load(demo_dir)
    path.write_text("{")
    with pytest.raises(VagnError, match="manifest.json: not valid JSON"):
        Demo.load(demo_dir)
    (demo_dir / "manifest.json").unlink()
    with pytest.raises(VagnError, match="not a demo directory"):
        Demo.load(demo_dir)


def test_missing_array_file(demo_dir: Path) -> None:
    (demo_dir / "velocity.npy").unlink()
    with pytest.raises(VagnError, match="velocity.npy: missing"):
        Demo.load(demo_dir)
