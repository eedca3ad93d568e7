"""Ingest throughput against a bare rosbags read loop over the same bag, in the same run.

The bag is the simulator's default demonstration with a 120×160 camera: ~820 LaserScans (720
beams) and rgb8 images (resized to 96×120 by ingest) at 20 Hz,
odometry and /tf at 50 Hz, the teleop command and its twist_mux copy at 20 Hz. The bare loop
opens the bag with rosbags' AnyReader and deserializes every message; ingest does that and
everything else (conversion, image resizing, synchronization, plan clipping, hashing, writing).

Figures: ingest_msgs_per_s (baseline: the bare read's messages/s) and ingest_vs_read_ratio
(ingest time / bare read time; target ≤ 2).
"""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import best_of, figure
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from vagn.config import Config
from vagn.ingest import ingest
from vagn.sim.simulate import simulate


def bare_read(bag: Path) -> int:
    count = 0
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS1_NOETIC)) as reader:
        for conn, _t, raw in reader.messages():
            reader.deserialize(raw, conn.msgtype)
            count += 1
    return count


def main() -> None:
    root = Path(tempfile.mkdtemp(prefix="vagn-bench-ingest-"))
    try:
        config = Config.from_yaml()
        # a camera larger than the stored size, so that ingest resizes every image
        camera = config.with_overrides(sim={"camera": {"image_size": (120, 160)}})
        bag = simulate(root / "bench.bag", config=camera).bag
        messages = bare_read(bag)
        out = root / "demo"

        def run_ingest() -> None:
            ingest([bag], out, config, force=True)

        read_s = best_of(3, lambda: bare_read(bag))
        ingest_s = best_of(3, run_ingest)
        print(
            f"bag: {bag.stat().st_size / 1e6:.0f} MB, {messages} messages; "
            f"bare read {read_s:.2f} s, ingest {ingest_s:.2f} s"
        )
        figure("ingest_msgs_per_s", messages / ingest_s, "msg/s", baseline=messages / read_s)
        figure("ingest_vs_read_ratio", ingest_s / read_s, "x")
    finally:
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
