"""Ingest throughput against a bare rosbags read loop over the same bag, in the same run.

The workload is a long demonstration: the simulator's demonstrator on a stretched version of
the default U-shaped course (`long_course`: its slaloms of bins, grass and cement stretches
repeated `REPEATS` times along both legs), recorded by `vagn simulate`'s own recorder with a
120×160 camera, so that ingest resizes every image to the stored 96×120: about 2,500
LaserScans (720 beams) and as many rgb8 images at 20 Hz, odometry and /tf at 50 Hz, the teleop
command and its twist_mux copy at 20 Hz. The run asserts at least 2,000 scans and 2,000 images.
Generating the bag is not timed.

The bare loop opens the bag with rosbags' AnyReader and deserializes every message (every
topic), converting nothing; ingest does that for the topics it uses and everything else
(conversion, image resizing, synchronization, plan clipping, hashing, writing the demo). Both
are timed best of `TIMES`, alternately, in the same run.

Figures: ingest_msgs_per_s (baseline: the bare read's messages/s over the same bag) and
ingest_vs_read_ratio (ingest time / bare read time; target ≤ 2).
"""

from __future__ import annotations

import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import figure
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from vagn.config import Config
from vagn.ingest import ingest
from vagn.sim.course import Course
from vagn.sim.simulate import TOPICS, simulate

REPEATS = 3  #: copies of the default course's obstacle stretch along each leg
PERIOD_M = 14.0  #: their spacing
TIMES = 3  #: best of this many timings, on both sides
MIN_SCANS = MIN_IMAGES = 2000


def long_course(repeats: int = REPEATS) -> Course:
    """The default course (configs/courses/jackal_course.yaml) with its bottom and top legs
    stretched by (repeats − 1) × PERIOD_M and their stretch of bins, terrains and contexts
    repeated: the same corridors (3 m), bins and spacing, a longer drive."""
    length = 20.0 + (repeats - 1) * PERIOD_M
    bins: list[dict[str, Any]] = []
    terrain: list[dict[str, Any]] = []
    regions: list[dict[str, Any]] = []

    def box(x0: float, x1: float, y0: float, y1: float) -> list[list[float]]:
        return [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]

    for k in range(repeats):
        dx = k * PERIOD_M
        last = k == repeats - 1
        for x, y, cls in ((4.5, 1.65, "hostile"), (7.1, 1.35, "hostile"),
                          (11.0, 1.65, "hostile"), (13.8, 1.35, "hostile"),
                          (15.3, 4.35, "nonhostile"), (12.5, 4.65, "nonhostile"),
                          (10.0, 4.35, "nonhostile"), (7.4, 4.65, "nonhostile")):
            bins.append({"x": x + dx, "y": y, "radius_m": 0.2, "height_m": 0.5, "class": cls})
        # cement from the bottom leg's first stretch on (to the turn and into the top leg, on
        # the last repeat), as on the default course
        terrain.append({"terrain": "cement",
                        "polygon": box(8.6 + dx, length if last else 16.0 + dx, 0.0, 3.0)})
        terrain.append({"terrain": "cement",
                        "polygon": box(11.0 + dx, length if last else 16.3 + dx, 3.0, 6.0)})
        regions += [
            {"context": "GH", "polygon": box(3.5 + dx, 8.6 + dx, 0.0, 3.0)},
            {"context": "CH", "polygon": box(10.0 + dx, 14.8 + dx, 0.0, 3.0)},
            {"context": "CN", "polygon": box(11.0 + dx, 16.3 + dx, 3.0, 6.0)},
            {"context": "GN", "polygon": box(6.4 + dx, 11.0 + dx, 3.0, 6.0)},
        ]
    terrain.append({"terrain": "cement", "polygon": box(0.0, 5.0, 3.0, 6.0)})
    return Course.from_dict({
        "format_version": 1,
        "name": f"jackal_course_x{repeats}",
        "description": "the default course, stretched (bench_ingest)",
        "bounds": [0.0, 0.0, length, 6.0],
        "wall_height_m": 1.0,
        "walls": [box(0.0, length, 0.0, 6.0) + [[0.0, 0.0]], [[0.0, 3.0], [length - 3.5, 3.0]]],
        "terrain": {"default": "grass", "regions": terrain},
        "obstacles": bins,
        "contexts": {"names": ["GO", "CO", "GH", "GN", "CH", "CN"],
                     "open": {"grass": "GO", "cement": "CO"}, "regions": regions},
        "start": [1.5, 1.5, 0.0],
        "goal": [1.5, 4.5],
    }, where="bench_ingest long course")


def bare_read(bag: Path) -> dict[str, int]:
    """Every message deserialized, nothing converted: the count per topic."""
    counts: dict[str, int] = {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS1_NOETIC)) as reader:
        for conn, _t, raw in reader.messages():
            reader.deserialize(raw, conn.msgtype)
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
    return counts


def main() -> None:
    root = Path(tempfile.mkdtemp(prefix="vagn-bench-ingest-"))
    try:
        config = Config.from_yaml()
        # a camera larger than the stored size, so that ingest resizes every image
        camera = config.with_overrides(sim={"camera": {"image_size": (120, 160)}})
        start = time.perf_counter()
        sim = simulate(root / "bench.bag", course=long_course(), config=camera, seed=0)
        bag = sim.bag
        generate_s = time.perf_counter() - start
        counts = bare_read(bag)
        messages = sum(counts.values())
        scans, images = counts.get(TOPICS["scan"], 0), counts.get(TOPICS["image"], 0)
        assert scans >= MIN_SCANS and images >= MIN_IMAGES, (scans, images)
        out = root / "demo"
        read_times, ingest_times = [], []
        steps = 0
        for _ in range(TIMES):  # alternately, so that load on the machine hits both alike
            start = time.perf_counter()
            bare_read(bag)
            read_times.append(time.perf_counter() - start)
            start = time.perf_counter()
            steps = ingest([bag], out, config, force=True).num_steps
            ingest_times.append(time.perf_counter() - start)
        read_s, ingest_s = min(read_times), min(ingest_times)
        print(
            f"bag (generated in {generate_s:.0f} s, not timed): {bag.stat().st_size / 1e6:.0f} "
            f"MB, {messages} messages, {scans} scans, {images} images "
            f"{camera.sim.camera.image_size}; ingest made {steps} steps"
        )
        print(f"best of {TIMES}: bare read {read_s:.2f} s, ingest {ingest_s:.2f} s "
              f"(all: read {', '.join(f'{t:.2f}' for t in read_times)}; ingest "
              f"{', '.join(f'{t:.2f}' for t in ingest_times)})")
        workload = f"{scans} scans, {images} images, {messages} messages"
        figure("ingest_msgs_per_s", messages / ingest_s, "msg/s", baseline=messages / read_s,
               note=f"{workload}; baseline: the bare read of every message")
        figure("ingest_vs_read_ratio", ingest_s / read_s, "x",
               note=f"{workload}; ingest {ingest_s:.2f} s / bare read {read_s:.2f} s")
    finally:
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
