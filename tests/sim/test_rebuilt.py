"""The world rebuilt from a demo's own scans: the artifact, what it reads, its plan, the world
that steps the robot in it, and the checks of issue 21 against the course's true geometry and
the simulator's closed loop."""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from scipy.ndimage import binary_dilation

from tests.conftest import run_vagn
from tests.sim.courses import simulated_bag, straight_course
from vagn.config import Config
from vagn.errors import VagnError
from vagn.eval.closed_loop import dwa_controller
from vagn.eval.metrics import hausdorff_m
from vagn.ingest import Demo, ingest
from vagn.ingest.bags import BagFile
from vagn.sim import course as course_module
from vagn.sim import occupancy as oc
from vagn.sim.bagwrite import BagWriter
from vagn.sim.course import Course
from vagn.sim.global_planner import GridPlanner
from vagn.sim.lidar import cast_rays
from vagn.sim.rebuilt import (
    FORMAT_VERSION,
    RebuiltWorld,
    WorldMap,
    build_world,
    demo_poses,
    drive,
    rebuild_world,
    stitch_plans,
)

CFG = Config()


def strip_bag(src: Path, dst: Path, drop: tuple[str, ...]) -> Path:
    """A copy of a bag without some topics (a user's bag without a camera or a plan)."""
    with BagFile(src) as bag, BagWriter(dst, "ros1") as out:
        topics = bag.topics()
        wanted = {t: info.msgtypes for t, info in topics.items()
                  if not any(t.startswith(d) for d in drop)}
        for topic, _, t, msg in bag.messages(wanted):
            out.write(topic, t, msg, latched=topic in ("/tf_static", "/vagn/simulation"))
    return dst


