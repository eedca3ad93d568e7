"""The same recorded content in every storage kind gives identical demo arrays."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.conftest import SUFFIX
from vagn.config import Config
from vagn.ingest import Demo, ingest
from vagn.ingest.dataset import ARRAYS
from vagn.sim.bagwrite import STORAGES
from vagn.sim.sample import SampleSpec, write_sample_bag

SPEC = SampleSpec(duration_s=6.0, image_size=(48, 64), num_beams=180)


@pytest.fixture(scope="module")
def demos(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Demo]:
    root = tmp_path_factory.mktemp("formats")
    out = {}
    for storage in STORAGES:
        bag = write_sample_bag(root / f"sample-{storage}{SUFFIX[storage]}", storage, SPEC)
        ingest([bag], root / f"demo-{storage}", Config.from_yaml())
        out[storage] = Demo.load(root / f"demo-{storage}")
    return out


def test_every_storage_gives_identical_arrays(demos: dict[str, Demo]) -> None:
    ref = demos["ros1"]
    assert ref.num_steps >= 55
    for storage, demo in demos.items():
        assert demo.manifest["sources"][0]["storage"] == storage
        for name in ARRAYS:
            a, b = getattr(ref, name), getattr(demo, name)
            np.testing.assert_array_equal(
                np.asarray(a), np.asarray(b), err_msg=f"{storage}: {name}"
            )


def test_sample_demo_content(demos: dict[str, Demo]) -> None:
    demo = demos["ros2-mcap"]
    m = demo.manifest
    assert m["streams"]["cmd"]["topic"] == "/joy_teleop/cmd_vel"
    assert m["topics"] == {
        "/front/scan": "sensor_msgs/msg/LaserScan",
        "/camera/image_raw": "sensor_msgs/msg/Image",
        "/joy_teleop/cmd_vel": "geometry_msgs/msg/Twist",
        "/odom": "nav_msgs/msg/Odometry",
        "/move_base/NavfnROS/plan": "nav_msgs/msg/Path",
        "/tf": "tf2_msgs/msg/TFMessage",
        "/tf_static": "tf2_msgs/msg/TFMessage",
    }
    assert m["streams"]["cmd"]["stamp"] == "record"
    assert m["streams"]["scan"]["stamp"] == "header"
    assert m["scan"]["mounting"]["translation"] == pytest.approx([0.12, 0.0, 0.2])
    assert m["frames"] == {"odom": "odom", "base": "base_link", "plan": "map"}
    assert demo.images is not None and demo.images.shape[1:] == (96, 120, 3)
    # the plan, clipped to the 10 m costmap window: it passes the robot and ends ~R away
    for i in range(0, demo.num_steps, 10):
        plan = demo.plan(i)
        assert np.hypot(*(plan[:, :2] - demo.pose[i, :2]).T).min() < 0.3
        assert np.hypot(*(plan[0, :2] - demo.pose[i, :2])) <= 5.0
        assert np.hypot(*(plan[-1, :2] - demo.pose[i, :2])) == pytest.approx(5.0, abs=0.06)
    # the local goal lies on the path about 1 m ahead, in front of the robot
    assert np.all(demo.local_goal[:, 0] > 0.8)
    assert np.linalg.norm(demo.local_goal, axis=1) == pytest.approx(1.0, abs=0.1)


def test_memory_mapped_images(demos: dict[str, Demo]) -> None:
    demo = demos["ros1"]
    assert isinstance(demo.images, np.memmap)
    assert Path(demo.images.filename).name == "images.npy"
