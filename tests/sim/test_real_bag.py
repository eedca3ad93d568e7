"""Issue 21's real bag: a demo ingested from a bag with scans, drifting odometry, tf and a
teleop command, but no camera, no plan and no map→odom (`tests.sim.real_bag`), gets a rebuilt
world with a plan on its own grid, in which move_base's loop drives to the goal; the person who
walked across the corridor leaves no obstacle behind, the bins do."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.sim.real_bag import PERSON_RADIUS_M, RealBag, record_real_bag
from vagn.eval.closed_loop import dwa_controller
from vagn.eval.metrics import hausdorff_m
from vagn.ingest import Demo, ingest
from vagn.ingest.bags import BagFile
from vagn.sim import occupancy as oc
from vagn.sim.rebuilt import RebuiltWorld, WorldMap, demo_poses, drive, rebuild_world


@pytest.fixture(scope="module")
def real_bag(tmp_path_factory: pytest.TempPathFactory) -> RealBag:
    """The recording and what the recorder knew (true poses, the person's track)."""
    return record_real_bag(tmp_path_factory.mktemp("real_bag") / "real.bag")


@pytest.fixture(scope="module")
def real_demo(real_bag: RealBag) -> Path:
    """The real bag's demo directory, ingested (no world rebuilt in it yet)."""
    return ingest([real_bag.bag], real_bag.bag.parent / "demo", real_bag.config).out


@pytest.fixture(scope="module")
def real_world(real_demo: Path, real_bag: RealBag, tmp_path_factory: pytest.TempPathFactory
               ) -> WorldMap:
    return rebuild_world(real_demo, real_bag.config,
                         tmp_path_factory.mktemp("real_world") / "world")


def _cell_centres(world: WorldMap) -> tuple[np.ndarray, np.ndarray]:
    f = world.frame
    xs = f.origin_x_m + (np.arange(f.size_x) + 0.5) * f.resolution_m
    ys = f.origin_y_m + (np.arange(f.size_y) + 0.5) * f.resolution_m
    return np.meshgrid(xs, ys)


def _person_cells(world: WorldMap, real_bag: RealBag) -> np.ndarray:
    """The cells the person's disc covered, where the mapper placed them (each scan's
    drifting odometry): H×W bools."""
    gx, gy = _cell_centres(world)
    covered = np.zeros(world.occupancy.shape, dtype=bool)
    for k in np.flatnonzero(np.isfinite(real_bag.person_xy[:, 0])):
        (cx, cy), = real_bag.to_odom(int(k), real_bag.person_xy[k:k + 1])
        covered |= np.hypot(gx - cx, gy - cy) <= PERSON_RADIUS_M
    return covered


def test_the_recording_is_a_real_robots_bag(real_bag: RealBag, real_demo: Path) -> None:
    with BagFile(real_bag.bag) as bag:
        topics = {t: sorted(info.msgtypes) for t, info in bag.topics().items()}
    assert topics == {"/scan": ["sensor_msgs/msg/LaserScan"], "/odom": ["nav_msgs/msg/Odometry"],
                      "/tf": ["tf2_msgs/msg/TFMessage"], "/tf_static": ["tf2_msgs/msg/TFMessage"],
                      "/cmd_vel": ["geometry_msgs/msg/Twist"]}
    duration_s = (real_bag.stamps_ns[-1] - real_bag.stamps_ns[0]) / 1e9
    assert 12.0 < duration_s < 25.0
    # the odometry drifts: by the end it is more than 5 cm off the truth
    end = real_bag.to_odom(0, real_bag.true_poses[-1:, :2])[0]
    assert np.hypot(*(real_bag.odom_poses[-1, :2] - end)) > 0.05
    # the person was in the scans for over two seconds
    assert (real_bag.person_hits > 0).sum() > 40
    demo = Demo.load(real_demo)
    assert not demo.has_images and demo.map_to_odom is None
    assert demo.manifest["plan_source"].startswith("demonstrated_trajectory")
    assert np.allclose(demo_poses(demo), demo.pose)


def test_the_world_has_a_plan_on_its_own_grid_to_the_goal(real_world: WorldMap,
                                                          real_demo: Path) -> None:
    demo = Demo.load(real_demo)
    poses = demo_poses(demo)
    assert real_world.plan_source == "grid"
    assert real_world.goal_xy == pytest.approx(tuple(poses[-1, :2]))
    plan = real_world.plan
    assert np.allclose(plan[0, :2], poses[0, :2]) and np.allclose(plan[-1, :2], poses[-1, :2])
    # navfn's path, not the driven one (which the demo keeps as its plan)
    assert hausdorff_m(plan[:, :2], poses[:, :2]) > 0.05
    row, col = real_world.frame.cell_of(plan[:, :2])
    assert (real_world.occupancy[row, col] == oc.FREE).all()


def test_the_person_leaves_no_obstacle_and_the_bins_do(real_world: WorldMap,
                                                       real_bag: RealBag) -> None:
    occupancy, hits, passes = real_world.occupancy, real_world.hits, real_world.passes
    crossed = _person_cells(real_world, real_bag)
    # the person was mapped: cells of their track got returns, many enough to pass
    # world.min_hits on their own ...
    min_hits = real_bag.config.world.min_hits
    assert hits[crossed].sum() > 200 and (hits[crossed] >= min_hits).sum() > 20
    # ... yet were passed through far more often afterwards: none is occupied
    assert not (occupancy[crossed] == oc.OCCUPIED).any()
    ratio = hits[crossed] / np.maximum(hits[crossed] + passes[crossed], 1)
    assert ratio.max() < real_bag.config.world.occupied_ratio
    # the plan runs across where they walked
    row, col = real_world.frame.cell_of(real_world.plan[:, :2])
    assert crossed[row, col].any()
    # every bin is there, where the drifting odometry put it when the robot passed it
    gx, gy = _cell_centres(real_world)
    for ob in real_bag.course.obstacles:
        k = int(np.argmin(np.abs(real_bag.true_poses[:, 0] - ob.x_m)))
        (cx, cy), = real_bag.to_odom(k, np.array([[ob.x_m, ob.y_m]]))
        near = np.hypot(gx - cx, gy - cy) <= ob.radius_m + 0.1
        assert (occupancy[near] == oc.OCCUPIED).sum() >= 10, (ob.x_m, ob.y_m)


def test_move_base_drives_the_real_bags_world_to_the_goal(real_world: WorldMap,
                                                          real_demo: Path,
                                                          real_bag: RealBag) -> None:
    config = real_bag.config
    world = RebuiltWorld(real_world, Demo.load(real_demo), config)
    rollout = drive(world, dwa_controller(config), 0, step=0, time_limit_s=90.0)
    assert rollout.outcome == "goal" and not rollout.entered_unknown
    assert np.hypot(*(rollout.poses[-1, :2] - real_world.goal_xy)) <= config.sim.goal_tolerance_m


def test_a_world_without_map_to_odom_is_in_the_odometry_frame(real_world: WorldMap) -> None:
    assert real_world.manifest["frame"] == "odom"


def test_the_real_bag_gets_a_refined_single_context_set(real_demo: Path, real_bag: RealBag,
                                                        tmp_path: Path) -> None:
    """`vagn tune --closed-loop` on the real bag's demo, one context over the whole recording:
    its world is rebuilt on the way (the plan on its grid), and the context's Eq. 1 set is
    refined there, driven from the recording's own states, with a held-out start."""
    import shutil

    from vagn.segment.segments import from_labels
    from vagn.tune.core import tune

    demo_dir = tmp_path / "demo"
    shutil.copytree(real_demo, demo_dir)
    demo = Demo.load(demo_dir)
    step_s = float(np.median(np.diff(demo.stamp_ns))) / 1e9
    from_labels(("ALL",), demo.stamp_ns, np.zeros(demo.num_steps, dtype=np.int64), step_s,
                "one context").write(demo_dir / "segments.yaml")
    config = real_bag.config.with_overrides(tune={
        "budget": 24, "popsize": 6, "closed_loop": {"budget": 12, "popsize": 6,
                                                    "finalists": 2}})
    result = tune(demo_dir, tmp_path / "lib.yaml", config, closed_loop=True, seed=0)
    world = WorldMap.load(demo_dir / "world")
    assert world.plan_source == "grid" and world.manifest["frame"] == "odom"
    record = result.library.contexts["ALL"].fit["closed_loop"]
    assert not record["fallback"] and record["starts"] >= 3 and record["held_out"] >= 1
    assert record["evaluations"] >= 12 and record["chosen"] in ("refined", "eq1")
    assert record["holdout_refined"]["loss"] <= record["holdout_eq1"]["loss"]
    assert record["train_eq1"]["collisions"] == 0  # the recording's own states are drivable
    whole = result.library.meta["closed_loop"]["whole_demo"]
    assert whole["refined"]["outcome"] == "goal", whole["refined"]["outcome"]
