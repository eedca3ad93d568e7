"""The closed-loop metrics, defined once (the report quotes these definitions).

Every metric compares one trial (`vagn.eval.closed_loop.Trial`) with the demonstration the
library was tuned on, both sampled at the planner rate in the map frame:

* **success**: the trial reached the goal (`sim.goal_tolerance_m`) without a collision.
* **Hausdorff distance** (m): between the executed and the demonstrated trajectories of the
  robot's centre, as point sets (the samples): max of scipy's directed Hausdorff distances
  both ways. Being a maximum, it is set at one place; the report names that place's
  ground-truth context (*where*): the context of the demonstrated sample farthest from the
  trial, or of the demonstrated sample nearest to the trial's sample farthest from it.
* **clearance** (m), per obstacle context: for each bin, the minimum over the trajectory of the
  distance from the robot's footprint (`robot.footprint`, unpadded) to the bin's surface
  (negative when they overlap); a bin belongs to the ground-truth context at its centre
  (`Course.context_at`); a context's clearance is the mean over its bins.
* **speed difference** (m/s), per context: every executed sample is matched to the
  demonstration by *progress*: the arc length, along the demonstrated path (the polyline
  through its samples), of the path's point nearest to the sample; the demonstrated speed at
  that progress is interpolated linearly over the demonstration's arc length. The metric is the
  mean over the samples in a context of |executed speed − demonstrated speed|, speeds being
  the measured |v|; a sample's context is the ground truth at the *executed* pose (where the
  robot was, so a method is judged on the stretch it drove in that context).

Per method (`summarize`): the success rate over all trials; every other metric is averaged over
the successful trials only, with its standard deviation (ddof = 1; NaN below two trials) as the
spread, and the half-width of the 95 % confidence interval of that mean (Student's t with n − 1
degrees of freedom: t · std / √n); the success rate's 95 % interval is Wilson's score interval.
Everything is plain numpy/scipy.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy import stats
from scipy.spatial.distance import directed_hausdorff

from vagn.sim.course import Course
from vagn.sim.geometry import circle_clearance

if TYPE_CHECKING:
    from vagn.eval.closed_loop import Trial

_CHUNK = 256  #: samples per block of the samples × segments distance matrix


# ---------------------------------------------------------------------------------- geometry
def hausdorff_m(a_xy: np.ndarray, b_xy: np.ndarray) -> float:
    """The (symmetric) Hausdorff distance between two point sequences (N×2, M×2)."""
    return hausdorff_where(a_xy, b_xy)[0]


def hausdorff_where(a_xy: np.ndarray, b_xy: np.ndarray) -> tuple[float, int]:
    """The Hausdorff distance between `a_xy` and `b_xy` (as `hausdorff_m`) and the index of the
    sample of `b` that attains it: b's sample farthest from a, or, when a's farthest sample
    sets the distance, b's sample nearest to that one (−1 when either is empty)."""
    a = np.asarray(a_xy, dtype=np.float64).reshape(-1, 2)
    b = np.asarray(b_xy, dtype=np.float64).reshape(-1, 2)
    if len(a) == 0 or len(b) == 0:
        return math.nan, -1
    d_ab, _, j_b = directed_hausdorff(a, b)
    d_ba, i_b, _ = directed_hausdorff(b, a)
    return (float(d_ab), int(j_b)) if d_ab >= d_ba else (float(d_ba), int(i_b))


def footprint_clearances_m(
    poses: np.ndarray, footprint: np.ndarray | Sequence[Sequence[float]], circles: np.ndarray
) -> np.ndarray:
    """N×K: the distance from the footprint polygon (robot frame) placed at each pose (N×3 x,
    y, yaw) to each circle's surface (K×3 x, y, radius); negative when they overlap (a centre
    inside the footprint included). The simulator's own collision geometry."""
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    circles = np.asarray(circles, dtype=np.float64).reshape(-1, 3)
    if len(poses) == 0:
        return np.zeros((0, len(circles)))
    return circle_clearance(poses, np.asarray(footprint, dtype=np.float64), circles)


def footprint_clearance_m(
    poses: np.ndarray,
    footprint: np.ndarray | Sequence[Sequence[float]],
    centre: Sequence[float],
    radius: float,
) -> float:
    """The minimum over the trajectory (N×3) of the distance from the footprint to the surface
    of the circle (`centre`, `radius`); ≤ 0 on contact, inf for an empty trajectory."""
    circle = np.array([[float(centre[0]), float(centre[1]), float(radius)]])
    d = footprint_clearances_m(poses, footprint, circle)
    return float(d.min()) if d.size else math.inf


def bin_clearances_m(
    poses: np.ndarray, footprint: np.ndarray | Sequence[Sequence[float]], course: Course
) -> np.ndarray:
    """K: every bin's minimum clearance over the trajectory (inf for an empty trajectory)."""
    d = footprint_clearances_m(poses, footprint, course.circles)
    if d.shape[0] == 0:
        return np.full(len(course.circles), np.inf)
    return np.asarray(d.min(axis=0))


