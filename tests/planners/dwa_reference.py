"""A slow, obvious model of dwa_local_planner, written straight from docs/dwa_local_planner.md.

One trajectory at a time, one point at a time, plain Python loops: the check on the vectorised
`vagn.planners.dwa`. It shares only the case parsing (costmap, inflation, footprint) and the
Bresenham walk with it; the plan handling, sampling, rollouts, MapGrid and critics are written
again here from that page's sections (cited as §n). Where the page simplifies ROS, ROS wins,
and the comment says so.
"""

from __future__ import annotations

import itertools
import math
from collections import deque
from collections.abc import Sequence
from typing import Any

import numpy as np

from vagn.planners.case import PlanCase
from vagn.planners.costmap import bresenham
from vagn.planners.result import PlanResult, ScoredSample

# §1.1 defaults, and the private / outside-namespace ones
DEFAULTS: dict[str, Any] = {
    "max_vel_trans": 0.55,
    "min_vel_trans": 0.1,
    "max_vel_x": 0.55,
    "min_vel_x": 0.0,
    "max_vel_y": 0.1,
    "min_vel_y": -0.1,
    "max_vel_theta": 1.0,
    "min_vel_theta": 0.4,
    "acc_lim_x": 2.5,
    "acc_lim_y": 2.5,
    "acc_lim_theta": 3.2,
    "prune_plan": False,
    "xy_goal_tolerance": 0.1,
    "sim_time": 1.7,
    "sim_granularity": 0.025,
    "angular_sim_granularity": 0.1,
    "path_distance_bias": 0.6,
    "goal_distance_bias": 0.8,
    "occdist_scale": 0.01,
    "twirling_scale": 0.0,
    "forward_point_distance": 0.325,
    "scaling_speed": 0.25,
    "max_scaling_factor": 0.2,
    "vx_samples": 3,
    "vy_samples": 10,
    "vth_samples": 20,
    "use_dwa": True,
    "sum_scores": False,
    "cheat_factor": 1.0,
}


def f32(v: float) -> float:
    """A value held in an Eigen::Vector3f (§2: float32)."""
    return float(np.float32(v))


def sqdist(a: Sequence[float], b: Sequence[float]) -> float:
    """(a − b)² summed over x and y, with products (as ROS writes it)."""
    dx, dy = a[0] - b[0], a[1] - b[1]
    return dx * dx + dy * dy


def through_quaternion(yaw: float) -> float:
    """§3.3, item 5: a yaw (or an angular velocity) sent through a tf2 quaternion and read back."""
    z, w = math.sin(yaw / 2), math.cos(yaw / 2)
    return math.atan2(2 * (w * z), w * w - z * z)


class Map:
    """The costmap as the critics see it (§4.4 worldToMap, cost look-ups)."""

    def __init__(self, case: PlanCase) -> None:
        g = case.grid
        self.sx, self.sy, self.res, self.ox, self.oy = (
            g.size_x,
            g.size_y,
            g.resolution,
            g.origin_x,
            g.origin_y,
        )
        self.costs = case.costs

    def cell(self, x: float, y: float) -> tuple[int, int] | None:
        if x < self.ox or y < self.oy:
            return None
        mx, my = int((x - self.ox) / self.res), int((y - self.oy) / self.res)
        return (mx, my) if mx < self.sx and my < self.sy else None

    def cost(self, c: tuple[int, int]) -> int:
        return int(self.costs[c[1], c[0]])


# ---------------------------------------------------------------------------------------------
# §4 MapGrid


def densify(plan: list[tuple[float, float]], res: float) -> list[tuple[float, float]]:
    """§4.2 adjustPlanResolution."""
    if not plan:
        return []
    out = [plan[0]]
    for prev, cur in itertools.pairwise(plan):
        sq = sqdist(cur, prev)
        if sq > res * res:
            k = math.ceil(math.sqrt(sq) / res)
            dx, dy = (cur[0] - prev[0]) / k, (cur[1] - prev[1]) / k
            for j in range(1, k):
                out.append((prev[0] + j * dx, prev[1] + j * dy))
        out.append(cur)
    return out


