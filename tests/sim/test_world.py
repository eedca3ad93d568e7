from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tests.sim.courses import straight_course
from vagn.config import Config
from vagn.sim.world import Simulator

CFG = Config()


def test_reset_gives_a_full_observation() -> None:
    sim = Simulator(straight_course(), CFG)
    obs = sim.reset(0)
    assert obs.step == 0 and obs.stamp_ns == sim.stamp_ns(0)
    assert obs.scan_ranges_m.shape == (CFG.sim.lidar.num_beams,)
    assert obs.scan_ranges_m.dtype == np.float32
    assert obs.image is not None and obs.image.shape == (*CFG.sim.camera.image_size, 3)
    assert sim.course.context_names[obs.context] == "GO" and sim.context_name == "GO"
    assert obs.pose == pytest.approx(sim.course.start)
    assert sim.plan.shape[1] == 3


def test_driving_straight_reaches_the_goal_and_then_the_wall() -> None:
    sim = Simulator(straight_course(bins=False), CFG, render=False)
    sim.reset(0)
    reached_at = None
    for k in range(400):
        result = sim.step(1.0, 0.0)
        assert len(result.ticks) == sim.ticks_per_step
        if result.reached_goal and reached_at is None:
            reached_at = k
            assert not result.collided
        if result.collided:
            break
    assert reached_at is not None
    assert result.collided  # the end wall
    assert sim.pose[0] + 0.21 == pytest.approx(8.0, abs=0.06)
    assert sim.step(0.0, 0.0).collided  # sticky
    stamps = [t for t, _ in result.ticks]
    assert np.all(np.diff(stamps) == 10_000_000)


def test_contexts_change_along_the_course() -> None:
    sim = Simulator(straight_course(bins=False), CFG, render=False)
    sim.reset(0)
    seen = []
    for _ in range(140):
        obs = sim.step(1.0, 0.0).observation
        if not seen or seen[-1] != obs.context:
            seen.append(obs.context)
    assert [sim.course.context_names[c] for c in seen] == ["GO", "GH", "GO", "CO", "CN", "CO"]


def test_same_seed_same_world_other_seed_other_noise() -> None:
    def run(seed: int) -> tuple[np.ndarray, np.ndarray]:
        sim = Simulator(straight_course(), CFG)
        sim.reset(seed)
        obs = sim.step(0.5, 0.1).observation
        assert obs.image is not None
        return obs.scan_ranges_m, obs.image

    a, b, c = run(3), run(3), run(4)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert not np.array_equal(a[0], c[0]) and not np.array_equal(a[1], c[1])


def test_start_jitter_and_camera_rate() -> None:
    config = dataclasses.replace(CFG, sim=dataclasses.replace(CFG.sim, camera_rate_hz=10.0))
    sim = Simulator(straight_course(), config)
    obs = sim.reset(1, start_jitter_m=0.1, start_jitter_rad=0.05)
    assert 0 < np.hypot(*(obs.pose[:2] - sim.course.start[:2])) <= 0.15
    assert obs.image is not None
    assert sim.step(0.0, 0.0).observation.image is None
    assert sim.step(0.0, 0.0).observation.image is not None


def test_step_before_reset_is_refused() -> None:
    with pytest.raises(RuntimeError):
        Simulator(straight_course(), CFG, render=False).step(0.0, 0.0)


def test_the_plan_is_fixed_unless_replanning_is_configured() -> None:
    sim = Simulator(straight_course(bins=False), CFG, render=False)
    sim.reset(0)
    first = sim.plan
    for _ in range(sim.plan_every):
        sim.step(1.0, 0.0)
    assert sim.plan is first
    replanning = CFG.with_overrides(sim={"global_planner": {"replan": True}})
    sim = Simulator(straight_course(bins=False), replanning, render=False)
    sim.reset(0)
    for _ in range(sim.plan_every):
        sim.step(1.0, 0.2)
    assert np.hypot(*(sim.plan[0, :2] - sim.pose[:2])) < 0.05
    assert np.hypot(*(sim.plan[-1, :2] - sim.course.goal)) < 1e-9
