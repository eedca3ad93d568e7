"""base_local_planner's TrajectoryPlanner (TrajectoryPlannerROS), ROS1 Noetic, as a model.

It follows `docs/trajectory_planner.md`: one control cycle from a fresh planner state
(no oscillation, stuck, rotating or escape flags, no latched goal), the way move_base would run
it on the given costmap, plan, pose and odometry. Within a cycle every sample's rollout is
computed at once with numpy; the choice between samples follows ROS's phase rules exactly.

`meter_scoring`: ROS scales path/goal_distance_bias by the costmap resolution only if an
uninitialised member happens to be set (docs/trajectory_planner.md §1), so the model makes it
explicit: `meter_scoring_applied` (default: the `meter_scoring` parameter, else True, as the
Jackal configuration asks for meter scoring).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from vagn.errors import VagnError
from vagn.planners.case import PlanCase
from vagn.planners.costmap import footprint_cells, oriented_footprint
from vagn.planners.goal_functions import (
    prune_plan,
    shortest_angular_distance,
    sign,
    transform_global_plan,
)
from vagn.planners.mapgrid import path_and_goal_grids
from vagn.planners.result import PlanResult, ScoredSample
from vagn.planners.rollout import outline_max

F32 = np.float32

# BaseLocalPlanner.cfg: name → (default, min, max). dynamic_reconfigure clamps to the range.
CFG: dict[str, tuple[Any, Any, Any]] = {
    "acc_lim_x": (2.5, 0.0, 20.0),
    "acc_lim_y": (2.5, 0.0, 20.0),
    "acc_lim_theta": (3.2, 0.0, 20.0),
    "max_vel_x": (0.55, 0.0, 20.0),
    "min_vel_x": (0.0, 0.0, 20.0),
    "max_vel_theta": (1.0, 0.0, 20.0),
    "min_vel_theta": (-1.0, -20.0, 0.0),
    "min_in_place_vel_theta": (0.4, 0.0, 20.0),
    "sim_time": (1.7, 0.0, 10.0),
    "sim_granularity": (0.025, 0.0, 5.0),
    "angular_sim_granularity": (0.025, 0.0, math.pi / 2),
    "path_distance_bias": (0.6, 0.0, 5.0),
    "goal_distance_bias": (0.8, 0.0, 5.0),
    "occdist_scale": (0.01, 0.0, 5.0),
    "oscillation_reset_dist": (0.05, 0.0, 5.0),
    "escape_reset_dist": (0.10, 0.0, 5.0),
    "escape_reset_theta": (math.pi / 2, 0.0, 5.0),
    "vx_samples": (20, 1, 300),
    "vtheta_samples": (20, 1, 300),
    "heading_lookahead": (0.325, 0.0, 5.0),
    "holonomic_robot": (True, None, None),
    "escape_vel": (-0.1, -2.0, 2.0),
    "dwa": (False, None, None),
    "heading_scoring": (False, None, None),
    "heading_scoring_timestep": (0.1, 0.0, 1.0),
    "simple_attractor": (False, None, None),
    "y_vels": ("-0.3,-0.1,0.1,-0.3", None, None),
}
# read once by TrajectoryPlannerROS::initialize, not reconfigurable
INIT_ONLY: dict[str, Any] = {
    "controller_frequency": 20.0,
    "xy_goal_tolerance": 0.10,
    "yaw_goal_tolerance": 0.05,
    "latch_xy_goal_tolerance": False,
    "prune_plan": True,
    "meter_scoring": None,
    "max_rotational_vel": 1.0,
}
ALIASES = {"pdist_scale": "path_distance_bias", "gdist_scale": "goal_distance_bias"}
IGNORED = {"backup_vel"}  # overridden by escape_vel through the cfg


@dataclass(frozen=True)
class TpParams:
    """The effective TrajectoryPlanner parameters of one cycle (ROS names)."""

    acc_lim_x: float
    acc_lim_y: float
    acc_lim_theta: float
    max_vel_x: float
    min_vel_x: float
    max_vel_theta: float
    min_vel_theta: float
    min_in_place_vel_theta: float
    sim_time: float
    sim_granularity: float
    angular_sim_granularity: float
    path_distance_bias: float
    goal_distance_bias: float
    occdist_scale: float
    oscillation_reset_dist: float
    escape_reset_dist: float
    escape_reset_theta: float
    vx_samples: int
    vtheta_samples: int
    heading_lookahead: float
    holonomic_robot: bool
    escape_vel: float
    dwa: bool
    heading_scoring: bool
    heading_scoring_timestep: float
    simple_attractor: bool
    y_vels: tuple[float, ...]
    controller_frequency: float
    xy_goal_tolerance: float
    yaw_goal_tolerance: float
    latch_xy_goal_tolerance: bool
    prune_plan: bool
    meter_scoring: bool | None
    max_rotational_vel: float

    @property
    def sim_period(self) -> float:
        f = self.controller_frequency
        return 1.0 / f if f > 0 else 0.05

    @classmethod
    def from_params(cls, params: dict[str, Any]) -> TpParams:
        """Effective values: aliases applied, cfg values clamped to their ranges as
        dynamic_reconfigure does, defaults for what is missing; unknown names are errors."""
        given = dict(params)
        for alias, name in ALIASES.items():
            if alias in given:
                value = given.pop(alias)
                given.setdefault(name, value)
        for name in IGNORED:
            given.pop(name, None)
        unknown = sorted(set(given) - set(CFG) - set(INIT_ONLY))
        if unknown:
            raise VagnError(f"params: unknown TrajectoryPlannerROS parameter '{unknown[0]}'")
        values: dict[str, Any] = {}
        for name, (default, lo, hi) in CFG.items():
            value = given.get(name, default)
            if isinstance(default, bool):
                if not isinstance(value, bool):
                    raise VagnError(f"params: '{name}' must be true or false")
            elif name == "y_vels":
                if isinstance(value, str):
                    try:
                        value = tuple(float(v) for v in value.split(","))
                    except ValueError:
                        raise VagnError(
                            "params: 'y_vels' must be comma-separated numbers"
                        ) from None
                else:
                    value = tuple(float(v) for v in value)
            elif isinstance(default, int):
                if (
                    isinstance(value, bool)
                    or not isinstance(value, (int, float))
                    or int(value) != value
                ):
                    raise VagnError(f"params: '{name}' must be an integer")
                value = int(min(max(int(value), lo), hi))
            else:
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise VagnError(f"params: '{name}' must be a number")
                value = float(min(max(float(value), lo), hi))
            values[name] = value
        for name, default in INIT_ONLY.items():
            values[name] = given.get(name, default)
        return cls(**values)

    def as_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass
class _Samples:
    """The candidate commands of one phase, in ROS's order."""

    vx: np.ndarray
    vy: np.ndarray
    vth: np.ndarray  #: the sampled theta velocity (after the in-place clamp in phase R)
    vth_unclamped: np.ndarray


