"""The worked examples of docs/dwa_local_planner.md §9, as unit tests of the dwa_local_planner
model."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from vagn.errors import VagnError
from vagn.planners.case import PlanCase
from vagn.planners.dwa import DwaParams, generate, plan_dwa, velocity_samples, window_samples

F32 = np.float32

#: Limits "A": Noetic defaults with max_vel_y = min_vel_y = 0 (and controller_frequency 20).
LIMITS_A = {"max_vel_y": 0.0, "min_vel_y": 0.0, "controller_frequency": 20.0}


def state(
    vel: tuple[float, float, float], pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
) -> tuple[np.ndarray, np.ndarray]:
    return np.array(pose, dtype=F32), np.array(vel, dtype=F32)


def axis(samples: np.ndarray, k: int) -> list[float]:
    return sorted({float(v) for v in samples[:, k]})


def test_e1_window_and_samples_while_moving() -> None:
    p = DwaParams.from_params(LIMITS_A)
    pos, vel = state((0.3, 0.0, 0.0))
    samples = window_samples(p, pos, vel, pos)
    assert len(samples) == 63
    # float32 bounds: 0.3f − 2.5f·0.05 = 0.17500001…; the middle sample is a running sum
    assert axis(samples, 0) == pytest.approx([0.175, 0.3, 0.425], abs=1e-7)
    assert all(v == float(F32(v)) for v in samples.ravel())
    assert axis(samples, 1) == [0.0]
    vth = [float(v) for v in samples[:21, 2]]
    assert len(vth) == 21 and vth[0] == float(F32(-0.16)) and vth[-1] == float(F32(0.16))
    assert vth[1] == pytest.approx(-0.143158, abs=1e-6)
    assert vth[9] == pytest.approx(-0.008421, abs=1e-6)
    assert vth[10] == 0.0  # inserted where the running sum crosses zero
    assert vth[11] == pytest.approx(0.008421, abs=1e-6)
    assert np.diff(vth[:10]) == pytest.approx([0.32 / 19] * 9, abs=1e-6)
    r = generate(p, pos, vel, samples)
    assert len(r.steps) == 63  # none rejected
    assert sorted(set(r.steps.tolist())) == [12, 21, 29]  # ceil(11.9 / 20.4 / 28.9)
    assert r.steps[samples[:, 0] == F32(0.3)].tolist() == [21] * 21

    one = DwaParams.from_params(LIMITS_A | {"vx_samples": 1})
    assert axis(window_samples(one, pos, vel, pos), 0) == pytest.approx([0.175, 0.425], abs=1e-7)


def test_e2_at_rest_no_turning_in_place() -> None:
    p = DwaParams.from_params(LIMITS_A)
    pos, vel = state((0.0, 0.0, 0.0))
    samples = window_samples(p, pos, vel, pos)
    assert axis(samples, 0) == [0.0, 0.0625, 0.125]
    assert len(samples) == 63
    r = generate(p, pos, vel, samples)
    assert len(r.steps) == 21  # the 42 samples with vx < 0.1 are rejected (|vθ| ≤ 0.16 < 0.4)
    assert set(r.vel[:, 0].tolist()) == {0.125}
    assert set(r.steps.tolist()) == {9}

    holonomic = DwaParams.from_params({"controller_frequency": 20.0})  # vy limits ±0.1
    vy = axis(window_samples(holonomic, pos, vel, pos), 1)
    want = [
        -0.1,
        -0.07778,
        -0.05556,
        -0.03333,
        -0.01111,
        0.0,
        0.01111,
        0.03333,
        0.05556,
        0.07778,
        0.1,
    ]
    assert vy == pytest.approx(want, abs=1e-5)


def test_e3_use_dwa_false_accelerates_along_the_trajectory() -> None:
    p = DwaParams.from_params(LIMITS_A | {"use_dwa": False})
    pos, vel = state((0.3, 0.0, 0.0))
    goal = np.array([1.0, 0.0, 0.0], dtype=F32)  # ≥ 0.935 m: max_vel_x is not lowered
    samples = window_samples(p, pos, vel, goal)
    assert axis(samples, 0) == [0.0, float(F32(0.275)), float(F32(0.55))]
    assert len(axis(samples, 2)) == 21  # [−1, 1] with 0.0 inserted
    straight = samples[(samples[:, 0] == F32(0.55)) & (samples[:, 2] == 0)]
    r = generate(p, pos, vel, straight)
    assert r.steps.tolist() == [38]
    dt = 1.7 / 38
    assert dt == pytest.approx(0.0447368, abs=1e-7)
    assert r.vel[0, 0] == pytest.approx(0.411842, abs=1e-6)  # the command: one step of acc
    x = r.points[0, :, 0]
    # the first position step already uses 0.411842 + 2.5·dt = 0.523684, then 0.55
    assert x[:4] == pytest.approx([0.0, 0.023428, 0.048033, 0.072639], abs=1e-6)
    assert x[1] == float(F32(float(F32(0.3 + 2.5 * dt + 2.5 * dt)) * dt))
    assert x[37] == pytest.approx(0.909218, abs=1e-6)
    assert x[37] == float(F32(x[37]))  # float32 poses


def e4_case(**overrides: Any) -> dict[str, Any]:
    case: dict[str, Any] = {
        "planner": "dwa_local_planner",
        "costmap": {
            "size_x": 200,
            "size_y": 200,
            "resolution": 0.05,
            "origin_x": -5.0,
            "origin_y": -5.0,
            "lethal_cells": [],
        },
        "inflation": {"inflation_radius": 0.55, "cost_scaling_factor": 10.0},
        "robot_radius": 0.2,
        "pose": [0.012, 0.012, 0.0],
        "vel": [0.3, 0.0, 0.0],
        "plan": [[0.012, 0.012], [3.012, 0.012]],
        "params": dict(LIMITS_A),
    }
    case.update(overrides)
    return case


def test_e4_full_scoring_in_free_space() -> None:
    r = plan_dwa(PlanCase.from_dict(e4_case()))
    cost = {(round(t.vx, 3), round(t.vth, 6)): t for t in r.trajectories}
    assert len(r.trajectories) == 63
    s = cost[(0.3, 0.0)]
    assert s.critics["goal"][0] == 51 and s.critics["goal_front"][0] == 50
    assert s.critics["path"][0] == 0 and s.critics["alignment"][0] == 0
    assert {k: v[1] for k, v in s.critics.items()} == pytest.approx(
        {"oscillation": 1.0, "obstacle": 0.01, "goal_front": 0.04, "alignment": 0.03, "path": 0.03,
         "goal": 0.04}
    )  # fmt: skip
    assert s.cost == pytest.approx(4.04)
    assert cost[(0.175, 0.0)].cost == pytest.approx(4.36)
    for vth in (-0.008421, 0.0, 0.008421, 0.025263):
        assert cost[(0.425, vth)].cost == pytest.approx(3.68)
    turn = cost[(0.425, -0.025263)]
    assert [turn.critics[k][0] for k in ("goal", "goal_front", "path", "alignment")] == [
        47,
        47,
        1,
        1,
    ]
    assert turn.cost == pytest.approx(3.82)
    assert cost[(0.425, -0.16)].cost == pytest.approx(4.10)
    assert cost[(0.425, 0.16)].cost == pytest.approx(3.96)
    # the first of the four tied samples wins, not vθ = 0
    assert r.ok and r.best_cost == pytest.approx(3.68)
    assert r.cmd == (float(F32(0.425)), 0.0, pytest.approx(-0.008421, abs=1e-6))
    assert r.trajectories[r.best_index].vth == float(F32(-0.16 + 9 * 0.32 / 19))


def test_e4_alignment_is_switched_off_near_the_goal() -> None:
    near = e4_case(plan=[[0.012, 0.012], [0.3, 0.012]])  # 0.288 m < forward_point_distance
    r = plan_dwa(PlanCase.from_dict(near))
    assert r.trajectories and all("alignment" not in t.critics for t in r.trajectories)
    far = plan_dwa(PlanCase.from_dict(e4_case()))
    assert all("alignment" in t.critics for t in far.trajectories)


def test_e5_inflation_costs_by_cell_offset() -> None:
    def costs(scaling: float) -> np.ndarray:
        case = e4_case(
            costmap={
                "size_x": 41,
                "size_y": 41,
                "resolution": 0.05,
                "origin_x": 0.0,
                "origin_y": 0.0,
                "lethal_cells": [[20, 20]],
            },
            inflation={"inflation_radius": 0.55, "cost_scaling_factor": scaling},
        )
        parsed = PlanCase.from_dict(case)
        assert parsed.inscribed_radius == pytest.approx(0.205879, abs=1e-6)
        return parsed.costs

    c = costs(10.0)

    def at(dx: int, dy: int, grid: np.ndarray = c) -> int:
        return int(grid[20 + dy, 20 + dx])

    assert at(0, 0) == 254
    assert [at(k, 0) for k in range(1, 5)] == [253] * 4
    assert (at(4, 1), at(3, 3), at(5, 0), at(4, 3)) == (251, 236, 162, 162)
    assert (at(6, 0), at(7, 0), at(8, 0), at(10, 0), at(11, 0)) == (98, 59, 36, 13, 8)
    assert at(11, 1) == 0  # d = 11.045 cells is beyond ceil(0.55 / 0.05) = 11
    c3 = costs(3.0)
    assert (at(5, 0, c3), at(8, 0, c3), at(11, 0, c3)) == (220, 140, 89)


def test_velocity_iterator_details() -> None:
    assert velocity_samples(0.3, 0.3, 5) == [0.3]
    assert len(velocity_samples(0.0, 1.0, 1)) == 2  # *_samples = 1 gives two samples
    odd = velocity_samples(-1.0, 1.0, 21)
    assert len(odd) == 22 and 0.0 in odd and min(abs(v) for v in odd if v != 0) < 1e-15
    assert velocity_samples(0.0, -0.075, 3) == [0.0, -0.0375, -0.075]  # lo above hi: downward


def test_parameters() -> None:
    p = DwaParams.from_params({})
    assert (p.max_vel_trans, p.vth_samples, p.sim_period, p.use_dwa) == (0.55, 20, 0.05, True)
    clamped = DwaParams.from_params({"acc_lim_theta": 25.0, "vx_samples": 0, "sim_time": -1})
    assert (clamped.acc_lim_theta, clamped.vx_samples, clamped.sim_time) == (20.0, 1, 0.0)
    assert DwaParams.from_params({"controller_frequency": 10}).sim_period == pytest.approx(0.1)
    assert DwaParams.from_params({"controller_frequency": 0}).sim_period == 0.05
    for bad in ({"vtheta_samples": 20}, {"max_rot_vel": 1.0}, {"no_such_key": 1}):
        with pytest.raises(VagnError, match=next(iter(bad))):
            DwaParams.from_params(bad)
    with pytest.raises(VagnError, match="use_dwa"):
        DwaParams.from_params({"use_dwa": 1})
    with pytest.raises(VagnError, match="vx_samples"):
        DwaParams.from_params({"vx_samples": 2.5})


def goal_case(vel: list[float], goal_yaw: float) -> PlanCase:
    case = e4_case(plan=[[0.012, 0.012, goal_yaw], [0.05, 0.012, goal_yaw]])
    case["vel"] = vel
    case["params"] = {**case["params"], "yaw_goal_tolerance": 0.1}
    return PlanCase.from_dict(case)


def test_goal_within_tolerance_stops_then_rotates() -> None:
    """LatchedStopRotateController: zero at the goal's yaw, braking while moving, then turning."""
    p = DwaParams.from_params(goal_case([0.0, 0.0, 0.0], 0.0).params)
    reached = plan_dwa(goal_case([0.0, 0.0, 0.0], 0.05))
    assert reached.ok and reached.cmd == (0.0, 0.0, 0.0)
    braking = plan_dwa(goal_case([0.3, 0.0, 0.0], 1.0))
    want = max(0.0, float(np.float32(0.3)) - p.acc_lim_x * p.sim_period)
    assert braking.ok and braking.cmd[0] == pytest.approx(want) and braking.cmd[2] == 0.0
    turning = plan_dwa(goal_case([0.0, 0.0, 0.0], -1.0))
    # |Δ| = 1 → clamp to [min_vel_theta, max_vel_theta], the window |0| + A·sp, sqrt(2·A·1)
    w = min(p.max_vel_theta, max(p.min_vel_theta, min(1.0, p.acc_lim_theta * p.sim_period)))
    assert turning.ok and turning.cmd[:2] == (0.0, 0.0) and turning.cmd[2] == pytest.approx(-w)


def test_plan_beyond_the_costmap_gives_no_search() -> None:
    far = e4_case(plan=[[20.0, 0.0], [21.0, 0.0]])
    r = plan_dwa(PlanCase.from_dict(far))
    assert (r.ok, r.cmd, r.best_cost, r.trajectories) == (False, (0.0, 0.0, 0.0), -7.0, [])
    assert math.isclose(r.best_cost, -7.0)
