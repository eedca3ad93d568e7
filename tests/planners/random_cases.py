"""Random planning situations (plan_case.md dicts) for fast-vs-reference tests: small maps,
obstacle discs, bent plans, random velocities and parameter sets, and the edge cases that
matter (minimum sample counts, zero velocity, every trajectory blocked, goal behind)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

JACKAL = [[-0.21, -0.165], [-0.21, 0.165], [0.21, 0.165], [0.21, -0.165]]


def random_tp_case(seed: int) -> dict[str, Any]:
    rng = np.random.default_rng(seed)
    kind = (
        seed % 8
    )  # 0 plain, 1 min samples, 2 at rest, 3 boxed in, 4 goal behind, 5 at the goal, 6..7 plain
    res = float(rng.choice([0.05, 0.1]))
    size = int(rng.integers(30, 56))
    origin = -size * res / 2 + float(rng.uniform(-0.2, 0.2))
    lethal: set[tuple[int, int]] = set()

    def disc(cx: float, cy: float, r: float) -> None:
        for mx in range(size):
            for my in range(size):
                wx, wy = origin + (mx + 0.5) * res, origin + (my + 0.5) * res
                if (wx - cx) ** 2 + (wy - cy) ** 2 <= r * r:
                    lethal.add((mx, my))

    for _ in range(int(rng.integers(0, 6))):
        r = float(rng.uniform(0.05, 0.3))
        ang = float(rng.uniform(-math.pi, math.pi))
        dist = float(rng.uniform(0.5, size * res / 2))
        disc(dist * math.cos(ang), dist * math.sin(ang), r)
    if kind == 3:  # a closed ring: nothing can move
        for a in np.linspace(-math.pi, math.pi, 72, endpoint=False):
            disc(0.45 * math.cos(a), 0.45 * math.sin(a), 0.06)
    heading = float(rng.uniform(-0.6, 0.6)) + (math.pi if kind == 4 else 0.0)
    length = (
        float(rng.uniform(0.5, size * res / 2 + 0.5))
        if kind != 5
        else float(rng.uniform(0.05, 0.2))
    )
    pts, x, y = [], float(rng.uniform(-0.1, 0.1)), float(rng.uniform(-0.1, 0.1))
    step = float(rng.uniform(0.03, 0.15))
    bend = float(rng.uniform(-0.1, 0.1))
    goal_yaw = float(rng.uniform(-math.pi, math.pi))
    for _ in range(max(2, int(length / step))):
        pts.append([x, y, goal_yaw] if kind == 5 else [x, y])
        x += step * math.cos(heading)
        y += step * math.sin(heading)
        heading += bend
    vx = 0.0 if kind == 2 else float(rng.uniform(-0.05, 1.2))
    vth = 0.0 if kind == 2 else float(rng.uniform(-1.0, 1.0))
    params: dict[str, Any] = {
        "dwa": bool(rng.random() < 0.8),
        "max_vel_x": float(rng.uniform(0.2, 2.0)),
        "min_vel_x": float(rng.choice([0.0, 0.1])),
        "max_vel_theta": float(rng.uniform(0.7, 2.2)),
        "min_vel_theta": -float(rng.uniform(0.7, 2.2)),
        "min_in_place_vel_theta": float(rng.uniform(0.1, 0.5)),
        "acc_lim_x": float(rng.uniform(1.0, 10.0)),
        "acc_lim_theta": float(rng.uniform(1.0, 20.0)),
        "holonomic_robot": False,
        "escape_vel": -float(rng.uniform(0.05, 0.5)),
        "sim_time": float(rng.uniform(0.5, 1.5)),
        "sim_granularity": float(rng.uniform(0.05, 0.12)),
        "angular_sim_granularity": float(rng.uniform(0.05, 0.2)),
        "vx_samples": int(rng.integers(3, 7)),
        "vtheta_samples": int(rng.integers(3, 9)),
        "meter_scoring": bool(rng.random() < 0.8),
        "occdist_scale": float(rng.uniform(0, 1)),
        "path_distance_bias": float(rng.uniform(0, 1)),
        "goal_distance_bias": float(rng.uniform(0, 1)),
        "controller_frequency": float(rng.choice([10.0, 20.0])),
    }
    if kind == 5:
        params["xy_goal_tolerance"] = 0.25
        params["yaw_goal_tolerance"] = float(rng.uniform(0.05, 0.5))
        if rng.random() < 0.5:
            vx = vth = 0.0  # stopped: rotate toward the goal's yaw
    if kind == 1:
        params["vx_samples"] = int(rng.choice([1, 3]))
        params["vtheta_samples"] = int(rng.choice([1, 3]))
    footprint: dict[str, Any] = (
        {"footprint": JACKAL}
        if rng.random() < 0.6
        else {"robot_radius": float(rng.uniform(0.1, 0.3))}
    )
    return {
        "planner": "trajectory_planner",
        "costmap": {
            "size_x": size,
            "size_y": size,
            "resolution": res,
            "origin_x": origin,
            "origin_y": origin,
            "lethal_cells": sorted([list(c) for c in lethal]),
        },
        "inflation": {
            "inflation_radius": float(rng.uniform(0.0, 0.5)),
            "cost_scaling_factor": float(rng.uniform(1, 15)),
        },
        **footprint,
        "footprint_padding": float(rng.uniform(0.0, 0.05)),
        "pose": [
            0.0,
            0.0,
            float(rng.uniform(-math.pi, math.pi)) if kind == 4 else float(rng.uniform(-0.3, 0.3)),
        ],
        "vel": [vx, 0.0, vth],
        "plan": pts,
        "params": params,
    }