def _ros_yaw_roundtrip(vth: float) -> float:
    """cmd.angular.z goes through tf2 (setRPY then getYaw), as in TrajectoryPlannerROS."""
    qz, qw = math.sin(vth / 2.0), math.cos(vth / 2.0)
    return math.atan2(2.0 * (qw * qz), qw * qw - qz * qz)


class TrajectoryPlannerModel:
    """One TrajectoryPlannerROS cycle on a `PlanCase`, from a fresh planner state."""

    def __init__(self, case: PlanCase, meter_scoring_applied: bool | None = None) -> None:
        self.case = case
        self.p = TpParams.from_params(case.params)
        if self.p.heading_scoring:
            raise VagnError(
                "params: heading_scoring true is not modelled by vagn (ROS default false)"
            )
        applied = meter_scoring_applied
        if applied is None:
            applied = True if self.p.meter_scoring is None else bool(self.p.meter_scoring)
        res = case.grid.resolution
        self.pdist_scale = self.p.path_distance_bias * (res if applied else 1.0)
        self.gdist_scale = self.p.goal_distance_bias * (res if applied else 1.0)
        self.impossible = case.grid.num_cells  # MapGrid::obstacleCosts

    # -- plan ---------------------------------------------------------------------------------
    def _plan(self) -> np.ndarray:
        """transformGlobalPlan, then prunePlan (when prune_plan): the plan findBestPath gets."""
        c = self.case
        plan = transform_global_plan(c.plan, c.pose[0], c.pose[1], c.grid)
        return prune_plan(plan, c.pose[0], c.pose[1]) if self.p.prune_plan else plan

    # -- sampling -----------------------------------------------------------------------------
    def _window(
        self, x: float, y: float, vx: float, vth: float, goal: np.ndarray
    ) -> tuple[float, ...]:
        p = self.p
        max_vel_x = p.max_vel_x
        goal_dist = math.hypot(goal[0] - x, goal[1] - y)
        max_vel_x = min(max_vel_x, goal_dist / p.sim_time)
        tw = p.sim_period if p.dwa else p.sim_time
        vx_max = max(min(max_vel_x, vx + p.acc_lim_x * tw), p.min_vel_x)
        vx_min = max(p.min_vel_x, vx - p.acc_lim_x * tw)
        th_max = min(p.max_vel_theta, vth + p.acc_lim_theta * tw)
        th_min = max(p.min_vel_theta, vth - p.acc_lim_theta * tw)
        with np.errstate(divide="ignore", invalid="ignore"):
            dvx = float(np.float64(vx_max - vx_min) / np.float64(p.vx_samples - 1))
            dth = float(np.float64(th_max - th_min) / np.float64(p.vtheta_samples - 1))
        return vx_min, dvx, th_min, dth

    def _forward_samples(self, vx_min: float, dvx: float, th_min: float, dth: float) -> _Samples:
        p = self.p
        vx, vth = [], []
        sx = vx_min
        for _ in range(p.vx_samples):
            vx.append(sx)
            vth.append(0.0)
            th = th_min
            for _ in range(p.vtheta_samples - 1):
                vx.append(sx)
                vth.append(th)
                th += dth
            sx += dvx
        vy = [0.0] * len(vx)
        if p.holonomic_robot:
            vx += [0.1, 0.1]
            vy += [0.1, -0.1]
            vth += [0.0, 0.0]
        arr = np.asarray
        return _Samples(arr(vx, float), arr(vy, float), arr(vth, float), arr(vth, float))

    def _rotate_samples(self, th_min: float, dth: float) -> _Samples:
        m = self.p.min_in_place_vel_theta
        raw, limited = [], []
        th = th_min
        for _ in range(self.p.vtheta_samples):
            raw.append(th)
            limited.append(max(th, m) if th > 0 else min(th, -m))
            th += dth
        zeros = np.zeros(len(raw))
        return _Samples(zeros, zeros.copy(), np.asarray(limited), np.asarray(raw))

    # -- rollouts -----------------------------------------------------------------------------
    def _score(
        self,
        s: _Samples,
        start: tuple[float, float, float],
        vel: tuple[float, float, float],
        grids: tuple[np.ndarray, np.ndarray],
        plan: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """Costs of a batch of samples (−1 collision/off map, −2 no path), the end poses, and
        each critic's raw value."""
        p, c = self.p, self.case
        n_samples = len(s.vx)
        vmag = np.sqrt(s.vx * s.vx + s.vy * s.vy)
        if p.heading_scoring:
            steps = np.full(n_samples, int(p.sim_time / p.sim_granularity + 0.5))
        else:
            steps = (
                np.maximum(
                    vmag * p.sim_time / p.sim_granularity, np.abs(s.vth) / p.angular_sim_granularity
                )
                + 0.5
            ).astype(np.int64)
        steps = np.maximum(steps, 1)
        dt = p.sim_time / steps
        n_max = int(steps.max())
        xs = np.empty((n_samples, n_max))
        ys = np.empty((n_samples, n_max))
        ths = np.empty((n_samples, n_max))
        x = np.full(n_samples, start[0])
        y = np.full(n_samples, start[1])
        th = np.full(n_samples, start[2])
        vx = np.full(n_samples, vel[0])
        vy = np.full(n_samples, vel[1])
        vth = np.full(n_samples, vel[2])
        for k in range(n_max):
            xs[:, k], ys[:, k], ths[:, k] = x, y, th
            vx = _ramp(s.vx, vx, p.acc_lim_x, dt)
            vy = _ramp(s.vy, vy, p.acc_lim_y, dt)
            vth = _ramp(s.vth, vth, p.acc_lim_theta, dt)
            x = x + (vx * np.cos(th) + vy * np.cos(math.pi / 2 + th)) * dt
            y = y + (vx * np.sin(th) + vy * np.sin(math.pi / 2 + th)) * dt
            th = th + vth * dt
        live = np.arange(n_max)[None, :] < steps[:, None]
        px, py, pth = xs[live], ys[live], ths[live]
        mx, my, on_map = c.grid.world_to_map_many(px, py)
        fx = np.broadcast_to(c.footprint[:, 0], (len(px), len(c.footprint)))
        fy = np.broadcast_to(c.footprint[:, 1], (len(px), len(c.footprint)))
        fc, fc_ok = outline_max(c.grid, c.costs, fx, fy, px, py, pth)
        centre = np.where(
            on_map, c.costs[np.where(on_map, my, 0), np.where(on_map, mx, 0)], 0
        ).astype(np.float64)
        path_grid, goal_grid = grids
        pd = np.where(
            on_map, path_grid[np.where(on_map, my, 0), np.where(on_map, mx, 0)], 0
        ).astype(np.float64)
        gd = np.where(
            on_map, goal_grid[np.where(on_map, my, 0), np.where(on_map, mx, 0)], 0
        ).astype(np.float64)
        if p.simple_attractor:
            gx, gy = plan[-1, 0], plan[-1, 1]
            gd = (px - gx) * (px - gx) + (py - gy) * (py - gy)
            pd = np.zeros_like(gd)
            no_path = np.zeros(len(pd), dtype=bool)
        else:
            no_path = (self.impossible <= gd) | (self.impossible <= pd)
        collide = ~on_map | ~fc_ok
        code_pt = np.where(collide, -1, np.where(no_path, -2, 0))
        occ_pt = np.maximum(np.where(fc_ok, fc, 0.0), centre)

        def per_sample(values: np.ndarray, fill: float) -> np.ndarray:
            out = np.full((n_samples, n_max), fill)
            out[live] = values
            return out

        code = per_sample(code_pt, 0)
        failed = code != 0
        first_fail = np.where(failed.any(axis=1), np.argmax(failed, axis=1), n_max)
        fail_code = np.take_along_axis(code, np.minimum(first_fail, n_max - 1)[:, None], axis=1)[
            :, 0
        ]
        occ = per_sample(occ_pt, 0.0).max(axis=1)
        last = steps - 1
        rows = np.arange(n_samples)
        pd_last = per_sample(pd, 0.0)[rows, last]
        gd_last = per_sample(gd, 0.0)[rows, last]
        cost = self.pdist_scale * pd_last + gd_last * self.gdist_scale + p.occdist_scale * occ
        cost = np.where(first_fail < steps, fail_code.astype(np.float64), cost)
        ends = np.stack([xs[rows, last], ys[rows, last], ths[rows, last]], axis=1)
        critics = {"path_dist": pd_last, "goal_dist": gd_last, "occ": occ}
        return cost, ends, critics

    # -- one cycle ----------------------------------------------------------------------------
    def grids(self) -> tuple[np.ndarray, np.ndarray]:
        """The path and goal grids of this cycle (they depend on the costmap, the pose and the
        plan, not on the other parameters, so a replay caches them)."""
        c = self.case
        x, y, th = (float(F32(v)) for v in c.pose)
        within = np.zeros(c.costs.shape, dtype=bool)
        for cx, cy in footprint_cells(c.grid, oriented_footprint(c.footprint, x, y, th), fill=True):
            within[cy, cx] = True
        return path_and_goal_grids(c.grid, c.costs, self._plan()[:, :2], within)

    def plan(self, grids: tuple[np.ndarray, np.ndarray] | None = None) -> PlanResult:
        """computeVelocityCommands: goal handling within xy_goal_tolerance, else findBestPath."""
        plan = self._plan()
        if len(plan) == 0:
            return PlanResult(False, (0.0, 0.0, 0.0), -1.0, -1, [])
        if grids is None:
            grids = self.grids()
        c = self.case
        goal = plan[-1]
        if math.hypot(goal[0] - c.pose[0], goal[1] - c.pose[1]) <= self.p.xy_goal_tolerance:
            return self._at_goal(goal, grids, plan)
        return self._find_best_path(grids, plan)

    def _at_goal(
        self, goal: np.ndarray, grids: tuple[np.ndarray, np.ndarray], plan: np.ndarray
    ) -> PlanResult:
        """Goal handling (docs/trajectory_planner.md §8), from a fresh state (not yet rotating
        to the goal): stop, or once stopped rotate toward the goal's yaw; each command only if its
        rollout is valid."""
        p, c = self.p, self.case
        yaw_error = shortest_angular_distance(c.pose[2], float(goal[2]))
        if abs(yaw_error) <= p.yaw_goal_tolerance:
            return PlanResult(True, (0.0, 0.0, 0.0), 0.0, -1, [])
        vx, vy, vth = c.vel
        sp = p.sim_period
        stopped = abs(vth) <= 0.01 and abs(vx) <= 0.01 and abs(vy) <= 0.01
        if not stopped:
            cmd = (
                sign(vx) * max(0.0, abs(vx) - p.acc_lim_x * sp),
                sign(vy) * max(0.0, abs(vy) - p.acc_lim_y * sp),
                sign(vth) * max(0.0, abs(vth) - p.acc_lim_theta * sp),
            )
        else:
            w_max, m = p.max_rotational_vel, p.min_in_place_vel_theta

            def clamp(w: float) -> float:
                return min(w_max, max(m, w)) if w > 0.0 else max(-w_max, min(-m, w))

            w = clamp(yaw_error)
            w = sign(w) * min(
                max(abs(w), abs(vth) - p.acc_lim_theta * sp), abs(vth) + p.acc_lim_theta * sp
            )
            w = sign(w) * min(math.sqrt(2.0 * p.acc_lim_theta * abs(yaw_error)), abs(w))
            cmd = (0.0, 0.0, clamp(w))
        sample = _Samples(
            np.array([cmd[0]]), np.array([cmd[1]]), np.array([cmd[2]]), np.array([cmd[2]])
        )
        cost, _, _ = self._score(sample, c.pose, c.vel, grids, plan)
        listed = [ScoredSample(cmd[0], cmd[1], cmd[2], float(cost[0]))]
        if cost[0] < 0:
            return PlanResult(False, (0.0, 0.0, 0.0), float(cost[0]), 0, listed)
        return PlanResult(
            True, (cmd[0], cmd[1], _ros_yaw_roundtrip(cmd[2])), float(cost[0]), 0, listed
        )

    def _find_best_path(self, grids: tuple[np.ndarray, np.ndarray], plan: np.ndarray) -> PlanResult:
        p, c = self.p, self.case
        # findBestPath stores pose and twist as float32 (Eigen::Vector3f)
        x, y, th = (float(F32(v)) for v in c.pose)
        vel = (float(F32(c.vel[0])), float(F32(c.vel[1])), float(F32(c.vel[2])))
        vx_min, dvx, th_min, dth = self._window(x, y, vel[0], vel[2], plan[-1])

        listed: list[ScoredSample] = []
        best = -1
        best_cost = -1.0
        best_vy = 0.0

        def add(s: _Samples, costs: np.ndarray, critics: dict[str, np.ndarray]) -> int:
            base = len(listed)
            for i in range(len(costs)):
                crit = {}
                if costs[i] >= 0:
                    crit = {
                        "path_dist": (float(critics["path_dist"][i]), self.pdist_scale),
                        "goal_dist": (float(critics["goal_dist"][i]), self.gdist_scale),
                        "occ": (float(critics["occ"][i]), p.occdist_scale),
                    }
                listed.append(
                    ScoredSample(
                        float(s.vx[i]), float(s.vy[i]), float(s.vth[i]), float(costs[i]), crit
                    )
                )
            return base

        start = (x, y, th)
        # phase F (fresh state: not escaping)
        fwd = self._forward_samples(vx_min, dvx, th_min, dth)
        cost_f, _, crit_f = self._score(fwd, start, vel, grids, plan)
        base = add(fwd, cost_f, crit_f)
        for i, cost in enumerate(cost_f):
            if cost >= 0 and (cost < best_cost or best_cost < 0):
                best, best_cost, best_vy = base + i, float(cost), float(fwd.vy[i])
        # phase R: rotate in place toward open space
        rot = self._rotate_samples(th_min, dth)
        cost_r, ends_r, crit_r = self._score(rot, start, vel, grids, plan)
        base = add(rot, cost_r, crit_r)
        heading_dist = math.inf
        goal_grid = grids[1]
        for i, cost in enumerate(cost_r):
            raw = rot.vth_unclamped[i]
            if not (cost >= 0 and (cost <= best_cost or best_cost < 0 or best_vy != 0.0)):
                continue
            if not (raw > dth or raw < -dth):
                continue
            ahead = self._goal_dist_ahead(ends_r[i], goal_grid)
            if ahead < heading_dist and raw != 0.0:  # fresh state: neither side is stuck
                best, best_cost, best_vy = base + i, float(cost), 0.0
                heading_dist = ahead
        if best_cost < 0 and p.holonomic_robot:
            best, best_cost = self._strafe(listed, add, start, vel, grids, plan, best, best_cost)
        if best_cost < 0:
            back = _Samples(np.array([p.escape_vel]), np.zeros(1), np.zeros(1), np.zeros(1))
            cost_b, _, crit_b = self._score(back, start, vel, grids, plan)
            best = add(back, cost_b, crit_b)
            best_cost = 1.0 if cost_b[0] == -1.0 else float(cost_b[0])
        if best_cost < 0:
            return PlanResult(False, (0.0, 0.0, 0.0), best_cost, best, listed)
        chosen = listed[best]
        return PlanResult(
            True, (chosen.vx, chosen.vy, _ros_yaw_roundtrip(chosen.vth)), best_cost, best, listed
        )

    def _goal_dist_ahead(self, end: np.ndarray, goal_grid: np.ndarray) -> float:
        """The goal distance heading_lookahead ahead of a trajectory's last point (inf when that
        point is off the map, which never passes the `< heading_dist` test)."""
        ex, ey, eth = end
        la = self.p.heading_lookahead
        cell = self.case.grid.world_to_map(ex + la * math.cos(eth), ey + la * math.sin(eth))
        return math.inf if cell is None else float(goal_grid[cell[1], cell[0]])

    def _strafe(
        self,
        listed: list[ScoredSample],
        add: Any,
        start: tuple[float, float, float],
        vel: tuple[float, float, float],
        grids: tuple[np.ndarray, np.ndarray],
        plan: np.ndarray,
        best: int,
        best_cost: float,
    ) -> tuple[int, float]:
        """Phase S (holonomic only): strafes at y_vels, toward open space."""
        p = self.p
        vy = np.asarray(p.y_vels, dtype=np.float64)
        zeros = np.zeros(len(vy))
        strafe = _Samples(zeros, vy, zeros.copy(), zeros.copy())
        cost_s, ends_s, crit_s = self._score(strafe, start, vel, grids, plan)
        base = add(strafe, cost_s, crit_s)
        heading_dist = math.inf
        for i, cost in enumerate(cost_s):
            if not (cost >= 0 and (cost <= best_cost or best_cost < 0)):
                continue
            ahead = self._goal_dist_ahead(ends_s[i], grids[1])
            if ahead < heading_dist and vy[i] != 0.0:
                best, best_cost, heading_dist = base + i, float(cost), ahead
        return best, best_cost


def _ramp(target: np.ndarray, current: np.ndarray, acc: float, dt: np.ndarray) -> np.ndarray:
    """computeNewVelocity: move toward the sample by at most acc·dt."""
    return np.where(
        target - current >= 0,
        np.minimum(target, current + acc * dt),
        np.maximum(target, current - acc * dt),
    )


def plan_trajectory_planner(
    case: PlanCase, meter_scoring_applied: bool | None = None
) -> PlanResult:
    return TrajectoryPlannerModel(case, meter_scoring_applied).plan()