def first_run_cells(m: Map, plan: list[tuple[float, float]]) -> list[tuple[int, int]]:
    """§4.2: the cells of the first run of "in" points (on the map, not 255)."""
    cells: list[tuple[int, int]] = []
    for x, y in densify(plan, m.res):
        c = m.cell(x, y)
        if c is not None and m.cost(c) != 255:
            cells.append(c)
        elif cells:
            break
    return cells


def bfs(m: Map, seeds: list[tuple[int, int]]) -> dict[tuple[int, int], int]:
    """§4.3: FIFO breadth-first search, 4-connected, neighbours x−1, x+1, y−1, y+1; cells of
    253..255 get N and stop; cells never reached read N + 1 (absent from the dict)."""
    n = m.sx * m.sy
    dist: dict[tuple[int, int], int] = {}
    queue: deque[tuple[int, int]] = deque()
    for c in seeds:
        if c not in dist:
            dist[c] = 0
            queue.append(c)
    while queue:
        cx, cy = queue.popleft()
        for nx, ny in ((cx - 1, cy), (cx + 1, cy), (cx, cy - 1), (cx, cy + 1)):
            if not (0 <= nx < m.sx and 0 <= ny < m.sy) or (nx, ny) in dist:
                continue
            if m.cost((nx, ny)) >= 253:
                dist[(nx, ny)] = n
            else:
                dist[(nx, ny)] = dist[(cx, cy)] + 1
                queue.append((nx, ny))
    return dist


def grid_cost(
    m: Map,
    dist: dict[tuple[int, int], int],
    points: list[tuple[float, float, float]],
    shift: float,
    stop_on_failure: bool,
) -> float:
    """§4.4: the grid value at the last (nose-shifted) point; −4 off the map, and for path/goal
    −3 on an obstacle cell, −2 on an unreachable one."""
    n = m.sx * m.sy
    value = 0.0
    for x, y, th in points:
        if shift != 0.0:
            x, y = x + shift * math.cos(th), y + shift * math.sin(th)
        c = m.cell(x, y)
        if c is None:
            return -4.0
        value = float(dist.get(c, n + 1))
        if stop_on_failure and value == n:
            return -3.0
        if stop_on_failure and value == n + 1:
            return -2.0
    return value


# ---------------------------------------------------------------------------------------------
# §2 trajectory generation


def iterate(lo: float, hi: float, n: int) -> list[float]:
    """§2.2 VelocityIterator: a running sum (double) from lo, 0.0 where it crosses zero, hi."""
    if lo == hi:
        return [lo]
    n = max(2, n)
    step = (hi - lo) / (n - 1)
    out = []
    c = lo
    for _ in range(n - 1):
        out.append(c)
        nxt = c + step
        if c < 0 and nxt > 0:
            out.append(0.0)
        c = nxt
    out.append(hi)
    return out


def toward(target: float, v: float, acc: float, dt: float) -> float:
    """§2.4 use_dwa False: move toward the sample by at most acc·dt."""
    return f32(min(target, v + acc * dt)) if v < target else f32(max(target, v - acc * dt))


def rollout(
    prm: dict[str, Any],
    pos: tuple[float, float, float],
    vel: tuple[float, float, float],
    sample: tuple[float, float, float],
    acc: tuple[float, float, float],
) -> tuple[tuple[float, float, float], list[tuple[float, float, float]]] | None:
    """§2.3 rejection and §2.4 integration: (stored velocity, points), or None if rejected."""
    vx, vy, vth = sample
    vmag = math.hypot(vx, vy)
    eps = 1e-4
    min_trans, min_theta = float(prm["min_vel_trans"]), float(prm["min_vel_theta"])
    max_trans = float(prm["max_vel_trans"])
    if (min_trans >= 0 and vmag + eps < min_trans) and (
        min_theta >= 0 and abs(vth) + eps < min_theta
    ):
        return None
    if max_trans >= 0 and vmag - eps > max_trans:
        return None
    sim_time = float(prm["sim_time"])
    n = math.ceil(
        max(
            vmag * sim_time / float(prm["sim_granularity"]),
            abs(vth) * sim_time / float(prm["angular_sim_granularity"]),
        )
    )
    if n == 0:
        return None
    dt = sim_time / n
    use_dwa = bool(prm["use_dwa"])
    v = (
        sample
        if use_dwa
        else (
            toward(vx, vel[0], acc[0], dt),
            toward(vy, vel[1], acc[1], dt),
            toward(vth, vel[2], acc[2], dt),
        )
    )
    stored = v
    x, y, th = pos
    points = []
    for _ in range(n):
        points.append((x, y, th))
        if not use_dwa:
            v = (
                toward(vx, v[0], acc[0], dt),
                toward(vy, v[1], acc[1], dt),
                toward(vth, v[2], acc[2], dt),
            )
        # the page writes −vy·sinθ; ROS computes vy·cos(π/2 + θ), which rounds differently
        nx = x + (v[0] * math.cos(th) + v[1] * math.cos(math.pi / 2 + th)) * dt
        ny = y + (v[0] * math.sin(th) + v[1] * math.sin(math.pi / 2 + th)) * dt
        x, y, th = f32(nx), f32(ny), f32(th + v[2] * dt)
    return stored, points


