"""Behavioural properties of the TrajectoryPlanner model (on top of the golden and reference checks)."""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
import pytest

from tests.planners.random_cases import random_tp_case
from vagn.planners.case import PlanCase
from vagn.planners.costmap import INSCRIBED, LETHAL, oriented_footprint
from vagn.planners.rollout import outline_max
from vagn.planners.trajectory_planner import TpParams, TrajectoryPlannerModel, _Samples

BARN = {
    "dwa": True, "max_vel_x": 0.5, "min_vel_x": 0.1, "max_vel_theta": 1.57, "min_vel_theta": -1.57,
    "min_in_place_vel_theta": 0.314, "acc_lim_x": 10.0, "acc_lim_theta": 20.0, "holonomic_robot": False,
    "escape_vel": -0.5, "sim_time": 2.0, "sim_granularity": 0.02, "angular_sim_granularity": 0.02,
    "vx_samples": 6, "vtheta_samples": 20, "meter_scoring": True, "occdist_scale": 0.1,
    "path_distance_bias": 0.75, "goal_distance_bias": 1.0, "controller_frequency": 20.0,
}  # fmt: skip


def straight_case(
    params: dict[str, Any],
    lethal: list[list[int]] | None = None,
    radius: float = 0.3,
    vel: tuple[float, float] = (0.0, 0.0),
) -> dict[str, Any]:
    return {
        "planner": "trajectory_planner",
        "costmap": {"size_x": 160, "size_y": 120, "resolution": 0.05, "origin_x": -2.0, "origin_y": -3.0, "lethal_cells": lethal or []},
        "inflation": {"inflation_radius": radius, "cost_scaling_factor": 10.0},
        "footprint": [[-0.21, -0.165], [-0.21, 0.165], [0.21, 0.165], [0.21, -0.165]],
        "footprint_padding": 0.1, "pose": [0.0, 0.0, 0.0], "vel": [vel[0], 0.0, vel[1]],
        "plan": [[0.05 * i, 0.0] for i in range(110)], "params": params,
    }  # fmt: skip


def chosen_points(model: TrajectoryPlannerModel, sample: tuple[float, float, float]) -> np.ndarray:
    """The rolled-out poses of one sample, as the model rolls it out."""
    p, c = model.p, model.case
    n = max(
        1,
        int(
            max(
                math.hypot(sample[0], sample[1]) * p.sim_time / p.sim_granularity,
                abs(sample[2]) / p.angular_sim_granularity,
            )
            + 0.5
        ),
    )
    dt = p.sim_time / n
    x, y, th = (float(np.float32(v)) for v in c.pose)
    vx, vth = float(np.float32(c.vel[0])), float(np.float32(c.vel[2]))
    out = []
    for _ in range(n):
        out.append((x, y, th))
        vx = (
            min(sample[0], vx + p.acc_lim_x * dt)
            if sample[0] - vx >= 0
            else max(sample[0], vx - p.acc_lim_x * dt)
        )
        vth = (
            min(sample[2], vth + p.acc_lim_theta * dt)
            if sample[2] - vth >= 0
            else max(sample[2], vth - p.acc_lim_theta * dt)
        )
        x, y, th = x + vx * math.cos(th) * dt, y + vx * math.sin(th) * dt, th + vth * dt
    return np.array(out)


@pytest.mark.parametrize("seed", range(0, 240, 3))
def test_the_chosen_trajectory_never_enters_lethal_or_inscribed_space(seed: int) -> None:
    """ROS's rules: the outline never crosses a 254/255 cell and the centre never a ≥ 253 cell
    (TrajectoryPlanner allows 253 on the outline; the goal grid rejects it at the centre)."""
    case = PlanCase.from_dict(random_tp_case(seed))
    model = TrajectoryPlannerModel(case)
    result = model.plan()
    if not result.ok or result.best_cost == 1.0:  # nothing valid, or the always-taken backup
        return
    chosen = result.trajectories[result.best_index]
    pts = chosen_points(model, (chosen.vx, chosen.vy, chosen.vth))
    fx = np.broadcast_to(case.footprint[:, 0], (len(pts), len(case.footprint)))
    fy = np.broadcast_to(case.footprint[:, 1], (len(pts), len(case.footprint)))
    worst, valid = outline_max(case.grid, case.costs, fx, fy, pts[:, 0], pts[:, 1], pts[:, 2])
    assert valid.all() and worst.max() < LETHAL
    mx, my, on = case.grid.world_to_map_many(pts[:, 0], pts[:, 1])
    assert on.all() and (case.costs[my, mx] < INSCRIBED).all()


