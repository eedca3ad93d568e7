"""A slow, obvious TrajectoryPlanner written straight from docs/trajectory_planner.md: plain
loops, one trajectory and one point at a time. The fast model is checked against it."""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np

from vagn.planners.case import PlanCase
from vagn.planners.costmap import bresenham, footprint_cells, oriented_footprint
from vagn.planners.trajectory_planner import TpParams


def f32(v: float) -> float:
    return float(np.float32(v))


def fifo_grid(
    case: PlanCase, seeds: list[tuple[int, int]], within: set[tuple[int, int]]
) -> list[list[int]]:
    g = case.grid
    n = g.size_x * g.size_y
    dist = [[n + 1] * g.size_x for _ in range(g.size_y)]
    marked = [[False] * g.size_x for _ in range(g.size_y)]
    queue: deque[tuple[int, int]] = deque()
    for x, y in seeds:
        dist[y][x] = 0
        marked[y][x] = True
        queue.append((x, y))
    while queue:
        x, y = queue.popleft()
        for nx, ny in ((x - 1, y), (x + 1, y), (x, y - 1), (x, y + 1)):
            if not (0 <= nx < g.size_x and 0 <= ny < g.size_y) or marked[ny][nx]:
                continue
            marked[ny][nx] = True
            if int(case.costs[ny, nx]) >= 253 and (nx, ny) not in within:
                dist[ny][nx] = n
                continue
            dist[ny][nx] = dist[y][x] + 1
            queue.append((nx, ny))
    return dist


def seeds_of(case: PlanCase, plan: list[tuple[float, float]]) -> list[tuple[int, int]]:
    res = case.grid.resolution
    dense = [plan[0]]
    last = plan[0]
    for pt in plan[1:]:
        d2 = (pt[0] - last[0]) ** 2 + (pt[1] - last[1]) ** 2
        if d2 > res * res:
            k = math.ceil(math.sqrt(d2) / res)
            for j in range(1, k):
                dense.append(
                    (last[0] + j * (pt[0] - last[0]) / k, last[1] + j * (pt[1] - last[1]) / k)
                )
        dense.append(pt)
        last = pt
    seeds: list[tuple[int, int]] = []
    for px, py in dense:
        cell = case.grid.world_to_map(px, py)
        if cell is not None and int(case.costs[cell[1], cell[0]]) != 255:
            seeds.append(cell)
        elif seeds:
            break
    return seeds


def footprint_cost(case: PlanCase, x: float, y: float, th: float) -> float:
    poly = oriented_footprint(case.footprint, x, y, th)
    cells = []
    for wx, wy in poly:
        cell = case.grid.world_to_map(float(wx), float(wy))
        if cell is None:
            return -1.0
        cells.append(cell)
    worst = 0.0
    for i in range(len(cells)):
        (x0, y0), (x1, y1) = cells[i], cells[(i + 1) % len(cells)]
        for cx, cy in bresenham(x0, y0, x1, y1):
            cost = int(case.costs[cy, cx])
            if cost in (254, 255):
                return -1.0
            worst = max(worst, float(cost))
    return worst