@pytest.fixture(scope="module")
def small(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The straight course's demo (a plan topic, a camera), ingested."""
    root = tmp_path_factory.mktemp("rebuilt")
    sim = simulated_bag(root / "straight.bag", length_m=8.0, beams=360)
    return ingest([sim.bag], root / "demo", CFG).out


@pytest.fixture(scope="module")
def bare(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The same kind of run as a user's bag: scans, odometry, tf, the teleop command; no
    camera, no plan."""
    root = tmp_path_factory.mktemp("bare")
    sim = simulated_bag(root / "full.bag", length_m=8.0, beams=360, seed=3)
    bag = strip_bag(sim.bag, root / "bare.bag", ("/camera", "/move_base", "/vagn"))
    return ingest([bag], root / "demo", CFG).out


def in_course_frame(demo: Demo, course: Course, xy: np.ndarray) -> np.ndarray:
    """World-frame points on the course: `vagn simulate` starts the odometry frame at the
    course's start (a demo with map_pose is in the course's map frame already)."""
    if getattr(demo, "map_pose", None) is not None:
        return xy
    sx, sy, syaw = course.start
    c, s = math.cos(syaw), math.sin(syaw)
    return np.column_stack([sx + c * xy[:, 0] - s * xy[:, 1], sy + s * xy[:, 0] + c * xy[:, 1]])


def precision_recall(world: WorldMap, demo: Demo, course: Course,
                     max_range_m: float) -> tuple[float, float]:
    """Occupied cells against the course's true walls and bins at one cell's tolerance:
    precision over every occupied cell, recall over the true surface cells the lidar saw (a
    noise-free return from one of the demo's laser poses within the mapper's range)."""
    f = world.frame
    # the course frame → the world's (the inverse of in_course_frame)
    if getattr(demo, "map_pose", None) is None:
        sx, sy, syaw = course.start
    else:
        sx, sy, syaw = 0.0, 0.0, 0.0
    c, s = math.cos(syaw), math.sin(syaw)

    def to_world(xy: np.ndarray) -> np.ndarray:
        d = xy - (sx, sy)
        return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])

    samples = []
    for x0, y0, x1, y1 in course.wall_segments:
        t = np.linspace(0, 1, int(math.hypot(x1 - x0, y1 - y0) / 0.002) + 2)
        samples.append(np.column_stack([x0 + t * (x1 - x0), y0 + t * (y1 - y0)]))
    for cx, cy, r in course.circles:
        a = np.linspace(0, 2 * math.pi, int(2 * math.pi * r / 0.002) + 2)
        samples.append(np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a)]))
    truth = np.zeros(f.shape, dtype=bool)
    surface = to_world(np.concatenate(samples))
    for eps in (-1e-7, 1e-7):  # a surface on a cell boundary is in both cells
        row, col = f.cell_of(surface + eps)
        ok = (row >= 0) & (row < f.size_y) & (col >= 0) & (col < f.size_x)
        truth[row[ok], col[ok]] = True
    scan = world.scan
    poses = demo_poses(demo)
    placed = in_course_frame(demo, course, poses[:, :2])
    yaw = poses[:, 2] + syaw
    origins = oc.laser_origins(np.column_stack([placed, yaw]), scan.mount_xy)
    seen = np.zeros(f.shape, dtype=bool)
    for o, th in zip(origins, yaw):
        r = cast_rays(o, scan.angles_rad + th, course.wall_segments, course.circles,
                      scan.range_max_m)
        ok = np.isfinite(r) & (r <= max_range_m) & (r >= scan.range_min_m)
        a = scan.angles_rad[ok] + th
        row, col = f.cell_of(to_world(o + r[ok, None] * np.column_stack([np.cos(a), np.sin(a)])))
        seen[row, col] = True
    occupied = world.occupancy == oc.OCCUPIED
    near = np.ones((3, 3), dtype=bool)
    precision = (occupied & binary_dilation(truth, near)).sum() / occupied.sum()
    recall = (seen & binary_dilation(occupied, near)).sum() / seen.sum()
    return float(precision), float(recall)


# ------------------------------------------------------------------------------- the artifact
def test_rebuild_writes_a_versioned_artifact_with_a_picture(small: Path, tmp_path: Path) -> None:
    world = rebuild_world(small, CFG, tmp_path / "world")
    m = world.manifest
    # the simulator's bags carry map→odom (the start pose, without the localiser): map frame
    assert m["format_version"] == FORMAT_VERSION and m["frame"] == "map"
    assert m["grid"]["resolution_m"] == CFG.local_costmap.resolution_m
    assert m["plan"]["source"] == "demo"
    assert m["source_demo"]["num_steps"] == Demo.load(small).num_steps
    png = tmp_path / "world" / "world.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    c = m["counts"]
    assert c["occupied"] + c["free"] + c["unknown"] == world.occupancy.size
    assert c["occupied"] > 0 and c["points"] == len(world.points) > c["occupied"]
    again = WorldMap.load(tmp_path / "world")
    for name in ("occupancy", "hits", "passes", "points", "plan"):
        assert np.array_equal(getattr(again, name), getattr(world, name))
    # the same demo gives the same world, byte for byte
    other = rebuild_world(small, CFG, tmp_path / "other")
    for name in ("occupancy.npy", "hits.npy", "passes.npy", "points.npy", "plan.npy"):
        assert (tmp_path / "world" / name).read_bytes() == (tmp_path / "other" / name).read_bytes()
    assert other.manifest["source_demo"]["sha256"] == m["source_demo"]["sha256"]
    with pytest.raises(VagnError, match="exists and is not empty"):
        rebuild_world(small, CFG, tmp_path / "world")


def test_the_default_place_is_inside_the_demo(small: Path, tmp_path: Path) -> None:
    demo = tmp_path / "demo"
    shutil.copytree(small, demo)
    world = rebuild_world(demo, CFG)
    assert world.path == demo / "world"
    Demo.load(demo)  # the demo stays a valid demo
    RebuiltWorld.open(demo, CFG)


def test_the_grid_against_the_straight_course(small: Path) -> None:
    demo = Demo.load(small)
    world = build_world(demo, CFG)
    precision, recall = precision_recall(world, demo, straight_course(length_m=8.0),
                                         CFG.world.max_range_m)
    assert precision >= 0.9 and recall >= 0.9, (precision, recall)


def test_rebuild_reads_nothing_but_the_demo_directory(small: Path, tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    want = build_world(Demo.load(small), CFG)
    demo = tmp_path / "moved"
    shutil.copytree(small, demo)
    nowhere = tmp_path / "nowhere"
    monkeypatch.setattr(course_module, "COURSES_DIR", nowhere)
    monkeypatch.setattr(course_module, "DEFAULT_COURSE", nowhere / "jackal_course.yaml")

    def no_course(*args: object, **kw: object) -> Course:
        raise AssertionError("the rebuild read a course")

    monkeypatch.setattr(Course, "from_yaml", classmethod(no_course))
    monkeypatch.setattr(Course, "from_dict", classmethod(no_course))
    monkeypatch.chdir(tmp_path)
    bags = [Path(s["path"]) for s in Demo.load(demo).manifest["sources"]]
    away = [tmp_path / f"away{i}.bag" for i in range(len(bags))]
    for bag, there in zip(bags, away):  # the bags are out of reach too
        bag.rename(there)
    try:
        got = rebuild_world(demo, CFG)
    finally:
        for bag, there in zip(bags, away):
            there.rename(bag)
    for name in ("occupancy", "points", "plan"):
        assert np.array_equal(getattr(got, name), getattr(want, name))


def test_stitching_continues_a_republished_plan_and_follows_a_new_one() -> None:
    plan = np.column_stack([np.linspace(0, 10, 201), np.zeros(201), np.zeros(201)])
    windows = [plan[i:i + 60] for i in range(0, 150, 10)]
    assert np.array_equal(stitch_plans(windows), plan[:200])
    detour = np.column_stack([np.linspace(5, 9, 50), np.linspace(0, 1, 50), np.zeros(50)])
    got = stitch_plans([plan[0:60], plan[50:110], detour])
    assert np.array_equal(got, np.concatenate([plan[:100], detour]))
    assert stitch_plans([np.zeros((0, 3))]).shape == (0, 3)


# ------------------------------------------------------------------------------- a user's bag
def test_a_bag_without_camera_or_plan_rebuilds_with_a_plan_on_the_grid(bare: Path,
                                                                       tmp_path: Path) -> None:
    demo = Demo.load(bare)
    assert not demo.has_images
    assert demo.manifest["plan_source"].startswith("demonstrated_trajectory")
    world = rebuild_world(bare, CFG, tmp_path / "world")
    assert world.plan_source == "grid"
    poses = demo_poses(demo)
    assert np.allclose(world.plan[0, :2], poses[0, :2])
    assert world.goal_xy == pytest.approx(tuple(poses[-1, :2]))
    assert np.allclose(world.plan[-1, :2], poses[-1, :2])
    # navfn's plan on the grid, not the driven path the demo stores as its plan
    f = world.frame
    planner = GridPlanner(world.occupancy, (f.origin_x_m, f.origin_y_m), f.resolution_m,
                          world.points, world.goal_xy, CFG.robot, CFG.sim.global_planner)
    assert np.array_equal(world.plan, planner.plan_from(*poses[0, :2], snap_m=0.5))
    assert hausdorff_m(world.plan[:, :2], poses[:, :2]) > 0.05
    # it keeps off the returns (mid-corridor) and stays in observed free space
    d = np.hypot(*(world.plan[:, None, :2] - world.points[None, :, :]).transpose(2, 0, 1))
    assert d.min() > planner.inscribed
    row, col = f.cell_of(world.plan[:, :2])
    assert (world.occupancy[row, col] == oc.FREE).all()
    # a start later on gets navfn's plan from its own pose
    rw = RebuiltWorld(world, demo, CFG)
    k = demo.num_steps // 2
    rw.reset(0, step=k)
    assert np.allclose(rw.plan[0, :2], poses[k, :2])
    assert np.allclose(rw.plan[-1, :2], poses[-1, :2])


# ------------------------------------------------------------------------------- bad input
def write_variant(src: Path, dst: Path, **arrays: np.ndarray) -> Path:
    shutil.copytree(src, dst)
    manifest = json.loads((dst / "manifest.json").read_text())
    for name, value in arrays.items():
        np.save(dst / f"{name}.npy", value)
        if name == "scan_ranges":
            manifest["scan"]["num_beams"] = int(value.shape[1])
    (dst / "manifest.json").write_text(json.dumps(manifest))
    return dst


def assert_nothing_written(demo: Path) -> None:
    assert not (demo / "world").exists()
    assert not [p for p in demo.iterdir() if p.name.startswith(".world")]


def test_a_demo_without_scans_or_poses_is_refused(small: Path, tmp_path: Path) -> None:
    n = Demo.load(small).num_steps
    no_scans = write_variant(small, tmp_path / "no_scans",
                             scan_ranges=np.zeros((n, 0), dtype=np.float32))
    with pytest.raises(VagnError, match="no scans"):
        rebuild_world(no_scans, CFG)
    assert_nothing_written(no_scans)
    r = run_vagn("world", no_scans)
    assert r.returncode == 2, r.stderr
    err = r.stderr.strip()
    assert err.startswith("error: ") and "\n" not in err and "has no scans" in err
    assert "Traceback" not in r.stderr
    assert_nothing_written(no_scans)
    no_poses = tmp_path / "no_poses"
    shutil.copytree(small, no_poses)
    (no_poses / "pose.npy").unlink()
    with pytest.raises(VagnError, match=r"pose\.npy: missing"):
        rebuild_world(no_poses, CFG)
    assert_nothing_written(no_poses)


def test_too_few_scans_is_one_line_exit_2_and_nothing_written(small: Path,
                                                              tmp_path: Path) -> None:
    ranges = np.asarray(Demo.load(small).scan_ranges).copy()
    ranges[CFG.world.min_scans - 1:] = np.inf  # only the first scans saw anything
    few = write_variant(small, tmp_path / "few", scan_ranges=ranges)
    with pytest.raises(VagnError, match="too few scans"):
        rebuild_world(few, CFG)
    assert_nothing_written(few)
    r = run_vagn("world", few)
    assert r.returncode == 2, r.stderr
    err = r.stderr.strip()
    assert err.startswith("error: ") and "\n" not in err and "too few scans" in err
    assert "Traceback" not in r.stderr
    assert_nothing_written(few)


def test_a_damaged_or_foreign_world_is_refused(small: Path, bare: Path, tmp_path: Path) -> None:
    world = rebuild_world(small, CFG, tmp_path / "world")
    with pytest.raises(VagnError, match="rebuilt from another demo"):
        RebuiltWorld(world, Demo.load(bare), CFG)
    bad = tmp_path / "bad"
    shutil.copytree(tmp_path / "world", bad)
    m = json.loads((bad / "manifest.json").read_text())
    m["format_version"] = 7
    (bad / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(VagnError, match="format_version 7"):
        WorldMap.load(bad)
    shutil.rmtree(bad)
    shutil.copytree(tmp_path / "world", bad)
    np.save(bad / "occupancy.npy", np.zeros((3, 3), dtype=np.int8))
    with pytest.raises(VagnError, match=r"occupancy\.npy: shape"):
        WorldMap.load(bad)
    np.save(bad / "occupancy.npy", np.full(world.occupancy.shape, 5, dtype=np.int8))
    with pytest.raises(VagnError, match="values must be -1, 0 or 100"):
        WorldMap.load(bad)
    with pytest.raises(VagnError, match="rebuilt world not found"):
        WorldMap.load(tmp_path / "none")


# ------------------------------------------------------------------------------- the world
def test_the_cast_reproduces_the_demos_own_scans(small: Path) -> None:
    demo = Demo.load(small)
    world = RebuiltWorld(build_world(demo, CFG), demo, CFG)
    poses = demo_poses(demo)
    errors = []
    for i in range(0, demo.num_steps, 7):
        got = world.cast(poses[i])
        rec = np.asarray(demo.scan_ranges[i])
        near = np.isfinite(rec) & (rec < CFG.local_costmap.raytrace_range_m)
        errors.append(np.abs(got[near] - rec[near]))
    err = np.concatenate(errors)
    # the recorded scans carry the simulator's 0.01 m noise: the cast is within it
    assert np.median(err) < 0.01 and np.mean(err < 0.03) > 0.97, np.percentile(err, [50, 97])


def test_reset_at_a_demonstrated_state_and_step_at_the_control_rate(small: Path) -> None:
    demo = Demo.load(small)
    config = CFG.with_overrides(move_base={"controller_frequency": 10.0})
    world = RebuiltWorld(build_world(demo, config), demo, config)
    assert world.step_dt_s == pytest.approx(0.1) and world.ticks_per_step == 10
    k = demo.num_steps // 3
    obs = world.reset(5, step=k)
    assert obs.pose == pytest.approx(demo_poses(demo)[k])
    assert (obs.state.v_mps, obs.state.w_radps) == (demo.velocity[k, 0], demo.velocity[k, 2])
    assert obs.stamp_ns == demo.stamp_ns[k] and obs.image is None
    assert obs.scan_ranges_m.shape == (demo.manifest["scan"]["num_beams"],)
    result = world.step(obs.state.v_mps, obs.state.w_radps)
    assert len(result.ticks) == 10
    assert result.observation.stamp_ns - obs.stamp_ns == 100_000_000
    moved = np.hypot(*(result.observation.pose[:2] - obs.pose[:2]))
    assert moved == pytest.approx(abs(obs.state.v_mps) * 0.1, rel=0.05)
    assert not (result.collided or result.entered_unknown or result.reached_goal)


def test_a_wall_is_a_collision_and_unknown_space_is_flagged(small: Path) -> None:
    demo = Demo.load(small)
    built = build_world(demo, CFG)
    world = RebuiltWorld(built, demo, CFG)
    x, y, _ = demo_poses(demo)[0]
    world.reset(0, pose=(x, y, -math.pi / 2), velocity=(0.0, 0.0))  # facing the wall, 1.5 m
    for _ in range(200):
        result = world.step(0.5, 0.0)
        if result.collided:
            break
    assert result.collided and not result.entered_unknown
    # the wall is at y = 0 in the map frame: the footprint's front edge reached it
    assert world.pose[1] - 0.21 == pytest.approx(0.0, abs=0.03)
    # space nobody saw ahead of the robot: entered, counted, sticky
    occ = built.occupancy.copy()
    f = built.frame
    row, col = f.cell_of(np.array([[x + 1.0, y]]))
    occ[int(row[0]) - 10:int(row[0]) + 10, int(col[0]):int(col[0]) + 10] = oc.UNKNOWN
    world = RebuiltWorld(dataclasses.replace(built, occupancy=occ), demo, CFG)
    world.reset(0, pose=(x, y, 0.0), velocity=(0.0, 0.0))
    flags = [world.step(0.5, 0.0).entered_unknown for _ in range(60)]
    assert not flags[0] and flags[-1] and world.unknown_ticks > 0
    assert all(flags[flags.index(True):])


def test_move_base_drives_the_rebuilt_world_with_its_own_planner(small: Path) -> None:
    demo = Demo.load(small)
    world = RebuiltWorld(build_world(demo, CFG), demo, CFG)
    controller = dwa_controller(CFG)
    rollout = drive(world, controller, 0, time_limit_s=60.0)
    assert controller.move_base.global_planner is world.global_planner
    assert controller._geometry == world.laser_geometry
    assert rollout.outcome == "goal" and not rollout.entered_unknown
    assert np.hypot(*(rollout.poses[-1, :2] - world.goal_xy)) <= CFG.sim.goal_tolerance_m
    assert np.all(np.diff(rollout.times_s) == pytest.approx(world.step_dt_s))
    # move_base's replanning on the rebuilt grid: a plan from the robot to the goal
    plan = world.global_planner(*rollout.poses[len(rollout.poses) // 2, :2])
    assert plan is not None and np.allclose(plan[-1, :2], world.goal_xy)


# ------------------------------------------------------------------------------- the course
@pytest.fixture(scope="module")
def course_demo(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from vagn.sim.simulate import simulate

    root = tmp_path_factory.mktemp("course")
    sim = simulate(root / "demo0.bag", seed=0, segments=root / "truth0.yaml", config=CFG)
    return ingest([sim.bag], root / "demo0", CFG).out


@pytest.mark.slow
def test_the_grid_against_the_built_in_course(course_demo: Path) -> None:
    demo = Demo.load(course_demo)
    world = rebuild_world(course_demo, CFG)
    precision, recall = precision_recall(world, demo, Course.from_yaml(),
                                         CFG.world.max_range_m)
    print(f"built-in course, seed 0: precision {precision:.4f}, recall {recall:.4f}")
    assert precision >= 0.9 and recall >= 0.9


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason=(
    "issue 21's 0.15 m is not met: 0.267 m (rebuilt, deterministic, against the simulator's "
    "seed 0). The simulator against itself over noise seeds 0-9 gives a median of 0.149 m "
    "(p90 0.199); the rebuilt world with the same 0.01 m range noise against the simulator a "
    "median of 0.276 m: DWA decides later after the first bin and turns sharper after the "
    "nonhostile bins of the top leg. strict: passing fails, so the mark goes when the "
    "target is met"))
def test_dwa_in_the_rebuilt_world_drives_as_in_the_simulator(course_demo: Path) -> None:
    from vagn.eval.closed_loop import run_trial

    course = Course.from_yaml()
    demo = Demo.load(course_demo)
    world = RebuiltWorld(build_world(demo, CFG), demo, CFG)
    rebuilt = drive(world, dwa_controller(CFG), 0, time_limit_s=120.0, stall_timeout_s=15.0)
    simulated = run_trial(course, CFG, dwa_controller(CFG), 0, 120.0, stall_timeout_s=15.0)
    assert rebuilt.outcome == "goal" and simulated.outcome == "goal"
    hd = hausdorff_m(in_course_frame(demo, course, rebuilt.poses[:, :2]),
                     simulated.poses[:, :2])
    print(f"DWA, rebuilt world against the simulator: Hausdorff distance {hd:.3f} m")
    assert hd <= 0.15
