"""The whole demonstration in closed loop (issue 21 step 3): move_base drives the demo from its
first step to the goal in the world rebuilt from its scans (`vagn.sim.rebuilt`), its local
planner's set switched as the robot would switch it, and the drive is compared with the demo.

Refining each context's set on its own segment judges a set where the demo entered the segment;
driven whole, one context's set decides where the robot enters the next. `drive_whole_demo`
reports that: per segment boundary, where (across the demonstrated path) the robot entered the
next segment, and per context how it drove there against the demo.

**The switching.** The context at the robot is the label of the demo step at the robot's
*progress* along the demonstrated path (`DemoPath`: the arc length of the path's point nearest
to the robot). Progress is tracked monotonically (`ProgressTracker`): each step it is searched
only a little ahead of the last one (`PROGRESS_WINDOW_M` plus the distance moved), never behind,
so where the path passes itself (a U-turn, a loop) the robot never jumps back to an earlier
segment nor ahead to a later one. The chooser (`LaggedContextChoice`) is asked at the runtime
policy's rate (`context.rate_hz`) and answers the context where the robot was `lag_s` ago; a
context without a set drives the default set, and so does the start, until `lag_s` has passed
(the runtime policy too starts on the default set until the first context has won its frames).

**The lag** (`policy_lag_s`) is the runtime switching policy's (`vagn.runtime.policy.
ContextPolicy`, built from `PolicySettings.from_context(config.context)`) with a perfect
classifier, one whose every prediction is the context at the robot with confidence 1: a new
context becomes active on its `frames_to_switch(1.0)`-th consecutive prediction (F: 1 with
`context.fast_confidence` set, the default; `hysteresis_frames` without it), predictions
`1 / rate_hz` apart, so it switches (F − 1) / rate_hz after its first prediction, and that first
prediction comes 0 … 1 / rate_hz after the robot crossed into the segment (the next slot). The
chooser, asked at the same slots and delayed by (F − 1) / rate_hz, switches on exactly the slot
the policy would: at the paper's 5 Hz, no delay beyond the slot (0 … 0.2 s after the crossing);
with the fixed M = 3 hysteresis 0.4 s (0.4 … 0.6 s). It is the policy's lag, not a
classifier's: a model whose predictions past a change are marginal adds its own (measured with
the shipped models on demos of unseen seeds: a mean 0.12–0.23 s from the crossing to the switch
with `fast_confidence` 0.85, 0.36–0.55 s with the fixed hysteresis). (A segment shorter than F
slots is the one difference: the policy never activates it, this chooser does for its length.)

**The figures** (`WholeDemoDrive`), on the planner-rate samples of the drive (`Rollout`) and of
the demo, in the world's frame: the outcome and duration; the Hausdorff distance between the
two paths (`vagn.eval.metrics.hausdorff_m`) and the mean distance of each path's samples to the
other's, both ways; per context (an executed sample's context is the label at its progress):
the mean |executed speed − demonstrated speed at the same progress| (as `vagn.eval.metrics.
speed_difference_by_context`, with the monotone progress), the clearance (the minimum over the
samples of the distance from the unpadded footprint to the world's returns,
`world.world.points`) against the demo's own there, and whether a sample's footprint covered an
unknown cell; per boundary where the robot entered the next segment: its lateral offset from
the demonstrated path at the boundary (m, left of the path positive), its heading error, when
it entered and when the chooser switched.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from vagn.config import Config
from vagn.errors import VagnError
from vagn.eval.closed_loop import DEFAULT_SET, PlannerController
from vagn.eval.metrics import arc_length_m, demo_speed_at, hausdorff_m
from vagn.runtime.policy import PolicySettings
from vagn.sim import occupancy as oc
from vagn.sim.geometry import circle_clearance
from vagn.sim.rebuilt import RebuiltWorld, Rollout, demo_poses, drive
from vagn.sim.world import Observation

__all__ = [
    "PROGRESS_WINDOW_M",
    "BoundaryEntry",
    "ContextFigures",
    "DemoPath",
    "LaggedContextChoice",
    "ProgressTracker",
    "WholeDemoDrive",
    "drive_whole_demo",
    "policy_lag_s",
    "whole_demo_time_limit_s",
]

#: how far ahead of the last progress (beyond the distance moved since) the robot's progress is
#: searched: enough to catch up after cutting a bend (2.5 m/s at a 10 Hz loop), too little to
#: reach the path's way back after a U-turn (π · r for a turn of radius r ≥ 0.1 m)
PROGRESS_WINDOW_M = 0.25
TANGENT_HALF_M = 0.1  #: the path's direction at a boundary: over ± this much arc length
_EPS_S = 1e-6


def policy_lag_s(config: Config) -> float:
    """The runtime switching policy's lag with a perfect classifier (confidence 1), beyond the
    wait for the next prediction slot: (frames_to_switch(1.0) − 1) / rate_hz (see the module
    docstring). Asked at `rate_hz`, a chooser delayed by it switches on the slot the policy
    would."""
    settings = PolicySettings.from_context(config.context)
    return (settings.frames_to_switch(1.0) - 1) / settings.rate_hz


def whole_demo_time_limit_s(demo_duration_s: float) -> float:
    """Three times the demo's duration, at least 30 s (`vagn.eval.closed_loop.
    default_time_limit_s`'s rule)."""
    return max(30.0, 3.0 * float(demo_duration_s))


# ---------------------------------------------------------------------------------- progress
@dataclass(frozen=True, eq=False)
class DemoPath:
    """The demonstrated path (the polyline through the demo's poses, N×2, the world's frame)
    with its per-step labels: arc length, the step at a progress, the segments (runs of one
    label)."""

    xy: np.ndarray  #: N×2
    labels: np.ndarray  #: N context indices
    s: np.ndarray = field(init=False)  #: N arc length from the first step (m)
    segment_of_step: np.ndarray = field(init=False)  #: N: the segment (run) of each step
    starts: np.ndarray = field(init=False)  #: S: each segment's first step

    def __post_init__(self) -> None:
        xy = np.asarray(self.xy, dtype=np.float64).reshape(-1, 2)
        labels = np.asarray(self.labels, dtype=np.int64).reshape(-1)
        if len(xy) < 2 or len(labels) != len(xy):
            raise VagnError(f"the demonstrated path needs ≥ 2 steps and a label per step "
                            f"(got {len(xy)} steps, {len(labels)} labels)")
        change = np.flatnonzero(np.diff(labels) != 0) + 1
        object.__setattr__(self, "xy", xy)
        object.__setattr__(self, "labels", labels)
        object.__setattr__(self, "s", arc_length_m(xy))
        object.__setattr__(self, "starts", np.concatenate([[0], change]).astype(np.int64))
        object.__setattr__(self, "segment_of_step", np.cumsum(
            np.isin(np.arange(len(xy)), change)).astype(np.int64))

    @property
    def length_m(self) -> float:
        return float(self.s[-1])

    def step_at(self, progress_m: np.ndarray | float) -> np.ndarray:
        """The demo step at each progress: the last one whose arc length is at most it (where
        the demo stood still, the last step there)."""
        i = np.searchsorted(self.s, np.asarray(progress_m, dtype=np.float64), side="right") - 1
        return np.clip(i, 0, len(self.s) - 1)

    def label_at(self, progress_m: np.ndarray | float) -> np.ndarray:
        return np.asarray(self.labels[self.step_at(progress_m)])

    def segment_at(self, progress_m: np.ndarray | float) -> np.ndarray:
        return np.asarray(self.segment_of_step[self.step_at(progress_m)])

    def point_at(self, progress_m: float) -> np.ndarray:
        """The path's point at a progress (interpolated over arc length)."""
        s_u, first = np.unique(self.s, return_index=True)
        p = float(np.clip(progress_m, 0.0, self.length_m))
        return np.array([np.interp(p, s_u, self.xy[first, 0]),
                         np.interp(p, s_u, self.xy[first, 1])])

    def tangent_at(self, progress_m: float) -> np.ndarray:
        """The path's unit direction at a progress, over ± `TANGENT_HALF_M` of arc length (a
        stop on the path does not make it undefined)."""
        a = self.point_at(progress_m - TANGENT_HALF_M)
        b = self.point_at(progress_m + TANGENT_HALF_M)
        d = b - a
        n = math.hypot(*d)
        return d / n if n > 0 else np.array([1.0, 0.0])


class ProgressTracker:
    """The robot's progress along a `DemoPath`, monotone: each update searches the path from
    the last progress to `window_m` plus the distance moved since ahead of it, takes the
    point nearest to the robot there, and keeps the larger of it and the last progress."""

    def __init__(self, path: DemoPath, window_m: float = PROGRESS_WINDOW_M) -> None:
        self.path = path
        self.window_m = float(window_m)
        xy = path.xy
        self._a = xy[:-1]
        self._ab = xy[1:] - xy[:-1]
        self._len2 = (self._ab * self._ab).sum(axis=1)
        self.reset()

    def reset(self) -> None:
        self.progress_m = 0.0
        self._last: tuple[float, float] | None = None

    def update(self, x: float, y: float) -> float:
        moved = 0.0 if self._last is None else math.hypot(x - self._last[0], y - self._last[1])
        self._last = (x, y)
        s = self.path.s
        lo = self.progress_m
        hi = min(lo + self.window_m + moved, float(s[-1]))
        # the segments (point k to k + 1) that reach into [lo, hi]
        k0 = min(len(s) - 2, max(0, int(np.searchsorted(s, lo, side="right")) - 1))
        k1 = min(len(s) - 1, max(k0 + 1, int(np.searchsorted(s, hi, side="right"))))
        a, ab, len2 = self._a[k0:k1], self._ab[k0:k1], self._len2[k0:k1]
        seg_len = np.sqrt(len2)
        p = np.array([x, y])
        safe = np.where(len2 > 0, len2, 1.0)
        t = np.where(len2 > 0, ((p - a) * ab).sum(axis=1) / safe, 0.0)
        # only the part of each segment inside [lo, hi]
        s0 = s[k0:k1]
        with np.errstate(invalid="ignore", divide="ignore"):
            t_lo = np.where(seg_len > 0, (lo - s0) / np.where(seg_len > 0, seg_len, 1.0), 0.0)
            t_hi = np.where(seg_len > 0, (hi - s0) / np.where(seg_len > 0, seg_len, 1.0), 0.0)
        t = np.clip(t, np.clip(t_lo, 0.0, 1.0), np.clip(t_hi, 0.0, 1.0))
        d2 = ((p - (a + t[:, None] * ab)) ** 2).sum(axis=1)
        k = int(np.argmin(d2))
        self.progress_m = max(lo, float(s0[k] + t[k] * seg_len[k]))
        return self.progress_m

    def track(self, xy: np.ndarray) -> np.ndarray:
        """The progress of a whole sequence of positions (N×2), from a reset."""
        self.reset()
        return np.array([self.update(float(x), float(y)) for x, y in
                         np.asarray(xy, dtype=np.float64).reshape(-1, 2)])


# ---------------------------------------------------------------------------------- chooser
class LaggedContextChoice:
    """choose() for a `PlannerController` asked at every step: the set of the context where
    the robot was `lag_s` ago (its tracked progress then, `DemoPath.label_at`), decided at
    `rate_hz` slots (the first step, then every 1 / rate_hz s) and held in between; None (the
    default set) for a context without a set and until `lag_s` has passed. It sees every step
    (rather than only its slots) to know where the robot was at any time since.

    `decisions` logs every slot's (time, segment, context index), for the report."""

    def __init__(self, path: DemoPath, context_names: tuple[str, ...], known: frozenset[str],
                 lag_s: float, rate_hz: float) -> None:
        if lag_s < 0 or not math.isfinite(lag_s):
            raise VagnError(f"lag_s must be a finite number ≥ 0, got {lag_s}")
        if rate_hz <= 0:
            raise VagnError(f"rate_hz must be positive, got {rate_hz}")
        self.path = path
        self.context_names = tuple(context_names)
        self.known = frozenset(known)
        self.lag_s = float(lag_s)
        self.period_s = 1.0 / float(rate_hz)
        self.tracker = ProgressTracker(path)
        self.reset(0)

    def reset(self, seed: int) -> None:
        self.tracker.reset()
        self._times: list[float] = []
        self._progress: list[float] = []
        self._next_s: float | None = None
        self._active: str | None = None
        self.decisions: list[tuple[float, int, int]] = []  #: (t_s, segment, context); −1: none

    def __call__(self, observation: Observation, sim_time_s: float) -> str | None:
        t = float(sim_time_s)
        s = observation.state
        self._times.append(t)
        self._progress.append(self.tracker.update(float(s.x_m), float(s.y_m)))
        if self._next_s is not None and t < self._next_s - _EPS_S:
            return self._active
        self._next_s = (t if self._next_s is None else self._next_s) + self.period_s
        then = t - self.lag_s
        if then < -_EPS_S:  # not yet lag_s since the start: the default set
            self.decisions.append((t, -1, -1))
            self._active = None
            return None
        # the latest step at or before `then` (the exact step when lag_s is a multiple of it)
        i = max(0, int(np.searchsorted(self._times, then + _EPS_S, side="right")) - 1)
        p = self._progress[i]
        context = int(self.path.label_at(p))
        self.decisions.append((t, int(self.path.segment_at(p)), context))
        name = self.context_names[context]
        self._active = name if name in self.known else None
        return self._active


# ---------------------------------------------------------------------------------- figures
@dataclass(frozen=True)
class ContextFigures:
    """One context over the drive's samples at that context (by progress) and the demo's."""

    context: str
    parameter_set: str  #: the set driven in it ("default" for a context without one)
    samples: int  #: the drive's samples in this context (0: it never got there)
    time_s: float  #: the drive's time there (samples × the step)
    demo_time_s: float
    speed_mps: float  #: mean measured |v| (NaN without samples)
    demo_speed_mps: float
    speed_diff_mps: float  #: mean |executed − demonstrated speed at the same progress|
    clearance_m: float  #: min footprint distance to the world's returns (inf: none near)
    demo_clearance_m: float
    entered_unknown: bool  #: a sample's footprint covered an unknown cell


@dataclass(frozen=True)
class BoundaryEntry:
    """The robot's entry into one segment from the one before (a label change of the demo)."""

    boundary: int  #: 0 for the first boundary (segment 0 → 1)
    demo_step: int  #: the next segment's first step
    from_context: str
    to_context: str
    progress_m: float  #: the boundary's arc length along the demonstrated path
    demo_t_s: float  #: when the demo crossed it (since the demo's start)
    entered: bool  #: the drive reached the next segment
    t_s: float  #: when the robot entered it (NaN: never)
    switched_t_s: float  #: when the chooser first decided it, or a later one (NaN: never)
    lateral_offset_m: float  #: across the path at the boundary, left positive (NaN: never)
    heading_error_rad: float  #: robot yaw − the path's direction there (NaN: never)


@dataclass(frozen=True, eq=False)
class WholeDemoDrive:
    """The whole demo driven in closed loop (see the module docstring); `to_dict` gives the
    JSON figures."""

    outcome: str  #: "goal" | "collision" | "timeout" | "aborted" | "stalled"
    seed: int
    lag_s: float
    rate_hz: float
    time_limit_s: float
    duration_s: float
    demo_duration_s: float
    path_length_m: float
    demo_path_length_m: float
    progress_m: float  #: how far along the demonstrated path the drive got
    hausdorff_m: float
    mean_distance_m: float  #: the mean of the two below
    mean_distance_to_demo_m: float  #: the drive's samples to the demo's nearest
    mean_distance_from_demo_m: float  #: the demo's samples to the drive's nearest
    entered_unknown: bool  #: the world's flag (checked at the physics rate)
    unknown_ticks: int
    sets: tuple[str, ...]  #: the contexts driven with their own set
    contexts: tuple[ContextFigures, ...]
    boundaries: tuple[BoundaryEntry, ...]
    switches: tuple[tuple[float, str], ...]  #: (t_s, context or "default") at each change
    #: move_base's tallies over the drive (failed cycles, replans, recoveries, escapes, …)
    move_base_counts: dict[str, int]
    rollout: Rollout = field(repr=False)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON: floats rounded to 4 decimals, NaN and inf as None; deterministic."""
        out: dict[str, Any] = {k: _plain(getattr(self, k)) for k in (
            "outcome", "seed", "lag_s", "rate_hz", "time_limit_s", "duration_s",
            "demo_duration_s", "path_length_m", "demo_path_length_m", "progress_m",
            "hausdorff_m", "mean_distance_m", "mean_distance_to_demo_m",
            "mean_distance_from_demo_m", "entered_unknown", "unknown_ticks")}
        out["sets"] = list(self.sets)
        out["contexts"] = {c.context: {k: _plain(v) for k, v in vars(c).items()
                                       if k != "context"} for c in self.contexts}
        out["boundaries"] = [{k: _plain(v) for k, v in vars(b).items()}
                             for b in self.boundaries]
        out["switches"] = [[_plain(t), name] for t, name in self.switches]
        out["move_base_counts"] = {k: int(v) for k, v in sorted(self.move_base_counts.items())}
        return out


def _plain(value: Any) -> Any:
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return round(v, 4) + 0.0 if math.isfinite(v) else None  # + 0.0: no "-0.0"
    return value


# ---------------------------------------------------------------------------------- the drive
def drive_whole_demo(
    world: RebuiltWorld,
    labels: np.ndarray,
    context_names: tuple[str, ...],
    sets: Mapping[str, Mapping[str, Any]],
    config: Config,
    *,
    lag_s: float,
    seed: int = 0,
    time_limit_s: float | None = None,
    planner: str | None = None,
    fixed: Mapping[str, Any] | None = None,
) -> WholeDemoDrive:
    """Drive the demo of `world` from its first step to the goal with move_base
    (`PlannerController`), the local planner's set switched by `LaggedContextChoice` (the
    context of each demo step `labels[i]`, an index into `context_names`; `sets` maps a
    context to its {ROS name: value}, a context without one drives the default set, which
    `sets["default"]` replaces), asked at `config.context.rate_hz`, delayed by `lag_s` (the
    runtime policy's: `policy_lag_s(config)`). `time_limit_s` defaults to
    `whole_demo_time_limit_s`; a stall ends the drive as `config.harness` says; `planner` and
    `fixed` go to the controller (a library's). Bad input is a VagnError."""
    demo = world.demo
    names = tuple(str(n) for n in context_names)
    labels = np.asarray(labels).reshape(-1)
    if len(labels) != demo.num_steps:
        raise VagnError(f"labels: {len(labels)} for a demo of {demo.num_steps} steps")
    if labels.size and (not np.issubdtype(labels.dtype, np.integer)
                        or labels.min() < 0 or labels.max() >= len(names)):
        raise VagnError(f"labels must be context indices in 0 … {len(names) - 1}")
    if DEFAULT_SET in names:
        raise VagnError(f"a context may not be named '{DEFAULT_SET}' (the default set's name)")
    unknown = sorted(set(sets) - set(names) - {DEFAULT_SET})
    if unknown:
        raise VagnError(f"a set for '{unknown[0]}', which is not one of the contexts "
                        f"({', '.join(names)})")
    poses = demo_poses(demo)
    path = DemoPath(poses[:, :2], labels)
    demo_t = (np.asarray(demo.stamp_ns, dtype=np.int64) - int(demo.stamp_ns[0])) / 1e9
    demo_duration = float(demo_t[-1])
    limit = whole_demo_time_limit_s(demo_duration) if time_limit_s is None else float(
        time_limit_s)
    if not limit > 0:
        raise VagnError(f"time_limit_s must be positive, got {time_limit_s}")
    rate = config.context.rate_hz
    known = frozenset(k for k in sets if k != DEFAULT_SET)
    chooser = LaggedContextChoice(path, names, known, lag_s, rate)
    controller = PlannerController(config, {k: dict(v) for k, v in sets.items()}, chooser,
                                   planner=planner, fixed=fixed, needs_images=False,
                                   name="whole demo")
    h = config.harness
    rollout = drive(world, controller, seed, step=0, time_limit_s=limit,
                    stall_timeout_s=h.stall_timeout_s, stall_distance_m=h.stall_distance_m)

    xy = rollout.poses[:, :2]
    progress = ProgressTracker(path).track(xy)
    ctx = path.label_at(progress)
    demo_speed = np.abs(np.asarray(demo.velocity, dtype=np.float64)[:, 0])
    speed = np.abs(rollout.velocities[:, 0])
    speed_diff = np.abs(speed - demo_speed_at(path.xy, demo_speed, progress))
    footprint = np.asarray(config.robot.footprint, dtype=np.float64)
    returns = np.asarray(world.world.points, dtype=np.float64).reshape(-1, 2)
    tree = cKDTree(returns) if len(returns) else None
    unknown_at = np.array([oc.footprint_contact(float(x), float(y), float(th), footprint,
                                                world.occupancy, world.cells, world.frame)[1]
                           for x, y, th in rollout.poses], dtype=bool)
    step_s = world.step_dt_s
    demo_dt = np.diff(demo_t, append=demo_t[-1])  # a step's time until the next
    figures = []
    for k, name in enumerate(names):
        mine, theirs = ctx == k, labels == k
        figures.append(ContextFigures(
            context=name, parameter_set=name if name in known else DEFAULT_SET,
            samples=int(mine.sum()), time_s=float(mine.sum() * step_s),
            demo_time_s=float(demo_dt[theirs].sum()),
            speed_mps=_mean(speed[mine]), demo_speed_mps=_mean(demo_speed[theirs]),
            speed_diff_mps=_mean(speed_diff[mine]),
            clearance_m=_clearance(rollout.poses[mine], footprint, returns, tree),
            demo_clearance_m=_clearance(poses[theirs], footprint, returns, tree),
            entered_unknown=bool(unknown_at[mine].any())))

    segment = path.segment_at(progress)
    decided = [(t, seg) for t, seg, _ in chooser.decisions]
    boundaries = []
    for j, first in enumerate(path.starts[1:]):
        first = int(first)
        entered = np.flatnonzero(segment >= j + 1)
        b = BoundaryEntry(
            boundary=j, demo_step=first, from_context=names[int(labels[first - 1])],
            to_context=names[int(labels[first])], progress_m=float(path.s[first]),
            demo_t_s=float(demo_t[first]), entered=bool(len(entered)), t_s=math.nan,
            switched_t_s=math.nan, lateral_offset_m=math.nan, heading_error_rad=math.nan)
        if len(entered):
            e = int(entered[0])
            lateral, heading = _entry_offset(path, float(path.s[first]), rollout.poses, e)
            t_in = float(rollout.times_s[e])
            switched = next((t for t, seg in decided if seg >= j + 1 and t >= t_in - _EPS_S),
                            math.nan)
            b = dataclasses.replace(b, t_s=t_in, switched_t_s=switched,
                                    lateral_offset_m=lateral, heading_error_rad=heading)
        boundaries.append(b)

    switches: list[tuple[float, str]] = []
    for t, _, c in chooser.decisions:
        name = DEFAULT_SET if c < 0 or names[c] not in known else names[c]
        if not switches or switches[-1][1] != name:
            switches.append((t, name))

    demo_xy, tree_demo = path.xy, cKDTree(path.xy)
    to_demo = float(tree_demo.query(xy)[0].mean())
    from_demo = float(cKDTree(xy).query(demo_xy)[0].mean())
    return WholeDemoDrive(
        outcome=rollout.outcome, seed=int(seed), lag_s=float(lag_s), rate_hz=float(rate),
        time_limit_s=limit, duration_s=float(rollout.times_s[-1] - rollout.times_s[0]),
        demo_duration_s=demo_duration,
        path_length_m=float(arc_length_m(xy)[-1]), demo_path_length_m=path.length_m,
        progress_m=float(progress[-1]), hausdorff_m=hausdorff_m(xy, demo_xy),
        mean_distance_m=0.5 * (to_demo + from_demo), mean_distance_to_demo_m=to_demo,
        mean_distance_from_demo_m=from_demo, entered_unknown=bool(rollout.entered_unknown),
        unknown_ticks=int(rollout.unknown_ticks),
        sets=tuple(n for n in names if n in known), contexts=tuple(figures),
        boundaries=tuple(boundaries), switches=tuple(switches),
        move_base_counts={k: int(v) for k, v in controller.counts.items()}, rollout=rollout)


def _mean(values: np.ndarray) -> float:
    return float(values.mean()) if len(values) else math.nan


def _clearance(poses: np.ndarray, footprint: np.ndarray, returns: np.ndarray,
               tree: cKDTree | None) -> float:
    """The minimum over `poses` of the distance from the footprint to the returns (negative
    for a return inside it; inf without poses or returns), exact on a subset: with d0 the
    distance from a pose's centre to its nearest return and R the footprint's circumradius,
    every return q is at least |q − c| − R from the footprint and the nearest is at most d0,
    so only the returns within d0 + R can set the pose's minimum, and a pose with
    d0 − R ≥ the best so far cannot lower it (poses are taken nearest first)."""
    if tree is None or len(poses) == 0:
        return math.inf
    radius = float(np.hypot(footprint[:, 0], footprint[:, 1]).max())
    d0, _ = tree.query(poses[:, :2])
    best = math.inf
    for i in np.argsort(d0, kind="stable"):
        if d0[i] - radius >= best:
            break
        near = tree.query_ball_point(poses[i, :2], float(d0[i]) + radius)
        circles = np.column_stack([returns[near], np.zeros(len(near))])
        best = min(best, float(circle_clearance(poses[i:i + 1], footprint, circles).min()))
    return best


def _entry_offset(path: DemoPath, boundary_m: float, poses: np.ndarray,
                  e: int) -> tuple[float, float]:
    """Where the robot crossed the boundary's gate (the line across the path at the boundary,
    normal to its direction): its offset along the gate (left of the path positive) and its
    heading error, interpolated between the samples before and at the entry `e` when they lie
    on both sides of the gate, else at sample `e`."""
    origin, tangent = path.point_at(boundary_m), path.tangent_at(boundary_m)
    normal = np.array([-tangent[1], tangent[0]])
    rel = poses[:, :2] - origin
    along = rel @ tangent
    lateral = rel @ normal
    yaw = poses[:, 2]
    f = 1.0
    if e > 0 and along[e - 1] < 0 <= along[e]:
        f = float(-along[e - 1] / (along[e] - along[e - 1]))
    i0 = max(e - 1, 0) if f < 1.0 else e
    lat = float(lateral[i0] + f * (lateral[e] - lateral[i0]))
    dyaw = math.atan2(math.sin(yaw[e] - yaw[i0]), math.cos(yaw[e] - yaw[i0]))
    heading = float(yaw[i0] + f * dyaw) - math.atan2(tangent[1], tangent[0])
    return lat, math.atan2(math.sin(heading), math.cos(heading))