def bin_contexts(course: Course) -> np.ndarray:
    """K: the ground-truth context index of every bin (at its centre)."""
    if len(course.circles) == 0:
        return np.zeros(0, dtype=np.int64)
    return course.context_at(course.circles[:, :2])


def obstacle_contexts(course: Course) -> tuple[str, ...]:
    """The contexts that hold at least one bin, in the course's context order."""
    used = set(bin_contexts(course).tolist())
    return tuple(n for i, n in enumerate(course.context_names) if i in used)


def clearance_by_context(
    poses: np.ndarray, footprint: np.ndarray | Sequence[Sequence[float]], course: Course
) -> dict[str, float]:
    """Per obstacle context: the mean over its bins of their minimum clearance (m)."""
    per_bin = bin_clearances_m(poses, footprint, course)
    ctx = bin_contexts(course)
    return {
        name: float(per_bin[ctx == course.context_names.index(name)].mean())
        for name in obstacle_contexts(course)
    }


# ---------------------------------------------------------------------------------- speed
def arc_length_m(path_xy: np.ndarray) -> np.ndarray:
    """M: the cumulative length of the polyline through the points, from 0."""
    p = np.asarray(path_xy, dtype=np.float64).reshape(-1, 2)
    if len(p) == 0:
        return np.zeros(0)
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])


def path_progress_m(path_xy: np.ndarray, points_xy: np.ndarray) -> np.ndarray:
    """N: for each point, the arc length along the path (the polyline through `path_xy`, M×2)
    of the path's point nearest to it (the first such, along the path, on a tie)."""
    path = np.asarray(path_xy, dtype=np.float64).reshape(-1, 2)
    pts = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    if len(path) == 0:
        return np.full(len(pts), np.nan)
    s = arc_length_m(path)
    if len(path) == 1:
        return np.zeros(len(pts))
    a, b = path[:-1], path[1:]
    ab = b - a
    len2 = (ab * ab).sum(axis=1)
    seg_len = np.sqrt(len2)
    out = np.empty(len(pts))
    for lo in range(0, len(pts), _CHUNK):
        p = pts[lo : lo + _CHUNK, None, :]  # n×1×2
        with np.errstate(invalid="ignore", divide="ignore"):
            t = np.where(len2 > 0, ((p - a) * ab).sum(-1) / np.where(len2 > 0, len2, 1.0), 0.0)
        t = np.clip(t, 0.0, 1.0)  # n×S
        d2 = ((p - (a + t[..., None] * ab)) ** 2).sum(-1)
        k = np.argmin(d2, axis=1)
        rows = np.arange(len(k))
        out[lo : lo + _CHUNK] = s[k] + t[rows, k] * seg_len[k]
    return out


def demo_speed_at(demo_xy: np.ndarray, demo_speed: np.ndarray, progress_m: np.ndarray) -> np.ndarray:
    """The demonstration's speed at the given progress values, interpolated linearly over its
    arc length (where it stood still, the first sample at that arc length counts; clamped to
    its first and last values outside)."""
    s = arc_length_m(demo_xy)
    speed = np.asarray(demo_speed, dtype=np.float64).reshape(-1)
    if len(s) == 0:
        return np.full(len(np.atleast_1d(progress_m)), np.nan)
    s_unique, first = np.unique(s, return_index=True)
    return np.interp(np.asarray(progress_m, dtype=np.float64), s_unique, speed[first])


def speed_difference_by_context(
    executed_xy: np.ndarray,
    executed_speed: np.ndarray,
    executed_contexts: np.ndarray,
    demo_xy: np.ndarray,
    demo_speed: np.ndarray,
    context_names: Sequence[str],
) -> dict[str, float]:
    """Per context (every name; NaN where no executed sample lies in it): the mean absolute
    difference between the executed speed and the demonstrated speed at the same progress."""
    progress = path_progress_m(demo_xy, executed_xy)
    diff = np.abs(np.abs(np.asarray(executed_speed, dtype=np.float64))
                  - np.abs(demo_speed_at(demo_xy, demo_speed, progress)))
    ctx = np.asarray(executed_contexts, dtype=np.int64)
    return {
        name: float(diff[ctx == k].mean()) if (ctx == k).any() else math.nan
        for k, name in enumerate(context_names)
    }


# ---------------------------------------------------------------------------------- per trial
@dataclass(frozen=True)
class TrialMetrics:
    """One trial's metrics (see the module docstring)."""

    method: str
    seed: int
    outcome: str
    success: bool
    duration_s: float
    path_length_m: float
    hausdorff_m: float
    hausdorff_context: str  #: where the Hausdorff distance is set (see `hausdorff_where`)
    clearance_m: dict[str, float]  #: per obstacle context
    speed_diff_mps: dict[str, float]  #: per context (NaN: not visited)

    def row(self) -> dict[str, Any]:
        """A flat record (for CSV/JSON): per-context values under `clearance_m.<context>` and
        `speed_diff_mps.<context>`."""
        out: dict[str, Any] = {
            "method": self.method, "seed": self.seed, "outcome": self.outcome,
            "success": self.success, "duration_s": self.duration_s,
            "path_length_m": self.path_length_m, "hausdorff_m": self.hausdorff_m,
            "hausdorff_context": self.hausdorff_context,
        }
        out.update({f"clearance_m.{k}": v for k, v in self.clearance_m.items()})
        out.update({f"speed_diff_mps.{k}": v for k, v in self.speed_diff_mps.items()})
        return out

    def values(self) -> dict[str, float]:
        """The numeric metrics of `row`, the ones `summarize` averages."""
        return {k: float(v) for k, v in self.row().items()
                if k not in ("method", "seed", "outcome", "success", "hausdorff_context")}


