from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tests.sim.courses import straight_course
from vagn.config import Config
from vagn.errors import VagnError
from vagn.sim.course import COURSES_DIR, TERRAIN_TYPES, Course
from vagn.sim.geometry import circle_clearance, wall_clearance
from vagn.sim.simulate import Demonstration, demonstrate
from vagn.sim.world import Simulator

CFG = Config()


def _run(course: Course, seed: int = 0, config: Config = CFG) -> Demonstration:
    return demonstrate(Simulator(course, config, render=False), seed)


@pytest.fixture(scope="module")
def default_demo() -> Demonstration:
    return _run(Course.from_yaml())


def _check_behaviour(course: Course, demo: Demonstration, config: Config = CFG) -> None:
    footprint = np.asarray(config.robot.footprint)
    clearance = circle_clearance(demo.poses, footprint, course.circles).min(axis=0)
    for ob, reached in zip(course.obstacles, clearance):
        assert reached == pytest.approx(config.sim.demonstrator.clearance_m[ob.cls], abs=0.05)
    assert wall_clearance(demo.poses, footprint, course.wall_segments).min() > 0.2
    for t, name in enumerate(TERRAIN_TYPES):
        on = demo.terrains == t
        if on.sum() > 20:
            target = config.sim.demonstrator.speed_mps[name]
            assert np.median(demo.commands[on, 0]) == pytest.approx(target, abs=0.1)
            assert np.median(demo.velocities[on, 0]) == pytest.approx(target, abs=0.1)


def test_default_course_demonstration(default_demo: Demonstration) -> None:
    course = Course.from_yaml()
    demo = default_demo
    assert 650 <= demo.num_steps <= 950  # about 750 steps at the scan rate, as in the paper
    _check_behaviour(course, demo)
    end = demo.poses[-1, :2]
    assert np.hypot(*(end - course.goal)) < CFG.sim.goal_tolerance_m
    assert abs(demo.velocities[-1, 0]) < 0.02
    # every context is visited, for long enough to tune it
    counts = np.bincount(demo.contexts, minlength=len(course.context_names))
    assert counts.min() >= 50


def test_the_human_is_smooth_and_noisy_but_not_jerky(default_demo: Demonstration) -> None:
    v = default_demo.commands[:, 0]
    step = 1.5 * CFG.sim.demonstrator.accel_mps2 / CFG.sim.scan_rate_hz
    assert np.abs(np.diff(v)).max() <= step + 1e-9  # a thumb moves the stick smoothly
    cruising = default_demo.terrains == TERRAIN_TYPES.index("grass")
    assert 0.005 < np.std(v[cruising][50:-50]) < 0.06  # some wobble


@pytest.mark.parametrize("seed", [1, 2])
def test_other_seeds_stay_collision_free_and_on_spec(seed: int) -> None:
    course = Course.from_yaml()
    demo = _run(course, seed)
    _check_behaviour(course, demo)


@pytest.mark.parametrize("name", ["l_course", "s_course"])
def test_the_other_courses(name: str) -> None:
    course = Course.from_yaml(COURSES_DIR / f"{name}.yaml")
    demo = _run(course)
    _check_behaviour(course, demo)
    assert np.hypot(*(demo.poses[-1, :2] - course.goal)) < CFG.sim.goal_tolerance_m


def test_the_demonstrator_config_drives_the_behaviour() -> None:
    course = straight_course()
    demo_cfg = dataclasses.replace(
        CFG.sim.demonstrator,
        speed_mps={"grass": 0.9, "cement": 1.1},
        clearance_m={"hostile": 0.25, "nonhostile": 0.2},
    )
    config = dataclasses.replace(CFG, sim=dataclasses.replace(CFG.sim, demonstrator=demo_cfg))
    _check_behaviour(course, _run(course, config=config), config)


def test_missing_speed_for_a_terrain_is_an_error() -> None:
    demo_cfg = dataclasses.replace(CFG.sim.demonstrator, speed_mps={"grass": 0.6})
    config = dataclasses.replace(CFG, sim=dataclasses.replace(CFG.sim, demonstrator=demo_cfg))
    with pytest.raises(VagnError, match="no speed for terrain 'cement'"):
        _run(straight_course(), config=config)
