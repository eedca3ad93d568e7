from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tests.sim.courses import straight_course, straight_course_dict
from vagn.config import Config
from vagn.errors import VagnError
from vagn.planners.costmap import footprint_radii, padded_footprint
from vagn.sim.course import Course
from vagn.sim.global_planner import obstacle_distance_m, plan_global_path

CFG = Config()


def test_straight_corridor_gives_a_straight_mid_corridor_path() -> None:
    course = straight_course(bins=False)
    path = plan_global_path(course, CFG.robot, CFG.sim.global_planner)
    assert path[0, :2] == pytest.approx(course.start[:2])
    assert path[-1, :2] == pytest.approx(course.goal)
    assert np.abs(path[:, 1] - 1.5).max() < 0.05
    assert np.abs(path[5:-5, 2]).max() < 0.05  # heading along +x
    spacing = np.hypot(*np.diff(path[:, :2], axis=0).T)
    assert spacing.max() < 0.06


def test_bins_are_avoided_only_when_the_static_map_holds_them() -> None:
    course = straight_course()
    inscribed = footprint_radii(padded_footprint(np.asarray(CFG.robot.footprint), 0.1))[0]
    walls_only = plan_global_path(course, CFG.robot, CFG.sim.global_planner)
    assert obstacle_distance_m(course, walls_only[:, :2]).min() < 0  # straight through a bin
    with_bins = dataclasses.replace(CFG.sim.global_planner, include_obstacles=True)
    path = plan_global_path(course, CFG.robot, with_bins)
    assert obstacle_distance_m(course, path[:, :2]).min() > inscribed - 0.03


def test_shipped_course_plans_keep_off_the_walls() -> None:
    course = Course.from_yaml()
    path = plan_global_path(course, CFG.robot, CFG.sim.global_planner)
    assert obstacle_distance_m(course, path[:, :2], bins=False).min() > 0.4
    length = np.hypot(*np.diff(path[:, :2], axis=0).T).sum()
    assert 33.0 < length < 40.0


def test_blocked_goal_and_bad_start_are_clear_errors() -> None:
    data = straight_course_dict(bins=False)
    data["walls"].append([[4.0, 0.0], [4.0, 3.0]])  # a wall across the corridor
    with pytest.raises(VagnError, match="no collision-free path"):
        plan_global_path(Course.from_dict(data), CFG.robot, CFG.sim.global_planner)
    data = straight_course_dict(bins=False)
    data["start"] = [0.1, 1.5, 0.0]
    with pytest.raises(VagnError, match="start .* is not free"):
        plan_global_path(Course.from_dict(data), CFG.robot, CFG.sim.global_planner)
