"""Shared test helpers: small bags built from explicit events, in any storage kind."""

from __future__ import annotations

import math
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from vagn.sim import messages as m
from vagn.sim.bagwrite import BagWriter, Storage

T0 = 1_700_000_000 * 10**9
MS = 1_000_000
Builder = Callable[[Any], Any]  # typestore → message

SUFFIX = {
    "ros1": ".bag",
    "ros2-sqlite3": "",
    "ros2-mcap": "",
    "mcap-ros1": ".mcap",
    "mcap-ros2": ".mcap",
}


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Files with slow tests first: under pytest-xdist a long file handed out last is the whole
    suite's tail, the other worker idle (alphabetically, the tuning files come last)."""
    slow_files = {item.path for item in items if item.get_closest_marker("slow")}
    items.sort(key=lambda item: item.path not in slow_files)


@dataclass
class Events:
    """Messages to write: (topic, record_ns, builder). Tests edit the list before writing."""

    items: list[tuple[str, int, Builder]] = field(default_factory=list)

    def add(self, topic: str, record_ns: int, builder: Builder) -> None:
        self.items.append((topic, record_ns, builder))

    def drop(self, pred: Callable[[str, int], bool]) -> None:
        self.items = [e for e in self.items if not pred(e[0], e[1])]

    def write(self, path: Path, storage: Storage = "ros1", **kw: Any) -> Path:
        with BagWriter(path, storage, **kw) as bag:
            for topic, t, build in sorted(self.items, key=lambda e: e[1]):
                bag.write(topic, t, build(bag.typestore))
        return path


def cmd_value(t_ns: int) -> tuple[float, float]:
    """A command that encodes its own time, so synchronization can be checked exactly."""
    s = (t_ns - T0) / 1e9
    return 0.5 + 0.01 * s, 0.1 * math.sin(s)


def odom_pose(t_ns: int) -> tuple[float, float, float]:
    s = (t_ns - T0) / 1e9
    return 0.5 * s, 0.1 * s, 0.05 * s


def scan_ranges(t_ns: int, beams: int = 90) -> np.ndarray:
    s = (t_ns - T0) / 1e9
    r = 2.0 + 0.5 * np.sin(np.linspace(0, 2 * np.pi, beams) + s)
    return r.astype(np.float32)


def basic_events(
    duration_s: float = 2.0,
    *,
    scan_hz: float = 10.0,
    cmd_hz: float = 20.0,
    odom_hz: float = 50.0,
    image_hz: float | None = 10.0,
    plan: bool = True,
    cmd_topic: str = "/cmd_vel",
    image_encoding: str = "rgb8",
    plan_frame: str = "odom",
    laser_tf: bool = True,
) -> Events:
    ev = Events()
    if laser_tf:
        ev.add(
            "/tf_static",
            T0,
            lambda ts: m.tf_message(
                ts, [m.transform_stamped(ts, T0, "base_link", "laser", (0.1, 0.0, 0.2))]
            ),
        )

    def every(hz: float, offset_ms: int = 0) -> list[int]:
        n = int(duration_s * hz)
        return [T0 + offset_ms * MS + int(round(i * 1e9 / hz)) for i in range(n)]

    for t in every(odom_hz):
        ev.add(
            "/odom",
            t,
            lambda ts, t=t: m.odometry(ts, t, "odom", "base_link", odom_pose(t), (0.5, 0.0, 0.05)),
        )
    for t in every(cmd_hz, 3):
        ev.add(cmd_topic, t, lambda ts, t=t: m.twist(ts, *cmd_value(t)))
    for t in every(scan_hz, 7):
        ev.add(
            "/scan",
            t,
            lambda ts, t=t: m.laser_scan(
                ts, t, "laser", scan_ranges(t), -math.pi, 2 * math.pi / 90, 0.1, 10.0
            ),
        )
    if image_hz:
        for k, t in enumerate(every(image_hz, 5)):
            img = np.full((24, 32, 3), (k * 7) % 256, dtype=np.uint8)
            img[:, :, 1] = 100
            img[:, :16, 2] = 200
            ev.add(
                "/camera/image_raw",
                t,
                lambda ts, t=t, img=img: m.image(ts, t, "camera", img, image_encoding),
            )
    if plan:
        xs = np.linspace(0.0, 8.0, 161)
        poses = np.column_stack([xs, 0.2 * xs, np.full_like(xs, math.atan(0.2))])
        ev.add("/move_base/NavfnROS/plan", T0, lambda ts: m.path(ts, T0, plan_frame, poses))
    return ev


def run_vagn(*args: str | Path) -> subprocess.CompletedProcess[str]:
    """Run the CLI in a fresh process (as a user would)."""
    return subprocess.run(
        [sys.executable, "-m", "vagn", *map(str, args)], capture_output=True, text=True, timeout=300
    )


@pytest.fixture
def small_config(tmp_path: Path) -> Path:
    """The Jackal config with small images, for fast tests."""
    text = (Path(__file__).parents[1] / "configs" / "jackal.yaml").read_text()
    text = text.replace("image_size: [96, 120]", "image_size: [12, 16]")
    path = tmp_path / "small.yaml"
    path.write_text(text)
    return path


@pytest.fixture(scope="session")
def small_demo(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A short simulated demo (straight course: GO, GH, CO, CN) with its true segments."""
    from tests.sim.courses import simulated_bag
    from vagn.config import Config
    from vagn.ingest import ingest
    from vagn.segment.core import segment

    root = tmp_path_factory.mktemp("small-demo")
    result = simulated_bag(root / "s.bag", length_m=8.0)
    demo = ingest([result.bag], root / "demo", Config()).out
    segment(demo, manual=result.segments)
    return demo