def trial_metrics(
    trial: Trial,
    demonstration: Trial,
    course: Course,
    footprint: np.ndarray | Sequence[Sequence[float]],
) -> TrialMetrics:
    """All of a trial's metrics against the demonstration (`footprint`: the robot's polygon,
    `config.robot.footprint`)."""
    demo_xy = demonstration.poses[:, :2]
    hd, at = hausdorff_where(trial.poses[:, :2], demo_xy)
    # the demonstration carries its ground-truth context per sample
    where = course.context_names[int(demonstration.contexts[at])] if at >= 0 else ""
    return TrialMetrics(
        method=trial.method,
        seed=trial.seed,
        outcome=trial.outcome,
        success=trial.success,
        duration_s=trial.duration_s,
        path_length_m=trial.path_length_m,
        hausdorff_m=hd,
        hausdorff_context=where,
        clearance_m=clearance_by_context(trial.poses, footprint, course),
        speed_diff_mps=speed_difference_by_context(
            trial.poses[:, :2], trial.speeds_mps, trial.contexts,
            demo_xy, demonstration.speeds_mps, course.context_names,
        ),
    )


# ---------------------------------------------------------------------------------- per method
@dataclass(frozen=True)
class MethodSummary:
    """One method over its trials: the success rate; means and spreads over the successes."""

    method: str
    n_trials: int
    n_success: int
    mean: dict[str, float] = field(default_factory=dict)
    std: dict[str, float] = field(default_factory=dict)
    #: over the successes: how many trials' Hausdorff distance was set in each context, most first
    hausdorff_contexts: dict[str, int] = field(default_factory=dict)
    #: the half-width of each mean's 95 % confidence interval (NaN below two values)
    ci95: dict[str, float] = field(default_factory=dict)

    @property
    def success_rate(self) -> float:
        return self.n_success / self.n_trials if self.n_trials else math.nan

    @property
    def success_ci95(self) -> tuple[float, float]:
        """Wilson's 95 % score interval of the success rate (NaN without trials)."""
        return wilson_interval(self.n_success, self.n_trials)

    def row(self) -> dict[str, Any]:
        out: dict[str, Any] = {"method": self.method, "n_trials": self.n_trials,
                               "n_success": self.n_success, "success_rate": self.success_rate}
        for k in self.mean:
            out[f"{k}.mean"] = self.mean[k]
            out[f"{k}.std"] = self.std[k]
            out[f"{k}.ci95"] = self.ci95[k]
        return out


def mean_ci95(values: np.ndarray) -> float:
    """The half-width of the 95 % confidence interval of the mean of `values` (Student's t,
    n − 1 degrees of freedom); NaN below two values."""
    n = len(values)
    if n < 2:
        return math.nan
    return float(stats.t.ppf(0.975, n - 1) * values.std(ddof=1) / math.sqrt(n))


def wilson_interval(successes: int, trials: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson's score interval for a binomial proportion (95 % by default); it stays inside
    [0, 1] and is not degenerate at 0 or n successes, unlike the normal approximation."""
    if trials <= 0:
        return math.nan, math.nan
    p = successes / trials
    denom = 1.0 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denom
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def summarize(metrics: Sequence[TrialMetrics], method: str | None = None) -> MethodSummary:
    """Aggregate one method's trials (NaN entries, e.g. an unvisited context, are left out of
    that metric's mean)."""
    name = method if method is not None else (metrics[0].method if metrics else "")
    good = [m for m in metrics if m.success]
    keys: list[str] = []
    for m in metrics:
        keys.extend(k for k in m.values() if k not in keys)
    mean: dict[str, float] = {}
    std: dict[str, float] = {}
    ci95: dict[str, float] = {}
    for k in keys:
        vals = np.asarray([m.values().get(k, math.nan) for m in good], dtype=np.float64)
        vals = vals[np.isfinite(vals)]
        mean[k] = float(vals.mean()) if len(vals) else math.nan
        std[k] = float(vals.std(ddof=1)) if len(vals) > 1 else math.nan
        ci95[k] = mean_ci95(vals)
    where = dict(Counter(m.hausdorff_context for m in good).most_common())
    return MethodSummary(name, len(metrics), len(good), mean, std, where, ci95)


def summarize_all(metrics: Sequence[TrialMetrics]) -> dict[str, MethodSummary]:
    """`summarize` per method, in the order methods first appear."""
    by: dict[str, list[TrialMetrics]] = {}
    for m in metrics:
        by.setdefault(m.method, []).append(m)
    return {k: summarize(v, k) for k, v in by.items()}