# ---------------------------------------------------------------------------------------------
# §3.4 obstacle cost


def point_cost(
    m: Map, footprint: list[tuple[float, float]], x: float, y: float, th: float
) -> float:
    c, s = math.cos(th), math.sin(th)
    corners = [(x + (fx * c - fy * s), y + (fx * s + fy * c)) for fx, fy in footprint]
    centre = m.cell(x, y)
    cells = [m.cell(px, py) for px, py in corners]
    if centre is None or any(cell is None for cell in cells):
        return -6.0
    outline = 0
    for i in range(len(cells)):
        a, b = cells[i], cells[(i + 1) % len(cells)]
        assert a is not None and b is not None
        for cx, cy in bresenham(a[0], a[1], b[0], b[1]):
            cost = m.cost((cx, cy))
            if cost in (254, 255):
                return -6.0
            outline = max(outline, cost)
    return float(max(outline, m.cost(centre)))


def obstacle_cost(
    m: Map,
    prm: dict[str, Any],
    footprint: list[tuple[float, float]],
    vel: tuple[float, float, float],
    points: list[tuple[float, float, float]],
) -> float:
    vmag = math.hypot(vel[0], vel[1])
    speed, factor = float(prm["scaling_speed"]), float(prm["max_scaling_factor"])
    scale = 1.0
    if vmag > speed:
        # 1 + factor·(vmag − speed)/(max_vel_trans − speed), in ROS's order of operations
        scale = factor * ((vmag - speed) / (float(prm["max_vel_trans"]) - speed)) + 1.0
    scaled = [(scale * fx, scale * fy) for fx, fy in footprint]
    total = 0.0
    for x, y, th in points:
        pc = point_cost(m, scaled, x, y, th)
        if pc < 0:
            return pc
        total = total + pc if prm["sum_scores"] else max(total, pc)
    return total


# ---------------------------------------------------------------------------------------------
# §6 one cycle


