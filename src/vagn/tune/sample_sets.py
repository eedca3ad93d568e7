"""A lower bound on Eq. 1 that depends only on the planner's *sample set*.

What it owns: `SampleSetBound`, which says, for candidate values of max_vel_x, vx_samples,
max_vel_theta and vtheta_samples, how close the best possible choice among TrajectoryPlannerROS's
sampled commands could come to the demonstrated commands — whatever path_distance_bias,
goal_distance_bias, occdist_scale and inflation_radius are.

Why: the planner sends one of its samples (docs/trajectory_planner.md §2: `cmd_vel` is the
sample, not the ramped velocity), and which samples exist is fixed by the dynamic window
(odometry, acceleration limits, max_vel_x, max_vel_theta, the goal's distance) and the two
counts (docs/trajectory_planner.md §4); the weights only pick among them. So the distance from
a step's demonstrated command to the nearest sample is a lower bound on that step's error, and
its mean over the steps a lower bound on the loss. In
(max_vel_theta, vtheta_samples) and (max_vel_x, vx_samples) the loss is a two-dimensional needle
— the samples move with both, and the right weights pay off only once the demonstrated commands
are among them — which neither CMA-ES nor a one-parameter sweep finds; the bound finds it by
enumeration, without a single replay (`vagn.tune.cmaes` uses it so).

The bound takes a superset of the commands a cycle can send: phase F's product grid (ω = 0 and
the vtheta_samples − 1 window values), phase R's in-place rotations (the window values, and
±min_in_place_vel_theta for those it clamps), the escape sample (escape_vel, 0) and the zero
command of a failed cycle. Steps at the goal (within xy_goal_tolerance of the plan's end: goal
handling computes its own command) count 0. Samples are taken as start + i·step; ROS sums them
step by step, which moves them by a few ulps — the bound holds up to that rounding.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from vagn.planners.goal_functions import prune_plan, transform_global_plan
from vagn.planners.replay import ReplayStep
from vagn.planners.trajectory_planner import TpParams

#: the parameters that fix the sample set, in the order `SampleSetBound.bound` takes them
SAMPLE_SET = ("max_vel_x", "vx_samples", "max_vel_theta", "vtheta_samples")
#: candidates per chunk (the work is candidates × steps; this keeps it to a few MB)
_CHUNK = 2048


class SampleSetBound:
    """The sample-set lower bound of one context's loss (see the module doc)."""

    def __init__(self, steps: Sequence[ReplayStep], params: dict[str, Any],
                 weight_v: float, weight_w: float) -> None:
        p = TpParams.from_params(params)
        self.weight_v, self.weight_w = float(weight_v), float(weight_w)
        tw = p.sim_period if p.dwa else p.sim_time
        self.min_vel_x = p.min_vel_x
        self.in_place = p.min_in_place_vel_theta
        self.escape_vel = p.escape_vel
        f32 = np.float32
        active, vx, vth, goal_dist, a_v, a_w = [], [], [], [], [], []
        for s in steps:
            plan = transform_global_plan(s.plan, s.pose[0], s.pose[1], s.window.grid)
            if p.prune_plan:
                plan = prune_plan(plan, s.pose[0], s.pose[1])
            at_goal = len(plan) == 0 or math.hypot(
                plan[-1][0] - s.pose[0], plan[-1][1] - s.pose[1]) <= p.xy_goal_tolerance
            x, y = float(f32(s.pose[0])), float(f32(s.pose[1]))
            active.append(not at_goal)
            vx.append(float(f32(s.vel[0])))
            vth.append(float(f32(s.vel[2])))
            goal_dist.append(0.0 if at_goal else math.hypot(plan[-1][0] - x, plan[-1][1] - y))
            a_v.append(s.command[0])
            a_w.append(s.command[1])
        self.active = np.asarray(active, dtype=bool)
        vx_a, vth_a = np.asarray(vx), np.asarray(vth)
        self.vx_lo = np.maximum(p.min_vel_x, vx_a - p.acc_lim_x * tw)
        self.vx_hi = vx_a + p.acc_lim_x * tw
        self.vmax_goal = np.asarray(goal_dist) / p.sim_time
        self.th_lo = vth_a - p.acc_lim_theta * tw
        self.th_hi = vth_a + p.acc_lim_theta * tw
        self.a_v, self.a_w = np.asarray(a_v, float), np.asarray(a_w, float)
        self.holonomic = p.holonomic_robot

    def bound(self, max_vel_x: npt.ArrayLike, vx_samples: npt.ArrayLike,
              max_vel_theta: npt.ArrayLike, vtheta_samples: npt.ArrayLike) -> np.ndarray:
        """The bound per candidate (arrays of one length C, broadcast): C."""
        return self._mean(self._per_step, max_vel_x, vx_samples, max_vel_theta, vtheta_samples)

    def bound_v(self, max_vel_x: npt.ArrayLike, vx_samples: npt.ArrayLike) -> np.ndarray:
        """A weaker bound from the speeds alone (√weight_v · the distance to the nearest
        sampled speed), whatever max_vel_theta and vtheta_samples are: C."""
        return self._mean(self._per_step_v, max_vel_x, vx_samples)

    def bound_w(self, max_vel_theta: npt.ArrayLike, vtheta_samples: npt.ArrayLike) -> np.ndarray:
        """The same from the turn rates alone, whatever max_vel_x and vx_samples are: C."""
        return self._mean(self._per_step_w, max_vel_theta, vtheta_samples)

    def _mean(self, per_step: Any, *candidates: npt.ArrayLike) -> np.ndarray:
        cands = np.broadcast_arrays(*(np.atleast_1d(np.asarray(a, dtype=np.float64))
                                      for a in candidates))
        out = np.zeros(len(cands[0]))
        if len(self.a_v):
            for lo in range(0, len(out), _CHUNK):
                part = [c[lo:lo + _CHUNK, None] for c in cands]
                out[lo:lo + _CHUNK] = np.where(self.active, per_step(*part), 0.0).mean(axis=1)
        return out

    def _speeds(self, mvx: np.ndarray, nvx: np.ndarray) -> np.ndarray:
        """C×N: the distance from each demonstrated speed to phase F's nearest sampled speed."""
        # docs/trajectory_planner.md §4's window: the goal's distance caps max_vel_x
        vx_max = np.maximum(np.minimum(np.minimum(mvx, self.vmax_goal), self.vx_hi), self.min_vel_x)
        vx_min = np.broadcast_to(self.vx_lo, vx_max.shape)
        with np.errstate(divide="ignore", invalid="ignore"):
            dvx = (vx_max - vx_min) / (nvx - 1)
        return _gap(self.a_v, vx_min, dvx, nvx)

    def _turns(self, mvt: np.ndarray, nth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """C×N twice: the distance from each demonstrated turn rate to the nearest of phase F's
        turn rates (0 and vtheta_samples − 1 window values) and of phase R's."""
        th_max = np.minimum(mvt, self.th_hi)  # min_vel_theta is −max_vel_theta
        th_min = np.maximum(-mvt, self.th_lo)
        with np.errstate(divide="ignore", invalid="ignore"):
            dth = (th_max - th_min) / (nth - 1)
        a_w = self.a_w
        forward = np.minimum(np.abs(a_w), _gap(a_w, th_min, dth, nth - 1))
        rotate = np.minimum(_gap(a_w, th_min, dth, nth),
                            np.minimum(np.abs(a_w - self.in_place), np.abs(a_w + self.in_place)))
        return forward, rotate

    def _per_step_v(self, mvx: np.ndarray, nvx: np.ndarray) -> np.ndarray:
        a_v = self.a_v  # phase R and a failed cycle send 0, the escape escape_vel
        nearest = np.minimum(self._speeds(mvx, nvx),
                             np.minimum(np.abs(a_v), np.abs(a_v - self.escape_vel)))
        return np.asarray(np.sqrt(self.weight_v) * nearest)

    def _per_step_w(self, mvt: np.ndarray, nth: np.ndarray) -> np.ndarray:
        forward, rotate = self._turns(mvt, nth)
        return np.asarray(np.sqrt(self.weight_w) * np.minimum(forward, rotate))

    def per_step(self, mvx: np.ndarray, nvx: np.ndarray, mvt: np.ndarray,
                 nth: np.ndarray) -> np.ndarray:
        """C×N (candidates as C×1 columns): each step's distance to the nearest command its
        cycle could send; a step at the goal counts 0."""
        return np.where(self.active, self._per_step(mvx, nvx, mvt, nth), 0.0)

    def _per_step(self, mvx: np.ndarray, nvx: np.ndarray, mvt: np.ndarray,
                  nth: np.ndarray) -> np.ndarray:
        a_v, a_w, hv, hw = self.a_v, self.a_w, self.weight_v, self.weight_w
        dv_f = self._speeds(mvx, nvx)
        dw_f, dw_r = self._turns(mvt, nth)
        forward = np.sqrt(hv * dv_f * dv_f + hw * dw_f * dw_f)
        rotate = np.sqrt(hv * a_v * a_v + hw * dw_r * dw_r)
        escape = np.sqrt(hv * (a_v - self.escape_vel) ** 2 + hw * a_w * a_w)
        zero = np.sqrt(hv * a_v * a_v + hw * a_w * a_w)
        return np.asarray(np.minimum(np.minimum(forward, rotate), np.minimum(escape, zero)))


def _gap(a: np.ndarray, start: np.ndarray, step: np.ndarray, count: np.ndarray) -> np.ndarray:
    """|a − the nearest of start + i·step, 0 ≤ i < count| (inf when count < 1). The step may
    be negative (ROS does not order a window whose low end passed its high end) or not finite
    (one sample): the index is clipped into range, so the nearest end is taken."""
    with np.errstate(divide="ignore", invalid="ignore"):
        i = np.rint((a - start) / step)
    i = np.clip(np.nan_to_num(i, nan=0.0, posinf=0.0, neginf=0.0), 0.0, np.maximum(count - 1, 0))
    value = np.where(np.isfinite(step), start + i * np.where(np.isfinite(step), step, 0.0), start)
    return np.where(count >= 1, np.abs(a - value), np.inf)


def bound_for(steps: Sequence[ReplayStep], planner: str, fixed: dict[str, Any],
              weight_v: float, weight_w: float) -> SampleSetBound | None:
    """The bound for a TrajectoryPlanner context, or None where it does not apply
    (dwa_local_planner samples differently; a holonomic robot adds strafing samples)."""
    if planner != "trajectory_planner":
        return None
    bound = SampleSetBound(steps, fixed, weight_v, weight_w)
    return None if bound.holonomic else bound
