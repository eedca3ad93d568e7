"""Ingest behaviour: synchronization edge cases, topic choice, frames, and messy real bags."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import MS, T0, Events, basic_events, cmd_value, odom_pose
from vagn.config import Config
from vagn.errors import VagnError
from vagn.ingest import Demo, ingest
from vagn.sim import messages as m


def load(bags: list[Path], out: Path, config: Config | None = None) -> Demo:
    ingest(bags, out, config or Config.from_yaml())
    return Demo.load(out)


def expected_cmd(step_ns: int, cmd_times: list[int]) -> tuple[float, float]:
    latest = max(t for t in cmd_times if t <= step_ns)
    return cmd_value(latest)


def test_steps_follow_the_scans_take_the_latest_command_and_the_pose_at_the_step(
    tmp_path: Path,
) -> None:
    ev = basic_events(2.0)
    demo = load([ev.write(tmp_path / "a.bag")], tmp_path / "demo")
    scans = sorted(t for topic, t, _ in ev.items if topic == "/scan")
    cmds = sorted(t for topic, t, _ in ev.items if topic == "/cmd_vel")
    assert demo.stamp_ns.tolist() == scans
    for k, step in enumerate(demo.stamp_ns):
        assert demo.command[k] == pytest.approx(expected_cmd(int(step), cmds))
        # odometry at 50 Hz on both sides of each scan: interpolated at the scan's stamp (the
        # recorded pose is linear in time, so the interpolation is exact), not the older message
        assert demo.pose[k] == pytest.approx(odom_pose(int(step)), abs=1e-9)
        assert demo.pose[k, 0] != pytest.approx(
            odom_pose(max(t for tp, t, _ in ev.items if tp == "/odom" and t <= step))[0]
        )
    assert demo.manifest["streams"]["odom"]["alignment"]["interpolated_steps"] == 20
    assert demo.manifest["dropped_steps"]["total"] == 0
    assert demo.manifest["rate_hz"] == pytest.approx(10.0)


def test_jittered_out_of_order_stamps(tmp_path: Path) -> None:
    """Header stamps jitter and arrive out of order relative to record time."""
    rng = np.random.default_rng(1)
    ev = Events()
    scan_stamps = []
    for i in range(1, 20):
        stamp = T0 + i * 100 * MS + int(rng.integers(-20, 20)) * MS
        scan_stamps.append(stamp)
        record = T0 + i * 100 * MS + int(rng.integers(0, 300)) * MS  # late and shuffled
        ev.add(
            "/scan",
            record,
            lambda ts, s=stamp: m.laser_scan(
                ts, s, "base_link", np.full(10, 3.0), -1.0, 0.2, 0.1, 10.0
            ),
        )
    for i in range(0, 2200, 10):
        t = T0 + i * MS
        ev.add(
            "/odom",
            t,
            lambda ts, t=t: m.odometry(ts, t, "odom", "base_link", odom_pose(t), (0.5, 0, 0)),
        )
        ev.add("/cmd_vel", t + 1, lambda ts, t=t: m.twist(ts, *cmd_value(t + 1)))
    demo = load([ev.write(tmp_path / "j.bag")], tmp_path / "demo")
    assert demo.stamp_ns.tolist() == sorted(scan_stamps)
    assert np.all(np.diff(demo.stamp_ns) > 0)
    for k, step in enumerate(demo.stamp_ns):  # odometry at 100 Hz, interpolated at the step
        assert demo.pose[k] == pytest.approx(odom_pose(int(step)), abs=1e-9)


def test_a_stream_that_starts_late_drops_the_early_steps(tmp_path: Path) -> None:
    ev = basic_events(2.0)
    ev.drop(lambda topic, t: topic == "/odom" and t < T0 + 1000 * MS)
    demo = load([ev.write(tmp_path / "late.bag")], tmp_path / "demo")
    # the scans 0.193 s and 0.093 s before the first odometry hold its pose (within the 0.2 s
    # bound, as tf holds a transform's end value); the 8 earlier ones have none within it
    assert demo.stamp_ns[0] == T0 + 807 * MS
    assert demo.pose[:2] == pytest.approx(np.array([odom_pose(T0 + 1000 * MS)] * 2))
    assert demo.manifest["streams"]["odom"]["alignment"]["held_steps"] == 2
    assert demo.manifest["dropped_steps"]["no_odom"] == 8
    assert demo.num_steps == 12


def test_a_gap_longer_than_the_staleness_bound_drops_steps(tmp_path: Path) -> None:
    ev = basic_events(3.0)
    ev.drop(lambda topic, t: topic == "/cmd_vel" and T0 + 1000 * MS < t < T0 + 2000 * MS)
    demo = load([ev.write(tmp_path / "gap.bag")], tmp_path / "demo")
    times = (demo.stamp_ns - T0) / 1e6
    last_cmd_before_gap = 953  # ms: cmds at 3 + 50k ms
    # steps are at 7 + 100k ms; those more than 0.5 s after the last command are dropped
    assert not np.any((times > last_cmd_before_gap + 500) & (times < 2003))
    assert demo.manifest["dropped_steps"]["no_cmd"] == 5
    assert demo.num_steps == 30 - 5


def test_fixed_rate_steps(tmp_path: Path, small_config: Path) -> None:
    cfg = Config.from_yaml(small_config).with_overrides(ingest={"rate_hz": 4.0})
    demo = load([basic_events(2.0).write(tmp_path / "r.bag")], tmp_path / "demo", cfg)
    assert np.all(np.diff(demo.stamp_ns) == 250 * MS)
    assert demo.manifest["step_source"] == "rate 4 Hz"


def test_several_bags_are_concatenated_in_time_order(tmp_path: Path) -> None:
    ev = basic_events(3.0)
    whole = load([ev.write(tmp_path / "whole.bag")], tmp_path / "d_whole")
    first, second = Events(), Events()
    for item in ev.items:
        (
            first
            if item[1] < T0 + 1500 * MS or item[0] == "/tf_static" or item[0].endswith("plan")
            else second
        ).items.append(item)
    a = first.write(tmp_path / "part1.bag")
    b = second.write(tmp_path / "part2.db3", "ros2-sqlite3")  # even of another storage kind
    parts = load([b, a], tmp_path / "d_parts")
    for name in ("stamp_ns", "scan_ranges", "pose", "command", "images", "plan_points"):
        np.testing.assert_array_equal(getattr(parts, name), getattr(whole, name), err_msg=name)
    assert [Path(s["path"]).name for s in parts.manifest["sources"]] == ["part1.bag", "part2.db3"]


def test_the_teleop_command_is_preferred_and_cmd_vel_kept_as_planner_cmd(tmp_path: Path) -> None:
    ev = basic_events(2.0, cmd_topic="/bluetooth_teleop/cmd_vel")
    for i in range(40):
        t = T0 + i * 50 * MS
        ev.add("/cmd_vel", t, lambda ts: m.twist(ts, 9.0, 0.0))
    demo = load([ev.write(tmp_path / "t.bag")], tmp_path / "demo")
    assert demo.manifest["streams"]["cmd"]["topic"] == "/bluetooth_teleop/cmd_vel"
    assert demo.manifest["streams"]["planner_cmd"]["topic"] == "/cmd_vel"
    assert np.all(demo.command[:, 0] < 1.0)
    assert np.all(demo.planner_command[:, 0] == 9.0)
    assert demo.manifest["has_planner_cmd"]


def test_move_base_output_is_the_planner_cmd(tmp_path: Path) -> None:
    ev = basic_events(2.0)
    for i in range(10):
        t = T0 + i * 100 * MS
        ev.add("/move_base/cmd_vel", t, lambda ts: m.twist(ts, 0.7, 0.1))
    demo = load([ev.write(tmp_path / "mb.bag")], tmp_path / "demo")
    assert demo.manifest["streams"]["cmd"]["topic"] == "/cmd_vel"
    assert demo.manifest["streams"]["planner_cmd"]["topic"] == "/move_base/cmd_vel"
    # the planner stream ends at 0.9 s: 0.5 s later its value is stale (NaN)
    late = (demo.stamp_ns - T0) > 1400 * MS
    assert np.isnan(demo.planner_command[late]).all()
    assert np.all(demo.planner_command[~late, 0] == pytest.approx(0.7))


def test_several_candidates_take_the_conventional_name(tmp_path: Path) -> None:
    ev = basic_events(2.0)
    for i in range(100):
        t = T0 + i * 20 * MS
        ev.add(
            "/odometry/filtered",
            t,
            lambda ts, t=t: m.odometry(ts, t, "odom", "base_link", (9, 9, 0), (0, 0, 0)),
        )
    result = ingest([ev.write(tmp_path / "o.bag")], tmp_path / "demo", Config.from_yaml())
    assert result.topics["odom"].topic == "/odom"
    assert any("odom: chose /odom" in note for note in result.notes)


def test_ambiguous_topics_without_a_conventional_name_list_the_candidates(tmp_path: Path) -> None:
    ev = basic_events(1.0)
    for topic, t, b in list(ev.items):
        if topic == "/odom":
            ev.items.append(("/wheel/odom", t, b))
            ev.items.append(("/gps/odom", t, b))
    ev.drop(lambda topic, t: topic == "/odom")
    with pytest.raises(VagnError, match=r"/gps/odom, /wheel/odom; choose one with --odom-topic"):
        ingest([ev.write(tmp_path / "amb.bag")], tmp_path / "demo", Config.from_yaml())
    cfg = Config.from_yaml().with_overrides(topics={"odom": "/wheel/odom"})
    assert (
        ingest([tmp_path / "amb.bag"], tmp_path / "demo", cfg).topics["odom"].topic == "/wheel/odom"
    )


def test_plan_in_the_map_frame_is_brought_into_odom(tmp_path: Path) -> None:
    ev = basic_events(2.0, plan_frame="map")
    yaw = 0.3
    tf = lambda ts, t: m.tf_message(
        ts,
        [
            m.transform_stamped(
                ts, t, "map", "odom", (1.0, -2.0, 0.0), (0, 0, math.sin(yaw / 2), math.cos(yaw / 2))
            )
        ],
    )
    for i in range(25):
        ev.add("/tf", T0 + i * 100 * MS, lambda ts, t=T0 + i * 100 * MS: tf(ts, t))
    demo = load([ev.write(tmp_path / "map.bag")], tmp_path / "demo")
    plan = demo.plan(0)
    # the plan's map point p maps to odom as R(-yaw) (p - t)
    x_map = np.linspace(0.0, 8.0, 161)
    p_map = np.column_stack([x_map, 0.2 * x_map])
    d = p_map - [1.0, -2.0]
    c, s = math.cos(yaw), math.sin(yaw)
    p_odom = np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])
    first = int(np.argmin(np.hypot(*(p_odom - plan[0, :2]).T)))
    assert plan[:, :2] == pytest.approx(p_odom[first : first + len(plan)], abs=1e-9)
    assert plan[0, 2] == pytest.approx(math.atan(0.2) - yaw)
    assert demo.manifest["frames"]["plan"] == "map"


def test_plan_in_another_frame_without_transform_is_an_error(tmp_path: Path) -> None:
    ev = basic_events(1.0, plan_frame="map")
    with pytest.raises(VagnError, match="no transform 'map'→'odom'"):
        ingest([ev.write(tmp_path / "nomap.bag")], tmp_path / "demo", Config.from_yaml())
    assert not (tmp_path / "demo").exists()


def test_without_a_plan_topic_the_trajectory_is_the_plan(tmp_path: Path) -> None:
    demo = load([basic_events(6.0, plan=False).write(tmp_path / "np.bag")], tmp_path / "demo")
    assert demo.manifest["plan_source"].startswith("demonstrated_trajectory")
    assert demo.plan(0)[0, :2] == pytest.approx(odom_pose(T0)[:2])
    # the trajectory runs along (0.5, 0.1) per second: the goal is ahead, about 1 m away
    assert np.linalg.norm(demo.local_goal, axis=1)[:20] == pytest.approx(1.0, abs=0.05)
    assert np.all(demo.local_goal[:20, 0] > 0.9)


def test_without_a_camera_the_demo_says_so(tmp_path: Path) -> None:
    demo = load([basic_events(2.0, image_hz=None).write(tmp_path / "nc.bag")], tmp_path / "demo")
    assert demo.images is None and not demo.manifest["has_images"]
    assert not (tmp_path / "demo" / "images.npy").exists()
    with pytest.raises(VagnError, match="no camera images"):
        demo.require_images()


def test_laser_mounting_from_old_tf_messages_beside_tf2(tmp_path: Path) -> None:
    ev = basic_events(2.0, laser_tf=False)
    ev.add(
        "/tf_static",
        T0,
        lambda ts: m.tf_message(
            ts,
            [m.transform_stamped(ts, T0, "base_link", "laser", (0.3, 0.1, 0.0), (0, 0, 1, 0))],
            "tf/msg/tfMessage",
        ),
    )
    ev.add(
        "/tf",
        T0,
        lambda ts: m.tf_message(ts, [m.transform_stamped(ts, T0, "odom", "base_link", (0, 0, 0))]),
    )
    demo = load([ev.write(tmp_path / "oldtf.bag")], tmp_path / "demo")
    mount = demo.manifest["scan"]["mounting"]
    assert mount["translation"] == pytest.approx([0.3, 0.1, 0.0])
    # a laser turned by 180°: its beam at angle -pi (backwards) points forwards
    pts = demo.scan_points(0)
    r0 = float(demo.scan_ranges[0, 0])
    assert pts[0] == pytest.approx([0.3 + r0, 0.1], abs=1e-6)


def test_without_laser_transform_the_scan_is_at_the_centre(tmp_path: Path) -> None:
    demo = load([basic_events(1.0, laser_tf=False).write(tmp_path / "nol.bag")], tmp_path / "demo")
    assert demo.manifest["scan"]["mounting"]["source"] == "identity"
    assert any("no transform base_link→laser" in n for n in demo.manifest["notes"])


def test_several_connections_for_one_topic(tmp_path: Path) -> None:
    from rosbags.rosbag1 import Writer

    from vagn.sim.bagwrite import ros1_typestore

    ts = ros1_typestore()
    ev = basic_events(2.0)
    path = tmp_path / "conns.bag"
    with Writer(path) as w:
        conns = {}
        for topic, t, build in sorted(ev.items, key=lambda e: e[1]):
            msg = build(ts)
            caller = "/teleop_b" if topic == "/cmd_vel" and (t // (50 * MS)) % 2 else "/teleop_a"
            key = (topic, msg.__msgtype__, caller)
            if key not in conns:
                conns[key] = w.add_connection(topic, msg.__msgtype__, typestore=ts, callerid=caller)
            w.write(conns[key], t, ts.serialize_ros1(msg, msg.__msgtype__))
    demo = load([path], tmp_path / "demo")
    assert demo.manifest["streams"]["cmd"]["messages"] == 40


def test_custom_types_are_ignored_and_undefined_ros2_types_use_the_distro_store(
    tmp_path: Path,
) -> None:
    from rosbags.typesys import get_types_from_msg

    from vagn.sim.bagwrite import ros2_typestore

    ts = ros2_typestore()
    ts.register(get_types_from_msg("float64 level\nstring note", "acme_msgs/msg/Battery"))
    ev = basic_events(2.0)
    for i in range(5):
        ev.add(
            "/battery",
            T0 + i * 100 * MS,
            lambda ts: ts.types["acme_msgs/msg/Battery"](level=0.5, note="ok"),
        )
    bag = ev.write(tmp_path / "humble", "ros2-sqlite3", typestore=ts, store_definitions=False)
    demo = load([bag], tmp_path / "demo")
    assert demo.num_steps == 20


def test_custom_type_with_definition_on_a_ros1_bag(tmp_path: Path) -> None:
    from rosbags.typesys import get_types_from_msg

    from vagn.sim.bagwrite import ros1_typestore

    ts = ros1_typestore()
    ts.register(get_types_from_msg("uint8 state", "acme_msgs/msg/Mode"))
    ev = basic_events(1.0)
    ev.add("/mode", T0, lambda ts: ts.types["acme_msgs/msg/Mode"](state=1))
    demo = load([ev.write(tmp_path / "custom.bag", typestore=ts)], tmp_path / "demo")
    assert "/mode" not in [t["topic"] for t in demo.manifest["streams"].values()]
    assert "/mode" not in demo.manifest["topics"]


def test_nan_odometry_messages_are_skipped_and_counted(tmp_path: Path) -> None:
    ev = basic_events(2.0)
    for i in range(3):
        t = T0 + (500 + i * 20) * MS + 1
        ev.add(
            "/odom",
            t,
            lambda ts, t=t: m.odometry(ts, t, "odom", "base_link", (math.nan, 0, 0), (0, 0, 0)),
        )
    demo = load([ev.write(tmp_path / "nan.bag")], tmp_path / "demo")
    assert demo.manifest["skipped_messages"] == {"odom": 3}
    assert np.isfinite(demo.pose).all()


def test_unstamped_headers_use_record_time(tmp_path: Path) -> None:
    ev = basic_events(1.0)
    ev.items = [
        (topic, t, (lambda ts, b=b, t=t: _zero_stamp(b(ts))) if topic == "/scan" else b)
        for topic, t, b in ev.items
    ]
    demo = load([ev.write(tmp_path / "zero.bag")], tmp_path / "demo")
    assert "record time for 10 unstamped" in demo.manifest["streams"]["scan"]["stamp"]
    assert demo.stamp_ns[0] == T0 + 7 * MS


def _zero_stamp(msg: object) -> object:
    msg.header.stamp.sec = 0  # type: ignore[attr-defined]
    msg.header.stamp.nanosec = 0  # type: ignore[attr-defined]
    return msg


def test_pointcloud_becomes_a_scan_in_the_height_band(tmp_path: Path) -> None:
    ev = basic_events(1.0)
    ev.drop(lambda topic, t: topic == "/scan")
    ev.add(
        "/tf_static",
        T0,
        lambda ts: m.tf_message(
            ts, [m.transform_stamped(ts, T0, "base_link", "velodyne", (0.0, 0.0, 0.4))]
        ),
    )
    # a wall 2 m ahead at ground level, and an overhang at 1.5 m above base (outside the band)
    wall = np.array([[2.0, y, z] for y in np.linspace(-0.5, 0.5, 11) for z in (-0.35, -0.2)])
    roof = np.array([[1.0, 0.0, 1.1]])
    for i in range(10):
        t = T0 + i * 100 * MS + 7 * MS
        ev.add(
            "/velodyne_points",
            t,
            lambda ts, t=t: m.point_cloud(ts, t, "velodyne", np.vstack([wall, roof])),
        )
    demo = load([ev.write(tmp_path / "pc.bag")], tmp_path / "demo")
    s = demo.manifest["scan"]
    assert s["source"] == "pointcloud2" and s["frame_id"] == "base_link"
    ahead = int(round((0.0 - s["angle_min_rad"]) / s["angle_increment_rad"]))
    assert demo.scan_ranges[0, ahead - 1 : ahead + 1].min() == pytest.approx(2.0, abs=1e-6)
    assert np.isfinite(demo.scan_ranges[0]).sum() <= 11
    assert np.nanmin(demo.scan_ranges) >= 2.0 - 1e-6  # the overhang at 1 m is not in the band


def test_pointcloud_reference_binning() -> None:
    """The vectorized binning agrees with pointcloud_to_laserscan's per-point loop."""
    from vagn.ingest.core import _Reader
    from vagn.sim.bagwrite import ros2_typestore

    rng = np.random.default_rng(3)
    pts = rng.uniform(-6, 6, (3000, 3))
    cfg = Config.from_yaml()
    reader = _Reader(cfg, {}, {})
    msg = m.point_cloud(ros2_typestore(), T0, "base_link", pts)
    got, _ = reader._cloud_to_scan(msg, "/p", T0)
    pc = cfg.ingest.pointcloud
    n = math.ceil((pc.angle_max_rad - pc.angle_min_rad) / pc.angle_increment_rad)
    want = np.full(n, np.inf)
    for x, y, z in pts.astype(np.float32).astype(np.float64):
        if z < pc.min_height_m or z > pc.max_height_m:
            continue
        r = math.hypot(x, y)
        a = math.atan2(y, x)
        if r < pc.range_min_m or r > pc.range_max_m or a < pc.angle_min_rad or a > pc.angle_max_rad:
            continue
        i = min(int((a - pc.angle_min_rad) / pc.angle_increment_rad), n - 1)
        want[i] = min(want[i], r)
    np.testing.assert_allclose(got, want.astype(np.float32), rtol=1e-6)