def reference_plan(case: PlanCase) -> PlanResult:
    prm: dict[str, Any] = dict(DEFAULTS)
    prm.update(case.params)
    m = Map(case)
    px, py, pth = case.pose

    # §4.1 the plan near the robot
    radius = max(m.sx * m.res, m.sy * m.res) / 2
    poses = [tuple(map(float, p)) for p in case.plan]
    plan: list[tuple[float, ...]] = []
    i = 0
    while i < len(poses) and sqdist((px, py), poses[i]) > radius * radius:
        i += 1
    prev_inside = True
    while i < len(poses) and prev_inside:
        plan.append(poses[i])
        prev_inside = sqdist((px, py), poses[i]) <= radius * radius
        i += 1
    if prm["prune_plan"]:
        while plan and sqdist((px, py), plan[0]) >= 1.0:
            plan.pop(0)
    if not plan:
        return PlanResult(False, (0.0, 0.0, 0.0), -7.0, -1, [])
    gx, gy = plan[-1][0], plan[-1][1]

    # §2 float32 state
    pos = (f32(px), f32(py), f32(through_quaternion(pth)))
    vel = (f32(case.vel[0]), f32(case.vel[1]), f32(through_quaternion(case.vel[2])))
    acc = (f32(prm["acc_lim_x"]), f32(prm["acc_lim_y"]), f32(prm["acc_lim_theta"]))

    # §3.2 nose point, front plan, alignment switch; §4 grids
    fwd = float(prm["forward_point_distance"])
    xy = [(p[0], p[1]) for p in plan]
    path_dist = bfs(m, first_run_cells(m, xy))
    goal_dist = bfs(m, first_run_cells(m, xy)[-1:])
    bearing = math.atan2(gy - pos[1], gx - pos[0])
    front = xy[:-1] + [(gx + fwd * math.cos(bearing), gy + fwd * math.sin(bearing))]
    front_dist = bfs(m, first_run_cells(m, front)[-1:])
    res = m.res
    p_scale = res * float(prm["path_distance_bias"])
    g_scale = res * float(prm["goal_distance_bias"])
    near_goal = sqdist(pos, (gx, gy)) <= fwd * fwd * float(prm["cheat_factor"])
    scales = {
        "oscillation": 1.0,
        "obstacle": float(prm["occdist_scale"]),
        "goal_front": g_scale,
        "alignment": 0.0 if near_goal else p_scale,
        "path": p_scale,
        "goal": g_scale,
        "twirling": float(prm["twirling_scale"]),
    }

    # §2.1 window, §2.2 samples
    cf = prm.get("controller_frequency")
    horizon = 1.0 / float(cf) if isinstance(cf, (int, float)) and cf > 0 else 0.05
    max_x, max_y = float(prm["max_vel_x"]), float(prm["max_vel_y"])
    min_x, min_y = float(prm["min_vel_x"]), float(prm["min_vel_y"])
    if not prm["use_dwa"]:
        sim_time = float(prm["sim_time"])
        # goal and pose are float32, and so is their difference
        d = math.hypot(f32(f32(gx) - pos[0]), f32(f32(gy) - pos[1]))
        max_x = max(min(max_x, d / sim_time), min_x)
        max_y = max(min(max_y, d / sim_time), min_y)
        horizon = sim_time
    theta = float(prm["max_vel_theta"])
    counts = (int(prm["vx_samples"]), int(prm["vy_samples"]), int(prm["vth_samples"]))
    axes = []
    for k, (lo_lim, hi_lim) in enumerate(((min_x, max_x), (min_y, max_y), (-theta, theta))):
        hi = f32(min(hi_lim, vel[k] + acc[k] * horizon))
        lo = f32(max(lo_lim, vel[k] - acc[k] * horizon))
        axes.append([f32(v) for v in iterate(lo, hi, counts[k])])

    footprint = [(float(a), float(b)) for a, b in case.footprint]
    listed: list[ScoredSample] = []
    best, best_cost = -1, -7.0
    for vx in axes[0]:
        for vy in axes[1]:
            for vth in axes[2]:
                rolled = rollout(prm, pos, vel, (vx, vy, vth), acc)
                if rolled is None:
                    continue
                stored, points = rolled
                # §3.1/§3.3: critics in order, scale 0 skipped, first negative is the cost
                total = 0.0
                critics: dict[str, tuple[float, float]] = {}
                for name in (
                    "oscillation",
                    "obstacle",
                    "goal_front",
                    "alignment",
                    "path",
                    "goal",
                    "twirling",
                ):
                    scale = scales[name]
                    if scale == 0:
                        continue
                    if name == "oscillation":
                        raw = 0.0  # §3.5: a fresh planner has no flags set
                    elif name == "obstacle":
                        raw = obstacle_cost(m, prm, footprint, stored, points)
                    elif name == "goal_front":
                        raw = grid_cost(m, front_dist, points, fwd, False)
                    elif name == "alignment":
                        raw = grid_cost(m, path_dist, points, fwd, False)
                    elif name == "path":
                        raw = grid_cost(m, path_dist, points, 0.0, True)
                    elif name == "goal":
                        raw = grid_cost(m, goal_dist, points, 0.0, True)
                    else:
                        raw = abs(stored[2])
                    critics[name] = (raw, scale)
                    if raw < 0:
                        total = raw
                        break
                    total += raw * scale if raw != 0 else raw
                listed.append(ScoredSample(stored[0], stored[1], stored[2], total, critics))
                if total >= 0 and (best < 0 or total < best_cost):
                    best, best_cost = len(listed) - 1, total
    if best < 0:
        return PlanResult(False, (0.0, 0.0, 0.0), -7.0, -1, listed)
    t = listed[best]
    return PlanResult(True, (t.vx, t.vy, through_quaternion(t.vth)), best_cost, best, listed)
