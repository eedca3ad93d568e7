"""ROS1 Noetic's dwa_local_planner (DWAPlannerROS) as a model: one control cycle, fresh state.

This module owns the DWA parameter set (`DwaParams`: DWAPlanner.cfg names, defaults and clamping)
and `plan_dwa`, which answers what DWAPlannerROS would command for one `PlanCase`, following
`docs/dwa_local_planner.md`:

1. the global plan is cut to the part near the robot (transformGlobalPlan; prunePlan when
   `prune_plan` is set), and the critics are set up from it as updatePlanAndLocalCosts does: the
   nose (forward point) plan, and the alignment critic switched off near its end;
2. SimpleTrajectoryGenerator samples the dynamic window and rolls every sample out;
3. SimpleScoredSamplingPlanner scores the samples with the critics oscillation, obstacle,
   goal_front, alignment, path, goal and twirling, in that order, and keeps the first cheapest.

All samples of a cycle are rolled out and scored together with numpy (arrays over samples ×
trajectory points); the batched replay grows from this code path.

Exactness. ROS holds the pose, the odometry twist, the window bounds, the samples and the
integrated poses in `Eigen::Vector3f`, so those values are rounded to float32 exactly where ROS
rounds them (the VelocityIterator itself sums in double, from float32 bounds). Everything else
(grid look-ups, footprint placement, cost sums) is float64 as in ROS. Angular velocities pass
through a tf2 quaternion (setRPY → getYaw) on the way in and out, as they do in ROS.

Scope: one call from a fresh planner (no oscillation flags set, no latched goal, not yet
rotating to the goal). Within xy_goal_tolerance the LatchedStopRotateController decides.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from vagn.errors import VagnError
from vagn.planners.case import PlanCase
from vagn.planners.costmap import Grid
from vagn.planners.goal_functions import (
    prune_plan,
    shortest_angular_distance,
    sign,
    transform_global_plan,
)
from vagn.planners.mapgrid import path_and_goal_grids, plan_seed_cells, propagate
from vagn.planners.result import PlanResult, ScoredSample
from vagn.planners.rollout import outline_max

F32 = np.float32
F64 = np.float64

#: Critic names in SimpleScoredSamplingPlanner's evaluation order (DWAPlanner's constructor).
CRITICS = ("oscillation", "obstacle", "goal_front", "alignment", "path", "goal", "twirling")

#: Best cost DWAPlanner reports when no trajectory is valid (findBestPath presets it).
NO_VALID_COST = -7.0

# DWAPlanner.cfg (with local_planner_limits): name → (default, min, max); None: unbounded.
# dynamic_reconfigure clamps every value the server reads to its range.
_CFG: dict[str, tuple[Any, Any, Any]] = {
    "max_vel_trans": (0.55, 0.0, None),
    "min_vel_trans": (0.1, 0.0, None),
    "max_vel_x": (0.55, None, None),
    "min_vel_x": (0.0, None, None),
    "max_vel_y": (0.1, None, None),
    "min_vel_y": (-0.1, None, None),
    "max_vel_theta": (1.0, 0.0, None),
    "min_vel_theta": (0.4, 0.0, None),
    "acc_lim_x": (2.5, 0.0, 20.0),
    "acc_lim_y": (2.5, 0.0, 20.0),
    "acc_lim_theta": (3.2, 0.0, 20.0),
    "acc_lim_trans": (0.1, 0.0, None),
    "prune_plan": (False, None, None),
    "xy_goal_tolerance": (0.1, None, None),
    "yaw_goal_tolerance": (0.1, None, None),
    "trans_stopped_vel": (0.1, None, None),
    "theta_stopped_vel": (0.1, None, None),
    "sim_time": (1.7, 0.0, None),
    "sim_granularity": (0.025, 0.0, None),
    "angular_sim_granularity": (0.1, 0.0, None),
    "path_distance_bias": (0.6, 0.0, None),
    "goal_distance_bias": (0.8, 0.0, None),
    "occdist_scale": (0.01, 0.0, None),
    "twirling_scale": (0.0, 0.0, None),
    "stop_time_buffer": (0.2, 0.0, None),
    "oscillation_reset_dist": (0.05, 0.0, None),
    "oscillation_reset_angle": (0.2, 0.0, None),
    "forward_point_distance": (0.325, None, None),
    "scaling_speed": (0.25, 0.0, None),
    "max_scaling_factor": (0.2, 0.0, None),
    "vx_samples": (3, 1, None),
    "vy_samples": (10, 1, None),
    "vth_samples": (20, 1, None),
    "use_dwa": (True, None, None),
    "restore_defaults": (False, None, None),
}
# Read once by the planner's constructor (private parameters, and controller_frequency found by
# an upward searchParam; latch_xy_goal_tolerance from move_base's namespace); not clamped.
_INIT_ONLY: dict[str, Any] = {
    "controller_frequency": None,  # absent: sim_period 0.05
    "sum_scores": False,
    "cheat_factor": 1.0,
    "latch_xy_goal_tolerance": False,
    "odom_topic": "odom",
    "publish_traj_pc": False,
    "publish_cost_grid_pc": False,
    "global_frame_id": "odom",
}
# Names a DWAPlannerROS configuration commonly carries by mistake: pre-Melodic names (Noetic only
# warns and ignores them) and TrajectoryPlannerROS / Nav2 names (ignored silently). A model that
# is used to tune parameters refuses them instead, so a misspelt set is not tuned as defaults.
_RENAMED = {
    "max_trans_vel": "max_vel_trans",
    "min_trans_vel": "min_vel_trans",
    "max_rot_vel": "max_vel_theta",
    "min_rot_vel": "min_vel_theta",
    "acc_limit_trans": "acc_lim_trans",
    "rot_stopped_vel": "theta_stopped_vel",
    "vtheta_samples": "vth_samples",
    "pdist_scale": "path_distance_bias",
    "gdist_scale": "goal_distance_bias",
}
_INT_KEYS = {"vx_samples", "vy_samples", "vth_samples"}
_STR_KEYS = {"odom_topic", "global_frame_id"}


@dataclass(frozen=True)
class DwaParams:
    """The effective DWAPlannerROS parameters of one cycle, under their ROS names."""

    max_vel_trans: float = 0.55
    min_vel_trans: float = 0.1
    max_vel_x: float = 0.55
    min_vel_x: float = 0.0
    max_vel_y: float = 0.1
    min_vel_y: float = -0.1
    max_vel_theta: float = 1.0
    min_vel_theta: float = 0.4
    acc_lim_x: float = 2.5
    acc_lim_y: float = 2.5
    acc_lim_theta: float = 3.2
    acc_lim_trans: float = 0.1  #: unused by the planner
    prune_plan: bool = False
    xy_goal_tolerance: float = 0.1
    yaw_goal_tolerance: float = 0.1  #: stop-and-rotate only
    trans_stopped_vel: float = 0.1  #: stop-and-rotate only
    theta_stopped_vel: float = 0.1  #: stop-and-rotate only
    sim_time: float = 1.7
    sim_granularity: float = 0.025
    angular_sim_granularity: float = 0.1
    path_distance_bias: float = 0.6
    goal_distance_bias: float = 0.8
    occdist_scale: float = 0.01
    twirling_scale: float = 0.0
    stop_time_buffer: float = 0.2  #: unused by the planner
    oscillation_reset_dist: float = 0.05  #: flag updates only (a fresh cycle has none)
    oscillation_reset_angle: float = 0.2  #: flag updates only
    forward_point_distance: float = 0.325
    scaling_speed: float = 0.25
    max_scaling_factor: float = 0.2
    vx_samples: int = 3
    vy_samples: int = 10
    vth_samples: int = 20
    use_dwa: bool = True
    restore_defaults: bool = False  #: a one-cycle model has nothing to restore
    controller_frequency: float | None = None
    sum_scores: bool = False
    cheat_factor: float = 1.0
    latch_xy_goal_tolerance: bool = False  #: no latch in a fresh cycle
    odom_topic: str = "odom"
    publish_traj_pc: bool = False
    publish_cost_grid_pc: bool = False
    global_frame_id: str = "odom"

    @property
    def sim_period(self) -> float:
        """1/controller_frequency; 0.05 when it is absent or not positive (DWAPlanner's ctor)."""
        f = self.controller_frequency
        return 1.0 / f if f is not None and f > 0 else 0.05

    @classmethod
    def from_params(cls, params: dict[str, Any]) -> DwaParams:
        """ROS defaults for missing names, cfg clamping; VagnError naming an unknown or
        mistyped key."""
        values: dict[str, Any] = {}
        for key, raw in params.items():
            if key in _RENAMED:
                raise VagnError(
                    f"params: '{key}' is not a dwa_local_planner (Noetic) parameter; "
                    f"use '{_RENAMED[key]}'"
                )
            if key not in _CFG and key not in _INIT_ONLY:
                raise VagnError(f"params: unknown dwa_local_planner parameter '{key}'")
            default = _CFG[key][0] if key in _CFG else _INIT_ONLY[key]
            values[key] = _typed(key, raw, default)
        for key, (_, lo, hi) in _CFG.items():
            if key in values and not isinstance(values[key], bool):
                if lo is not None and values[key] < lo:
                    values[key] = type(values[key])(lo)
                if hi is not None and values[key] > hi:
                    values[key] = type(values[key])(hi)
        p = cls(**values)
        for key in ("sim_granularity", "angular_sim_granularity"):
            # ROS divides by them (ceil of inf/NaN is undefined behaviour there)
            if getattr(p, key) <= 0:
                raise VagnError(f"params: '{key}' must be positive, got {getattr(p, key)!r}")
        return p

    def as_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


def _typed(key: str, raw: Any, default: Any) -> Any:
    if key in _STR_KEYS:
        if not isinstance(raw, str):
            raise VagnError(f"params: '{key}' must be a string, got {raw!r}")
        return raw
    if isinstance(default, bool):
        if not isinstance(raw, bool):
            raise VagnError(f"params: '{key}' must be true or false, got {raw!r}")
        return raw
    if isinstance(raw, bool) or not isinstance(raw, (int, float)) or not math.isfinite(raw):
        raise VagnError(f"params: '{key}' must be a finite number, got {raw!r}")
    if key in _INT_KEYS:
        if float(raw) != int(raw):
            raise VagnError(f"params: '{key}' must be an integer, got {raw!r}")
        return int(raw)
    return float(raw)


# ---------------------------------------------------------------------------------------------
# Small ROS conversions


def _f32(v: float) -> float:
    """A double stored into a float (Eigen::Vector3f) and read back."""
    return float(F32(v))


def yaw_roundtrip(yaw: float) -> float:
    """tf2: Quaternion::setRPY(0, 0, yaw) then tf2::getYaw, as velocities and poses travel in ROS
    messages. Wraps into (−π, π] and can move the last bits."""
    half = yaw * 0.5
    z, w = math.sin(half), math.cos(half)
    # with x = y = 0, getYaw's general branch: atan2(2(xy + wz), w² + x² − y² − z²)
    return math.atan2(2.0 * (0.0 + w * z), w * w + 0.0 - 0.0 - z * z)


def velocity_samples(lo: float, hi: float, n: int) -> list[float]:
    """base_local_planner::VelocityIterator(lo, hi, n): a running sum in double from lo, an
    extra 0.0 where the sum crosses zero, and hi itself last; one value when lo == hi."""
    if lo == hi:
        return [lo]
    n = max(2, n)
    step = (hi - lo) / max(1, n - 1)
    out: list[float] = []
    nxt = lo
    for _ in range(n - 1):
        cur = nxt
        nxt += step
        out.append(cur)
        if cur < 0 and nxt > 0:
            out.append(0.0)
    out.append(hi)
    return out


# ---------------------------------------------------------------------------------------------
# SimpleTrajectoryGenerator


@dataclass
class Rollouts:
    """The generated trajectories of one cycle, in sampling order (rejected samples dropped).

    `points` is S × N × 3 (x, y, θ: float32 values widened to double); trajectory s holds its
    first `steps[s]` points, the rest repeat its last point so that array operations need no
    mask. `vel` is the velocity stored in the trajectory (what would be commanded)."""

    sample: np.ndarray  #: S × 3 float32, the sampled (target) velocity
    vel: np.ndarray  #: S × 3 float64
    steps: np.ndarray  #: S int64 ≥ 1
    points: np.ndarray  #: S × N × 3 float64


def window_samples(p: DwaParams, pos: np.ndarray, vel: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """SimpleTrajectoryGenerator::initialise: the velocity samples (K × 3 float32), vx outer,
    vy middle, vθ inner. `pos`, `vel`, `goal` are the float32 vectors ROS builds."""
    acc = np.array([p.acc_lim_x, p.acc_lim_y, p.acc_lim_theta], dtype=F32)
    max_x, max_y = p.max_vel_x, p.max_vel_y
    if p.use_dwa:
        horizon = p.sim_period
    else:
        # don't overshoot the goal within sim_time (float32 differences, as ROS subtracts)
        dist = math.hypot(float(goal[0] - pos[0]), float(goal[1] - pos[1]))
        if p.sim_time > 0:  # else ROS's dist/0 is inf or NaN, and std::min keeps max_vel_*
            max_x = max(min(max_x, dist / p.sim_time), p.min_vel_x)
            max_y = max(min(max_y, dist / p.sim_time), p.min_vel_y)
        horizon = p.sim_time
    limits = ((p.min_vel_x, max_x), (p.min_vel_y, max_y), (-p.max_vel_theta, p.max_vel_theta))
    axes = []
    for k, (vmin, vmax) in enumerate(limits):
        v, a = float(vel[k]), float(acc[k])
        hi = _f32(min(vmax, v + a * horizon))
        lo = _f32(max(vmin, v - a * horizon))
        axes.append(np.array(velocity_samples(lo, hi, _samples(p, k)), dtype=F32))
    grid = np.meshgrid(*axes, indexing="ij")
    return np.stack([g.ravel() for g in grid], axis=1)


def _samples(p: DwaParams, k: int) -> int:
    return (p.vx_samples, p.vy_samples, p.vth_samples)[k]


def _accelerate(
    target: np.ndarray, current: np.ndarray, acc: np.ndarray, dt: np.ndarray
) -> np.ndarray:
    """computeNewVelocities: move toward the target by at most acc·dt (double), store float."""
    dt = dt[:, None]
    up = np.minimum(target.astype(F64), current.astype(F64) + acc.astype(F64) * dt)
    down = np.maximum(target.astype(F64), current.astype(F64) - acc.astype(F64) * dt)
    return np.where(current < target, up, down).astype(F32)


def generate(p: DwaParams, pos: np.ndarray, vel: np.ndarray, samples: np.ndarray) -> Rollouts:
    """SimpleTrajectoryGenerator::generateTrajectory for every sample at once."""
    sx, sy, sth = (samples[:, k].astype(F64) for k in range(3))
    vmag = np.hypot(sx, sy)
    eps = 1e-4
    too_slow = np.zeros(len(samples), dtype=bool)
    if p.min_vel_trans >= 0 and p.min_vel_theta >= 0:
        too_slow = (vmag + eps < p.min_vel_trans) & (np.abs(sth) + eps < p.min_vel_theta)
    too_fast = np.zeros(len(samples), dtype=bool)
    if p.max_vel_trans >= 0:
        too_fast = vmag - eps > p.max_vel_trans
    steps_f = np.ceil(
        np.maximum(
            vmag * p.sim_time / p.sim_granularity,
            np.abs(sth) * p.sim_time / p.angular_sim_granularity,
        )
    )
    keep = ~too_slow & ~too_fast & (steps_f > 0)
    samples = samples[keep]
    steps = steps_f[keep].astype(np.int64)
    count = len(samples)
    dt = p.sim_time / steps.astype(F64)
    acc = np.array([p.acc_lim_x, p.acc_lim_y, p.acc_lim_theta], dtype=F32)
    if p.use_dwa:
        loop_vel = samples.copy()
    else:
        # continued acceleration: the first step's velocity is stored (and commanded) ...
        loop_vel = _accelerate(samples, np.broadcast_to(vel, samples.shape), acc, dt)
    stored_vel = loop_vel.astype(F64)
    n_max = int(steps.max(initial=0))
    x = np.full(count, pos[0], dtype=F32)
    y = np.full(count, pos[1], dtype=F32)
    th = np.full(count, pos[2], dtype=F32)
    points = np.empty((count, n_max, 3), dtype=F64)
    for i in range(n_max):
        points[:, i, 0], points[:, i, 1], points[:, i, 2] = x, y, th  # store, then integrate
        if not p.use_dwa:
            # ... and the velocity is stepped again before every position update
            loop_vel = _accelerate(samples, loop_vel, acc, dt)
        x, y, th = _move(x, y, th, loop_vel, dt)
    # past its own step count a trajectory repeats its last point
    upto = np.minimum(np.arange(n_max)[None, :], steps[:, None] - 1)
    points = points[np.arange(count)[:, None], upto]
    return Rollouts(samples, stored_vel, steps, points)


def _move(
    x: np.ndarray, y: np.ndarray, th: np.ndarray, v: np.ndarray, dt: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """computeNewPositions: Euler step with the old heading, in double, stored as float."""
    th64 = th.astype(F64)
    vx, vy, vth = (v[:, k].astype(F64) for k in range(3))
    half_pi = math.pi / 2
    nx = x.astype(F64) + (vx * np.cos(th64) + vy * np.cos(half_pi + th64)) * dt
    ny = y.astype(F64) + (vx * np.sin(th64) + vy * np.sin(half_pi + th64)) * dt
    nth = th64 + vth * dt
    return nx.astype(F32), ny.astype(F32), nth.astype(F32)


# ---------------------------------------------------------------------------------------------
# Critics (each returns the raw value per trajectory; negative: invalid, with ROS's code)


def footprint_scale(p: DwaParams, vel: np.ndarray) -> np.ndarray:
    """ObstacleCostFunction::getScalingFactor per trajectory: 1 up to scaling_speed, then
    growing linearly to 1 + max_scaling_factor at max_vel_trans."""
    vmag = np.hypot(vel[:, 0], vel[:, 1])
    ratio = (vmag - p.scaling_speed) / (p.max_vel_trans - p.scaling_speed)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(vmag > p.scaling_speed, p.max_scaling_factor * ratio + 1.0, 1.0)


def obstacle_raw(case: PlanCase, p: DwaParams, r: Rollouts) -> np.ndarray:
    """ObstacleCostFunction: max (or sum) over the points of max(outline cost, centre cost) with
    the speed-scaled footprint; −6 when the footprint is off the map or touches 254/255."""
    in_traj = np.arange(r.points.shape[1])[None, :] < r.steps[:, None]
    x, y, th = (r.points[..., k][in_traj] for k in range(3))  # trajectory by trajectory
    owner = np.repeat(np.arange(len(r.steps)), r.steps)
    scale = footprint_scale(p, r.vel)[owner, None]
    fx, fy = scale * case.footprint[None, :, 0], scale * case.footprint[None, :, 1]
    outline, ok = outline_max(case.grid, case.costs, fx, fy, x, y, th)
    mx, my, on_map = case.grid.world_to_map_many(x, y)
    centre = case.costs[np.where(on_map, my, 0), np.where(on_map, mx, 0)].astype(F64)
    # the footprint check fails before the centre's own off-map test (−7) could
    point_cost = np.where(ok, np.maximum(np.maximum(0.0, outline), centre), 0.0)
    first = np.cumsum(r.steps) - r.steps
    if p.sum_scores:
        raw = np.add.reduceat(point_cost, first)
    else:
        raw = np.maximum.reduceat(point_cost, first)
    invalid = np.logical_or.reduceat(~ok, first)
    return np.where(invalid, -6.0, raw)


def grid_raw(
    grid: Grid,
    dist: np.ndarray,
    r: Rollouts,
    xshift: float,
    stop_on_failure: bool,
) -> np.ndarray:
    """MapGridCostFunction with aggregation Last: the grid value at the last (shifted) point;
    −4 for a point off the map and, with stop_on_failure, −3 / −2 for a point on an obstacle /
    unreachable cell, whichever comes first along the trajectory."""
    n_max = r.points.shape[1]
    x, y, th = r.points[..., 0], r.points[..., 1], r.points[..., 2]
    if xshift != 0.0:
        x = x + xshift * np.cos(th)
        y = y + xshift * np.sin(th)
    mx, my, on_map = grid.world_to_map_many(x, y)
    value = dist[np.where(on_map, my, 0), np.where(on_map, mx, 0)].astype(F64)
    code = np.where(on_map, 0.0, -4.0)
    if stop_on_failure:
        n = grid.num_cells
        code = np.where(on_map & (value == n), -3.0, code)
        code = np.where(on_map & (value == n + 1), -2.0, code)
    in_traj = np.arange(n_max)[None, :] < r.steps[:, None]
    failing = in_traj & (code < 0)
    first = np.argmax(failing, axis=1)
    rows = np.arange(len(r.steps))
    last = value[rows, r.steps - 1]
    return np.where(failing.any(axis=1), code[rows, first], last)


# ---------------------------------------------------------------------------------------------
# One cycle


@dataclass(frozen=True)
class OscillationFlags:
    """OscillationCostFunction's restriction flags; all clear in a fresh planner."""

    forward_pos_only: bool = False
    forward_neg_only: bool = False
    strafe_pos_only: bool = False
    strafe_neg_only: bool = False
    rot_pos_only: bool = False
    rot_neg_only: bool = False

    def raw(self, vel: np.ndarray) -> np.ndarray:
        vx, vy, vth = vel[:, 0], vel[:, 1], vel[:, 2]
        bad = (
            (self.forward_pos_only & (vx < 0))
            | (self.forward_neg_only & (vx > 0))
            | (self.strafe_pos_only & (vy < 0))
            | (self.strafe_neg_only & (vy > 0))
            | (self.rot_pos_only & (vth < 0))
            | (self.rot_neg_only & (vth > 0))
        )
        return np.where(bad, -5.0, 0.0)


@dataclass
class CycleCritics:
    """What updatePlanAndLocalCosts prepares for one cycle: the three distance grids (the
    alignment critic shares the path grid) and every critic's scale."""

    path: np.ndarray
    goal: np.ndarray
    goal_front: np.ndarray
    scales: dict[str, float]


def prepare_critics(
    case: PlanCase, p: DwaParams, plan: np.ndarray, pos: np.ndarray
) -> CycleCritics:
    """DWAPlanner::updatePlanAndLocalCosts plus the critics' prepare(), for the local plan and
    the float32 robot position `pos`."""
    grid = case.grid
    f = p.forward_point_distance
    path, goal = path_and_goal_grids(grid, case.costs, plan[:, :2], None)
    gx, gy = float(plan[-1, 0]), float(plan[-1, 1])
    rx, ry = float(pos[0]), float(pos[1])
    # the nose should be drawn to where it ends up once the centre is at the goal, facing the
    # way the robot approaches it: the last pose moved by f along the bearing robot → goal
    bearing = math.atan2(gy - ry, gx - rx)
    front = plan[:, :2].copy()
    front[-1] = (gx + f * math.cos(bearing), gy + f * math.sin(bearing))
    goal_front = propagate(case.costs, plan_seed_cells(grid, case.costs, front)[-1:], None)
    sq_goal = (rx - gx) * (rx - gx) + (ry - gy) * (ry - gy)
    pdist_scale = grid.resolution * p.path_distance_bias
    gdist_scale = grid.resolution * p.goal_distance_bias
    scales = {
        "oscillation": 1.0,
        "obstacle": p.occdist_scale,
        "goal_front": gdist_scale,
        # close to the end of the plan, keeping the nose on it destabilises the robot
        "alignment": pdist_scale if sq_goal > f * f * p.cheat_factor else 0.0,
        "path": pdist_scale,
        "goal": gdist_scale,
        "twirling": p.twirling_scale,
    }
    return CycleCritics(path, goal, goal_front, scales)


def critic_raws(
    case: PlanCase,
    p: DwaParams,
    critics: CycleCritics,
    r: Rollouts,
    oscillation: OscillationFlags | None = None,
) -> dict[str, np.ndarray]:
    """Every critic's raw value per trajectory, in evaluation order. A critic with scale 0 is
    skipped entirely by ROS (its validity checks too), so it is left out."""
    f = p.forward_point_distance
    grid = case.grid
    raws: dict[str, np.ndarray] = {}
    for name in CRITICS:
        if critics.scales[name] == 0:
            continue
        if name == "oscillation":
            raws[name] = (oscillation or OscillationFlags()).raw(r.vel)
        elif name == "obstacle":
            raws[name] = obstacle_raw(case, p, r)
        elif name == "goal_front":
            raws[name] = grid_raw(grid, critics.goal_front, r, f, stop_on_failure=False)
        elif name == "alignment":
            raws[name] = grid_raw(grid, critics.path, r, f, stop_on_failure=False)
        elif name == "path":
            raws[name] = grid_raw(grid, critics.path, r, 0.0, stop_on_failure=True)
        elif name == "goal":
            raws[name] = grid_raw(grid, critics.goal, r, 0.0, stop_on_failure=True)
        else:
            raws[name] = np.abs(r.vel[:, 2])
    return raws


def total_costs(
    raws: dict[str, np.ndarray], scales: dict[str, float]
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """SimpleScoredSamplingPlanner::scoreTrajectory for every trajectory: the scaled raw values
    summed in critic order (float64, so ties come out as in ROS); the first negative raw value is
    the cost and stops the sum. Also returns, per critic, which trajectories evaluated it.

    ROS also stops once a partial sum exceeds the best cost so far; that cannot change the
    winner, so every cost here is the full sum (as the golden lists give it)."""
    count = len(next(iter(raws.values())))
    total = np.zeros(count)
    alive = np.ones(count, dtype=bool)
    evaluated: dict[str, np.ndarray] = {}
    for name, raw in raws.items():
        evaluated[name] = alive.copy()
        bad = alive & (raw < 0)
        total = np.where(bad, raw, total)
        alive &= ~bad
        scaled = np.where(raw != 0, raw * scales[name], raw)
        total = np.where(alive, total + scaled, total)
    return total, evaluated


def _none_valid(listed: list[ScoredSample]) -> PlanResult:
    return PlanResult(False, (0.0, 0.0, 0.0), NO_VALID_COST, -1, listed)


def _check(
    case: PlanCase,
    p: DwaParams,
    critics: CycleCritics,
    pos: np.ndarray,
    vel: np.ndarray,
    sample: tuple[float, float, float],
) -> float:
    """DWAPlanner::checkTrajectory: the cost of one sample's trajectory with every critic from a
    fresh oscillation state. A sample the generator rejects leaves an empty trajectory, which
    every critic scores 0."""
    r = generate(p, pos, vel, np.array([sample], dtype=F32))
    if len(r.steps) == 0:
        return 0.0
    total, _ = total_costs(critic_raws(case, p, critics, r), critics.scales)
    return float(total[0])


def _stop_rotate(
    case: PlanCase,
    p: DwaParams,
    critics: CycleCritics,
    pos: np.ndarray,
    vel: np.ndarray,
    goal_yaw: float,
) -> PlanResult:
    """LatchedStopRotateController (docs/dwa_local_planner.md §7), from a fresh state (not yet
    rotating): within the yaw tolerance command 0; still moving, brake with the acceleration
    limits; stopped, turn toward the goal's yaw. A command whose trajectory is invalid becomes 0
    and the cycle fails."""
    error = shortest_angular_distance(float(case.pose[2]), goal_yaw)
    if abs(error) <= p.yaw_goal_tolerance:
        return PlanResult(True, (0.0, 0.0, 0.0), 0.0, -1, [])
    vx, vy, vth = (float(v) for v in vel)
    sp = p.sim_period
    moving = not (
        abs(vth) <= p.theta_stopped_vel
        and abs(vx) <= p.trans_stopped_vel
        and abs(vy) <= p.trans_stopped_vel
    )
    if moving:
        cmd = (
            sign(vx) * max(0.0, abs(vx) - p.acc_lim_x * sp),
            sign(vy) * max(0.0, abs(vy) - p.acc_lim_y * sp),
            sign(vth) * max(0.0, abs(vth) - p.acc_lim_theta * sp),
        )
    else:
        w = min(p.max_vel_theta, max(p.min_vel_theta, abs(error)))
        w = min(max(abs(w), abs(vth) - p.acc_lim_theta * sp), abs(vth) + p.acc_lim_theta * sp)
        w = min(math.sqrt(2.0 * p.acc_lim_theta * abs(error)), abs(w))
        w = min(p.max_vel_theta, max(p.min_vel_theta, w))
        cmd = (0.0, 0.0, -w if error < 0 else w)
    cost = _check(case, p, critics, pos, vel, cmd)
    listed = [ScoredSample(cmd[0], cmd[1], cmd[2], cost)]
    if cost < 0:
        return PlanResult(False, (0.0, 0.0, 0.0), cost, 0, listed)
    return PlanResult(True, (cmd[0], cmd[1], yaw_roundtrip(cmd[2])), cost, 0, listed)


def plan_dwa(case: PlanCase) -> PlanResult:
    """What DWAPlannerROS::computeVelocityCommands commands for this case (one cycle, fresh
    planner), with every generated trajectory and its critics in ROS's evaluation order."""
    p = DwaParams.from_params(case.params)
    px, py, pth = case.pose
    # getLocalPlan: an empty result ends the cycle before any search ("Received an empty
    # transformed plan")
    plan = transform_global_plan(case.plan, px, py, case.grid)
    if p.prune_plan:
        plan = prune_plan(plan, px, py)
    if len(plan) == 0:
        return _none_valid([])
    # the Eigen::Vector3f pose, odometry twist and local goal that findBestPath builds
    pos = np.array([px, py, yaw_roundtrip(pth)], dtype=F32)
    vel = np.array([case.vel[0], case.vel[1], yaw_roundtrip(case.vel[2])], dtype=F32)
    local_goal = np.array([plan[-1, 0], plan[-1, 1], yaw_roundtrip(plan[-1, 2])], dtype=F32)

    critics = prepare_critics(case, p, plan, pos)  # updatePlanAndLocalCosts runs first
    goal = case.plan[-1]
    if math.hypot(goal[0] - px, goal[1] - py) <= p.xy_goal_tolerance:
        return _stop_rotate(case, p, critics, pos, vel, float(goal[2]))
    r = generate(p, pos, vel, window_samples(p, pos, vel, local_goal))
    if len(r.steps) == 0:
        return _none_valid([])
    raws = critic_raws(case, p, critics, r)
    total, evaluated = total_costs(raws, critics.scales)

    listed = []
    for s in range(len(total)):
        scored = {n: (float(raws[n][s]), critics.scales[n]) for n in raws if evaluated[n][s]}
        vx, vy, vth = (float(v) for v in r.vel[s])
        listed.append(ScoredSample(vx, vy, vth, float(total[s]), scored))
    valid = np.flatnonzero(total >= 0)
    if len(valid) == 0:
        return _none_valid(listed)
    best = int(valid[np.argmin(total[valid])])  # the first of equal costs, as ROS's strict `<`
    bvx, bvy, bvth = (float(v) for v in r.vel[best])
    # the command's vθ goes out through a quaternion
    return PlanResult(True, (bvx, bvy, yaw_roundtrip(bvth)), float(total[best]), best, listed)