@pytest.mark.parametrize("seed", range(1, 200, 7))
def test_commands_respect_the_limits_and_the_acceleration_window(seed: int) -> None:
    data = random_tp_case(seed)
    case = PlanCase.from_dict(data)
    model = TrajectoryPlannerModel(case)
    plan = model._plan()
    if len(plan) and math.dist(plan[-1, :2], case.pose[:2]) <= model.p.xy_goal_tolerance:
        return  # at the goal ROS brakes or rotates in place, outside the sampling window
    result = model.plan()
    if not result.ok:
        assert result.cmd == (0.0, 0.0, 0.0)
        return
    p = TpParams.from_params(data["params"])
    vx, _, vth = result.cmd
    if result.best_cost == 1.0 and vx == p.escape_vel:
        return  # the escape backup ignores the window, as in ROS
    tw = p.sim_period if p.dwa else p.sim_time
    v0, w0 = float(np.float32(case.vel[0])), float(np.float32(case.vel[2]))
    # above max_vel_x only when the odometry itself is so fast that the window's lower end is
    # (ROS does not reorder vx_min and vx_max)
    assert vx <= max(p.max_vel_x, p.min_vel_x, v0 - p.acc_lim_x * tw) + 1e-9
    if vx != 0.0:  # (0 is the rotate-in-place phase)
        assert vx >= p.min_vel_x - 1e-9
        assert vx <= max(v0 + p.acc_lim_x * tw, p.min_vel_x) + 1e-9
        assert (
            vx
            >= min(max(p.min_vel_x, v0 - p.acc_lim_x * tw), max(p.min_vel_x, v0 + p.acc_lim_x * tw))
            - 1e-9
        )
        assert p.min_vel_theta - 1e-9 <= vth <= p.max_vel_theta + 1e-9
        # ROS always tries the straight sample (vth = 0) first, inside the window or not
        assert (
            vth == 0.0
            or w0 - p.acc_lim_theta * tw - 1e-9 <= vth <= w0 + p.acc_lim_theta * tw + 1e-9
        )
    else:  # rotating in place: the window, widened to min_in_place_vel_theta
        assert abs(vth) >= p.min_in_place_vel_theta - 1e-9
        assert abs(vth) <= max(p.max_vel_theta, -p.min_vel_theta, p.min_in_place_vel_theta) + 1e-9


def clearance(
    case: PlanCase, model: TrajectoryPlannerModel, obstacle: tuple[float, float]
) -> float:
    result = model.plan()
    chosen = result.trajectories[result.best_index]
    pts = chosen_points(model, (chosen.vx, chosen.vy, chosen.vth))
    return float(np.min(np.hypot(pts[:, 0] - obstacle[0], pts[:, 1] - obstacle[1])))


def test_a_larger_inflation_radius_never_brings_the_robot_closer() -> None:
    """A bin just beside a straight path: inflating it more keeps the robot at least as far."""
    cells = [[mx, my] for mx in range(60, 64) for my in range(66, 70)]  # around (1.1, 0.4) m
    obstacle = (1.1, 0.4)
    last = -1.0
    for radius in (0.0, 0.1, 0.2, 0.3, 0.4, 0.5):
        params = {**BARN, "occdist_scale": 0.5}
        case = PlanCase.from_dict(straight_case(params, cells, radius, vel=(0.3, 0.0)))
        d = clearance(case, TrajectoryPlannerModel(case), obstacle)
        assert d >= last - 1e-9, (radius, d, last)
        last = d


def test_in_free_space_a_larger_max_vel_x_is_faster() -> None:
    speeds = []
    for vmax in (0.3, 0.6, 1.0, 1.5, 2.0):
        params = {**BARN, "max_vel_x": vmax}
        result = TrajectoryPlannerModel(
            PlanCase.from_dict(straight_case(params, vel=(vmax, 0.0)))
        ).plan()
        speeds.append(result.cmd[0])
    assert all(b > a for a, b in itertools.pairwise(speeds)), speeds


def test_unknown_and_clamped_parameters() -> None:
    from vagn.errors import VagnError

    with pytest.raises(VagnError, match="unknown TrajectoryPlannerROS parameter 'max_vel_xx'"):
        TpParams.from_params({"max_vel_xx": 1.0})
    p = TpParams.from_params({"occdist_scale": 6.0, "acc_lim_theta": 25.0, "pdist_scale": 0.7})
    assert (p.occdist_scale, p.acc_lim_theta, p.path_distance_bias) == (5.0, 20.0, 0.7)
    assert oriented_footprint(np.array([[1.0, 0.0]]), 0.0, 0.0, math.pi / 2) == pytest.approx(
        np.array([[0.0, 1.0]])
    )
    _ = _Samples  # the sample container is exercised through the model above


def goal_case(vel: tuple[float, float], goal_yaw: float) -> PlanCase:
    data = straight_case(BARN, vel=vel)
    data["plan"] = [[0.02 * i, 0.0, goal_yaw] for i in range(8)]  # ends 0.14 m ahead
    data["params"] = {**BARN, "xy_goal_tolerance": 0.25, "yaw_goal_tolerance": 0.157}
    return PlanCase.from_dict(data)


def test_at_the_goal_with_its_yaw_the_command_is_zero() -> None:
    result = TrajectoryPlannerModel(goal_case((0.0, 0.0), 0.1)).plan()
    assert result.ok and result.cmd == (0.0, 0.0, 0.0)


def test_at_the_goal_still_moving_it_brakes_with_the_acceleration_limits() -> None:
    result = TrajectoryPlannerModel(goal_case((0.8, 0.3), 1.0)).plan()
    # 0.8 − 10·0.05 and 0.3 − 20·0.05 < 0 → 0
    assert result.ok and result.cmd[0] == pytest.approx(0.3) and result.cmd[2] == 0.0


def test_at_the_goal_stopped_it_rotates_toward_the_goal_yaw() -> None:
    left = TrajectoryPlannerModel(goal_case((0.0, 0.0), 1.0)).plan()
    # min(W=1.0, max(m, 1.0)) = 1.0; the acceleration window |0| ± 20·0.05 = 1.0; sqrt(2·20·1) > 1
    assert left.ok and left.cmd[:2] == (0.0, 0.0) and left.cmd[2] == pytest.approx(1.0)
    small = TrajectoryPlannerModel(goal_case((0.0, 0.0), -0.2)).plan()
    # a small error: at least min_in_place_vel_theta, toward the goal
    assert small.cmd[2] == pytest.approx(-0.314)