def reference_plan(case: PlanCase) -> tuple[bool, tuple[float, float, float], float]:
    """(ok, the chosen sample, its cost) for one fresh cycle (non-holonomic robots)."""
    p = TpParams.from_params(case.params)
    assert not p.holonomic_robot and not p.heading_scoring and not p.simple_attractor
    g = case.grid
    res = g.resolution
    applied = True if p.meter_scoring is None else bool(p.meter_scoring)
    pb = p.path_distance_bias * (res if applied else 1)
    gb = p.goal_distance_bias * (res if applied else 1)
    # transformGlobalPlan and prunePlan
    r = max(g.size_x * res, g.size_y * res) / 2
    pts = [(float(a), float(b)) for a, b in case.plan[:, :2]]
    yaws = {i: float(t) for i, t in enumerate(case.plan[:, 2])}
    i = 0
    sq = 0.0
    while i < len(pts):
        sq = (case.pose[0] - pts[i][0]) ** 2 + (case.pose[1] - pts[i][1]) ** 2
        if sq <= r * r:
            break
        i += 1
    plan = []
    plan_yaw = []
    while i < len(pts) and sq <= r * r:
        plan.append(pts[i])
        plan_yaw.append(yaws[i])
        sq = (case.pose[0] - pts[i][0]) ** 2 + (case.pose[1] - pts[i][1]) ** 2
        i += 1
    if p.prune_plan:
        while plan and (case.pose[0] - plan[0][0]) ** 2 + (case.pose[1] - plan[0][1]) ** 2 >= 1:
            plan.pop(0)
            plan_yaw.pop(0)
    if not plan:
        return False, (0.0, 0.0, 0.0), -1.0
    x, y, th = (f32(v) for v in case.pose)
    vx, vy, vth = (f32(v) for v in case.vel)
    within = set(footprint_cells(g, oriented_footprint(case.footprint, x, y, th), fill=True))
    seeds = seeds_of(case, plan)
    path = fifo_grid(case, seeds, within)
    goal = fifo_grid(case, seeds[-1:], set())
    n_cells = g.size_x * g.size_y

    def rollout_from(start: tuple[float, float, float], vel0: tuple[float, float, float]) -> Any:
        def run(sx: float, sy: float, sth: float) -> float:
            return rollout(sx, sy, sth, start, vel0)[0]

        return run

    def at_goal(
        p: TpParams, goal_yaw: float, check: Any
    ) -> tuple[bool, tuple[float, float, float], float]:
        err = math.fmod(math.fmod(goal_yaw - case.pose[2], 2 * math.pi) + 2 * math.pi, 2 * math.pi)
        err = err - 2 * math.pi if err > math.pi else err  # angles::shortest_angular_distance
        if abs(err) <= p.yaw_goal_tolerance:
            return True, (0.0, 0.0, 0.0), 0.0
        v0, w0 = case.vel[0], case.vel[2]
        sp = p.sim_period

        def sgn(v: float) -> float:
            return -1.0 if v < 0 else 1.0

        if not (abs(w0) <= 0.01 and abs(v0) <= 0.01 and abs(case.vel[1]) <= 0.01):
            cmd = (
                sgn(v0) * max(0.0, abs(v0) - p.acc_lim_x * sp),
                0.0,
                sgn(w0) * max(0.0, abs(w0) - p.acc_lim_theta * sp),
            )
        else:

            def clamp(w: float) -> float:
                m, big = p.min_in_place_vel_theta, p.max_rotational_vel
                return min(big, max(m, w)) if w > 0 else max(-big, min(-m, w))

            w = clamp(err)
            w = sgn(w) * min(
                max(abs(w), abs(w0) - p.acc_lim_theta * sp), abs(w0) + p.acc_lim_theta * sp
            )
            w = sgn(w) * min(math.sqrt(2 * p.acc_lim_theta * abs(err)), abs(w))
            cmd = (0.0, 0.0, clamp(w))
        cost = check(*cmd)
        return (True, cmd, cost) if cost >= 0 else (False, (0.0, 0.0, 0.0), cost)

    def rollout(
        sx: float,
        sy: float,
        sth: float,
        start: tuple[float, float, float] | None = None,
        vel0: tuple[float, float, float] | None = None,
    ) -> tuple[float, tuple[float, float, float]]:
        n = int(
            max(
                math.hypot(sx, sy) * p.sim_time / p.sim_granularity,
                abs(sth) / p.angular_sim_granularity,
            )
            + 0.5
        )
        n = max(n, 1)
        dt = p.sim_time / n
        px, py, pth = start if start is not None else (x, y, th)
        cvx, cvy, cvth = vel0 if vel0 is not None else (vx, vy, vth)
        occ = pd = gd = 0.0
        end = (px, py, pth)
        for _ in range(n):
            cell = g.world_to_map(px, py)
            if cell is None:
                return -1.0, end
            fc = footprint_cost(case, px, py, pth)
            if fc < 0:
                return -1.0, end
            occ = max(occ, fc, float(case.costs[cell[1], cell[0]]))
            pd, gd = path[cell[1]][cell[0]], goal[cell[1]][cell[0]]
            if pd >= n_cells or gd >= n_cells:
                return -2.0, end
            end = (px, py, pth)

            def ramp(t: float, v: float, a: float) -> float:
                return min(t, v + a * dt) if t - v >= 0 else max(t, v - a * dt)

            cvx, cvy, cvth = (
                ramp(sx, cvx, p.acc_lim_x),
                ramp(sy, cvy, p.acc_lim_y),
                ramp(sth, cvth, p.acc_lim_theta),
            )
            px, py, pth = (
                px + (cvx * math.cos(pth) + cvy * math.cos(math.pi / 2 + pth)) * dt,
                py + (cvx * math.sin(pth) + cvy * math.sin(math.pi / 2 + pth)) * dt,
                pth + cvth * dt,
            )
        return pb * pd + gb * gd + p.occdist_scale * occ, end

    gx, gy = plan[-1]
    if math.hypot(gx - case.pose[0], gy - case.pose[1]) <= p.xy_goal_tolerance:
        return at_goal(p, plan_yaw[-1], rollout_from(case.pose, case.vel))
    vmax = min(p.max_vel_x, math.hypot(gx - x, gy - y) / p.sim_time)
    tw = p.sim_period if p.dwa else p.sim_time
    vx_max = max(min(vmax, vx + p.acc_lim_x * tw), p.min_vel_x)
    vx_min = max(p.min_vel_x, vx - p.acc_lim_x * tw)
    th_max = min(p.max_vel_theta, vth + p.acc_lim_theta * tw)
    th_min = max(p.min_vel_theta, vth - p.acc_lim_theta * tw)
    dvx = (vx_max - vx_min) / (p.vx_samples - 1) if p.vx_samples > 1 else math.inf
    dth = (th_max - th_min) / (p.vtheta_samples - 1) if p.vtheta_samples > 1 else math.inf
    best: tuple[float, float, float] | None = None
    best_cost = -1.0
    sx = vx_min
    for _ in range(p.vx_samples):
        candidates = [0.0]
        t = th_min
        for _ in range(p.vtheta_samples - 1):
            candidates.append(t)
            t += dth
        for sth in candidates:
            cost, _ = rollout(sx, 0.0, sth)
            if cost >= 0 and (cost < best_cost or best_cost < 0):
                best, best_cost = (sx, 0.0, sth), cost
        sx += dvx
    heading = math.inf
    t = th_min
    for _ in range(p.vtheta_samples):
        m = p.min_in_place_vel_theta
        lim = max(t, m) if t > 0 else min(t, -m)
        cost, (ex, ey, eth) = rollout(0.0, 0.0, lim)
        if cost >= 0 and (cost <= best_cost or best_cost < 0) and (t > dth or t < -dth):
            cell = g.world_to_map(
                ex + p.heading_lookahead * math.cos(eth), ey + p.heading_lookahead * math.sin(eth)
            )
            if cell is not None and goal[cell[1]][cell[0]] < heading and t != 0:
                best, best_cost, heading = (0.0, 0.0, lim), cost, goal[cell[1]][cell[0]]
        t += dth
    if best_cost < 0:
        cost, _ = rollout(p.escape_vel, 0.0, 0.0)
        best, best_cost = (p.escape_vel, 0.0, 0.0), (1.0 if cost == -1.0 else cost)
    if best_cost < 0:
        return False, (0.0, 0.0, 0.0), best_cost
    assert best is not None
    return True, best, best_cost
