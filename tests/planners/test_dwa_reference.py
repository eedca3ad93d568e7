"""The vectorised dwa_local_planner model against the slow reference written from the spec.

Randomised small cases (lethal-cell obstacle fields, bent plans, odometry, parameter sets) must
give the same trajectories, costs and choice in both; the reference itself reproduces ROS's own
answers on the golden edge cases.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.planners.dwa_reference import reference_plan
from tests.planners.golden import golden_cases, mismatch
from vagn.planners.case import PlanCase
from vagn.planners.costmap import Grid, bresenham
from vagn.planners.dwa import plan_dwa
from vagn.planners.result import PlanResult
from vagn.planners.rollout import outline_max

SCENARIOS = ("free", "obstacles", "boxed", "goal_behind", "plan_leaves_map", "at_rest")


def build_case(
    *,
    scenario: str,
    res: float = 0.05,
    size: tuple[int, int] = (32, 28),
    origin_shift: tuple[float, float] = (0.0, 0.0),
    pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
    vel: tuple[float, float, float] = (0.2, 0.0, 0.1),
    footprint: float | list[list[float]] = 0.15,
    padding: float = 0.01,
    inflation: tuple[float, float] = (0.2, 5.0),
    obstacles: list[tuple[float, float]] | None = None,
    bends: list[tuple[float, float]] | None = None,
    spacing: float = 0.1,
    params: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """A plan_case.md input around a robot near the middle of a small map.

    `obstacles` are points (robot frame) made lethal; `bends` are (turn, length) pieces of the
    plan, starting at the robot and heading along it (backwards for goal_behind)."""
    sx, sy = size
    ox = -sx * res / 2 + origin_shift[0]
    oy = -sy * res / 2 + origin_shift[1]
    x0, y0, th0 = pose
    lethal: set[tuple[int, int]] = set()

    def mark(wx: float, wy: float) -> None:
        mx, my = math.floor((wx - ox) / res), math.floor((wy - oy) / res)
        if 0 <= mx < sx and 0 <= my < sy:
            lethal.add((mx, my))

    c, s = math.cos(th0), math.sin(th0)
    for ex, ey in obstacles or []:
        mark(x0 + ex * c - ey * s, y0 + ex * s + ey * c)
    if scenario == "boxed":
        # a lethal ring right under the footprint's outline: every trajectory hits it at once
        r = footprint if isinstance(footprint, float) else max(math.hypot(*p) for p in footprint)
        r += padding
        for k in range(72):
            a = 2 * math.pi * k / 72
            for d in (0.75 * r, r, 1.1 * r):
                mark(x0 + d * math.cos(a), y0 + d * math.sin(a))
    heading = th0 + (math.pi if scenario == "goal_behind" else 0.0)
    plan = [[x0, y0]]
    px, py = x0, y0
    for turn, length in bends or [(0.0, 1.0)]:
        heading += turn
        steps = max(1, round(length / spacing))
        for _ in range(steps):
            px += length / steps * math.cos(heading)
            py += length / steps * math.sin(heading)
            plan.append([px, py])
    if scenario == "plan_leaves_map":
        for _ in range(round(2 * max(sx, sy) * res / 0.2)):
            px += 0.2 * math.cos(heading)
            py += 0.2 * math.sin(heading)
            plan.append([px, py])
    case: dict[str, Any] = {
        "planner": "dwa_local_planner",
        "costmap": {
            "size_x": sx,
            "size_y": sy,
            "resolution": res,
            "origin_x": ox,
            "origin_y": oy,
            "lethal_cells": [list(cell) for cell in sorted(lethal)],
        },
        "inflation": {"inflation_radius": inflation[0], "cost_scaling_factor": inflation[1]},
        "footprint_padding": padding,
        "pose": list(pose),
        "vel": [0.0, 0.0, 0.0] if scenario == "at_rest" else list(vel),
        "plan": plan,
        "params": dict(params or {}),
    }
    if isinstance(footprint, float):
        case["robot_radius"] = footprint
    else:
        case["footprint"] = footprint
    return case


def unit(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


@st.composite
def parameter_sets(draw: st.DrawFn) -> dict[str, Any]:
    """DWAPlannerROS parameters, small enough for the reference to stay fast."""
    max_x = draw(unit(0.1, 0.8))
    p: dict[str, Any] = {
        "max_vel_x": max_x,
        "min_vel_x": draw(st.sampled_from([0.0, 0.0, -0.2, 0.05])),
        "max_vel_trans": max_x * draw(st.sampled_from([1.0, 1.0, 1.3, 0.7])),
        "max_vel_theta": draw(unit(0.3, 2.0)),
        "min_vel_theta": draw(st.sampled_from([0.4, 0.0, 0.2])),
        "min_vel_trans": draw(st.sampled_from([0.1, 0.0, 0.05])),
        "acc_lim_x": draw(unit(0.5, 6.0)),
        "acc_lim_theta": draw(unit(0.5, 8.0)),
        "sim_time": draw(unit(0.3, 1.5)),
        "sim_granularity": draw(unit(0.05, 0.2)),
        "angular_sim_granularity": draw(unit(0.1, 0.6)),
        "vx_samples": draw(st.integers(1, 5)),  # 1 is the minimum: it gives 2 samples
        "vth_samples": draw(st.integers(1, 14)),
        "path_distance_bias": draw(st.sampled_from([0.0, 0.6]) | unit(0.0, 1.0)),
        "goal_distance_bias": draw(st.sampled_from([0.0, 0.8]) | unit(0.0, 1.0)),
        "occdist_scale": draw(st.sampled_from([0.0, 0.01]) | unit(0.0, 1.0)),
        "forward_point_distance": draw(st.sampled_from([0.325, 0.0]) | unit(0.0, 0.4)),
    }
    if draw(st.integers(0, 3)) == 0:  # holonomic sampling
        p["max_vel_y"], p["min_vel_y"] = 0.1, -0.1
        p["acc_lim_y"] = draw(unit(0.5, 4.0))
        p["vy_samples"] = draw(st.integers(1, 3))
    else:
        p["max_vel_y"] = p["min_vel_y"] = 0.0
    optional: dict[str, st.SearchStrategy[Any]] = {
        "use_dwa": st.booleans(),
        "controller_frequency": st.sampled_from([10.0, 20.0, 5.0]),
        "twirling_scale": unit(0.0, 1.0),
        "sum_scores": st.booleans(),
        "prune_plan": st.booleans(),
        "cheat_factor": unit(0.5, 4.0),
        "scaling_speed": unit(0.0, 0.5),
        "max_scaling_factor": unit(0.0, 0.5),
        "xy_goal_tolerance": unit(0.0, 0.3),
    }
    for key, strategy in optional.items():
        if draw(st.integers(0, 3)) == 0:
            p[key] = draw(strategy)
    scaling = p.get("scaling_speed", 0.25)
    if abs(p["max_vel_trans"] - scaling) < 1e-3:  # ROS divides by their difference
        p["scaling_speed"] = scaling + 0.01
    return p


@st.composite
def dwa_cases(draw: st.DrawFn) -> dict[str, Any]:
    scenario = draw(st.sampled_from(SCENARIOS))
    res = draw(st.sampled_from([0.05, 0.1, 0.05]))
    cells = (draw(st.integers(16, 36)), draw(st.integers(16, 36)))
    if res == 0.1:
        cells = (cells[0] // 2 + 8, cells[1] // 2 + 8)
    if draw(st.booleans()):
        footprint: float | list[list[float]] = draw(unit(0.05, 0.25))
    else:
        a, b, off = draw(unit(0.05, 0.25)), draw(unit(0.05, 0.18)), draw(unit(-0.05, 0.05))
        footprint = [[-a + off, -b], [-a + off, b], [a + off, b], [a + off, -b]]
    n_obstacles = draw(st.integers(1, 12)) if scenario == "obstacles" else draw(st.integers(0, 2))
    obstacles = [(draw(unit(-1.2, 1.6)), draw(unit(-1.2, 1.2))) for _ in range(n_obstacles)]
    bends = [(draw(unit(-1.2, 1.2)), draw(unit(0.05, 1.0))) for _ in range(draw(st.integers(1, 4)))]
    at_zero = draw(st.integers(0, 4)) == 0
    vel = (
        (0.0, 0.0, 0.0)
        if at_zero
        else (draw(unit(-0.2, 0.9)), draw(st.sampled_from([0.0, 0.0, 0.05])), draw(unit(-1.5, 1.5)))
    )
    case = build_case(
        scenario=scenario,
        res=res,
        size=cells,
        origin_shift=(draw(unit(-0.2, 0.2)), draw(unit(-0.2, 0.2))),
        pose=(draw(unit(-0.1, 0.1)), draw(unit(-0.1, 0.1)), draw(unit(-math.pi, math.pi))),
        vel=vel,
        footprint=footprint,
        padding=draw(st.sampled_from([0.01, 0.0, 0.05])),
        inflation=(draw(unit(0.0, 0.35)), draw(unit(1.0, 10.0))),
        obstacles=obstacles,
        bends=bends,
        spacing=draw(unit(0.02, 0.3)),
        params=draw(parameter_sets()),
    )
    goal, (x, y, _) = case["plan"][-1], case["pose"]
    tolerance = case["params"].get("xy_goal_tolerance", 0.1)
    if math.hypot(goal[0] - x, goal[1] - y) <= tolerance:  # the reference has no stop-and-rotate
        case["params"]["xy_goal_tolerance"] = 0.0
    return case


def assert_same(fast: PlanResult, ref: PlanResult) -> None:
    assert [(t.vx, t.vy, t.vth) for t in fast.trajectories] == [
        (t.vx, t.vy, t.vth) for t in ref.trajectories
    ]
    for i, (a, b) in enumerate(zip(fast.trajectories, ref.trajectories)):
        assert a.cost == pytest.approx(b.cost, rel=1e-12, abs=1e-12), i
        assert a.critics.keys() == b.critics.keys(), i
        for name in a.critics:
            assert a.critics[name] == pytest.approx(b.critics[name], rel=1e-12, abs=1e-12), (
                i,
                name,
            )
    assert (fast.ok, fast.best_index) == (ref.ok, ref.best_index)
    assert fast.cmd == ref.cmd
    assert fast.best_cost == pytest.approx(ref.best_cost, rel=1e-12, abs=1e-12)


@pytest.mark.slow
@settings(
    max_examples=1000,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
@given(dwa_cases())
def test_fast_model_chooses_what_the_reference_chooses(case: dict[str, Any]) -> None:
    parsed = PlanCase.from_dict(case)
    assert_same(plan_dwa(parsed), reference_plan(parsed))


@pytest.mark.parametrize(
    ("scenario", "params", "check"),
    [
        (
            "free",
            {"vx_samples": 1, "vth_samples": 1, "min_vel_trans": 0.0},
            "vx_samples 1: 2 values",
        ),
        ("at_rest", {}, "no turning in place from standstill"),
        ("boxed", {}, "every trajectory invalid"),
        ("goal_behind", {"min_vel_x": -0.2}, "goal behind the robot"),
        ("plan_leaves_map", {"use_dwa": False}, "plan leaving the map, use_dwa false"),
    ],
)
def test_named_scenarios(scenario: str, params: dict[str, Any], check: str) -> None:
    base = {"max_vel_y": 0.0, "min_vel_y": 0.0, "vx_samples": 3, "vth_samples": 6}
    vel = (0.0, 0.0, 0.0) if scenario == "goal_behind" else (0.2, 0.0, 0.1)  # can reverse
    case = build_case(scenario=scenario, vel=vel, params=base | params, obstacles=[(0.6, 0.1)])
    parsed = PlanCase.from_dict(case)
    fast, ref = plan_dwa(parsed), reference_plan(parsed)
    assert_same(fast, ref)
    if scenario == "free":
        assert sorted({t.vx for t in fast.trajectories}) == pytest.approx([0.075, 0.325]), check
    if scenario == "at_rest":
        assert fast.trajectories and all(t.vx >= 0.1 - 1e-4 for t in fast.trajectories), check
    if scenario == "boxed":
        assert not fast.ok and fast.trajectories, check
        assert all(t.cost == -6.0 for t in fast.trajectories), check
    if scenario == "goal_behind":
        assert any(t.vx < 0 for t in fast.trajectories), check


EDGE_CASES = [c for c in golden_cases("dwa_local_planner") if c["id"].startswith("edge/")]


@pytest.mark.parametrize("golden", EDGE_CASES, ids=[c["id"] for c in EDGE_CASES])
def test_reference_reproduces_ros_on_the_edge_cases(golden: dict[str, Any]) -> None:
    result = reference_plan(PlanCase.from_dict(golden["case"]))
    assert mismatch(result, golden["expected"]) is None, mismatch(result, golden["expected"])


@settings(max_examples=60, deadline=None, derandomize=True)
@given(st.integers(0, 2**32 - 1))
def test_outline_walk_matches_bresenham(seed: int) -> None:
    """The closed-form outline walk against LineIterator's, on random polygons and costs."""
    rng = np.random.default_rng(seed)
    grid = Grid(23, 17, 0.05, -0.5, -0.4)
    costs = rng.integers(0, 254, size=(17, 23)).astype(np.uint8)
    costs[rng.integers(0, 17, 4), rng.integers(0, 23, 4)] = rng.choice([254, 255], 4)
    n, nv = 40, int(rng.integers(3, 7))
    fx, fy = rng.uniform(-0.4, 0.4, (n, nv)), rng.uniform(-0.4, 0.4, (n, nv))
    x, y, th = rng.uniform(-0.6, 0.8, n), rng.uniform(-0.5, 0.5, n), rng.uniform(-4, 4, n)
    worst, valid = outline_max(grid, costs, fx, fy, x, y, th)
    for i in range(n):
        c, s = math.cos(th[i]), math.sin(th[i])
        corners = [(x[i] + (a * c - b * s), y[i] + (a * s + b * c)) for a, b in zip(fx[i], fy[i])]
        cells = [grid.world_to_map(px, py) for px, py in corners]
        if grid.world_to_map(x[i], y[i]) is None or None in cells:
            assert not valid[i]
            continue
        walk = [
            cell
            for j in range(nv)
            for cell in bresenham(*cells[j], *cells[(j + 1) % nv])  # type: ignore[misc]
        ]
        top = max(int(costs[cy, cx]) for cx, cy in walk)
        assert valid[i] == (top < 254)
        if valid[i]:
            assert worst[i] == top
