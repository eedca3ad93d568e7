"""The plan as move_base hands it to the local planner, and the 1 m local goal, for many steps.

`clip_windows` follows base_local_planner's transformGlobalPlan (goal_functions.cpp): skip plan
points until the first one within R of the robot, then keep points up to and including the first
one beyond R, where R is half the larger side of the local costmap. prunePlan and everything after
it belong to the planner models (`vagn.planners`), which receive this clipped plan.

One piece of prunePlan's effect is carried here because it is *state*: TrajectoryPlannerROS
prunes its stored copy of the global plan every cycle, so the part the robot has driven past
is gone for good (until a new plan arrives through setPlan). Without that, a course whose route
comes back within R of itself (a U-turn) would hand the planner the leg it has already driven.
`pruned_starts` replays that history: per step, the first plan point within 1 m at or after
the previous step's. Where no point is within 1 m, ROS would erase the whole plan; vagn keeps
the previous start instead, so that one moment of a human straying from the plan does not blank
the rest of the demonstration.

The functions are vectorized over the steps that share one plan message; the robot poses are
given in the plan's own frame (distances do not depend on the frame). `PlanTracker` applies
them step by step in a closed loop (`vagn.planners.move_base`); `vagn ingest` applies them to
a whole bag.
"""

from __future__ import annotations

import numpy as np

_CHUNK = 512  # steps per block: bounds the steps × plan-points distance matrix


PRUNE_DISTANCE_SQ = 1.0  #: prunePlan keeps points from the first one closer than 1 m


def pruned_starts(plan_xy: np.ndarray, robots_xy: np.ndarray, start: int = 0) -> np.ndarray:
    """Per robot position (in order), where the pruned plan starts (see the module docstring)."""
    out = np.empty(len(robots_xy), dtype=np.int64)
    for k, (x, y) in enumerate(robots_xy):
        ahead = plan_xy[start:]
        near = np.flatnonzero((ahead[:, 0] - x) ** 2 + (ahead[:, 1] - y) ** 2 < PRUNE_DISTANCE_SQ)
        if len(near):
            start += int(near[0])
        out[k] = start
    return out


def clip_windows(
    plan_xy: np.ndarray,
    robots_xy: np.ndarray,
    radius_m: float,
    starts: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Per robot position, the [first, last] indices of transformGlobalPlan's window over the
    plan from `starts` on (default: the whole plan); first > last: an empty window, when no
    plan point is within R."""
    n, m = len(robots_xy), len(plan_xy)
    first = np.zeros(n, dtype=np.int64)
    last = np.full(n, -1, dtype=np.int64)
    if m == 0:
        return first, last
    starts = np.zeros(n, dtype=np.int64) if starts is None else starts
    cols = np.arange(m)
    for s in range(0, n, _CHUNK):
        r = robots_xy[s : s + _CHUNK]
        d2 = (plan_xy[None, :, 0] - r[:, 0:1]) ** 2 + (plan_xy[None, :, 1] - r[:, 1:2]) ** 2
        inside = (d2 <= radius_m * radius_m) & (cols[None, :] >= starts[s : s + _CHUNK, None])
        any_inside = inside.any(axis=1)
        f = np.argmax(inside, axis=1)
        beyond = ~inside & (cols[None, :] >= f[:, None])
        has_beyond = beyond.any(axis=1)
        lst = np.where(has_beyond, np.argmax(beyond, axis=1), m - 1)
        first[s : s + _CHUNK] = np.where(any_inside, f, 0)
        last[s : s + _CHUNK] = np.where(any_inside, lst, -1)
    return first, last


def local_goals(
    plan_xy: np.ndarray,
    first: np.ndarray,
    last: np.ndarray,
    poses: np.ndarray,
    lookahead_m: float,
) -> np.ndarray:
    """Per step, the point `lookahead_m` along the window plan[first:last+1] from its point
    nearest the robot, in the robot frame (x forward, y left); the window's end when it is
    shorter; (0, 0) for an empty window. `poses` are N×3 (x, y, yaw) in the plan's frame."""
    n, m = len(poses), len(plan_xy)
    goals = np.zeros((n, 2))
    if m == 0:
        return goals
    seg = np.hypot(*np.diff(plan_xy, axis=0).T) if m > 1 else np.zeros(0)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    cols = np.arange(m)
    for s in range(0, n, _CHUNK):
        p = poses[s : s + _CHUNK]
        f, lst = first[s : s + _CHUNK], last[s : s + _CHUNK]
        d2 = (plan_xy[None, :, 0] - p[:, 0:1]) ** 2 + (plan_xy[None, :, 1] - p[:, 1:2]) ** 2
        in_window = (cols[None, :] >= f[:, None]) & (cols[None, :] <= lst[:, None])
        nearest = np.argmin(np.where(in_window, d2, np.inf), axis=1)
        target = cum[nearest] + lookahead_m
        k = np.clip(np.searchsorted(cum, target, side="right") - 1, 0, m - 1)
        safe_last = np.clip(lst, 0, m - 1)
        past_end = cum[safe_last] <= target
        k1 = np.minimum(k + 1, m - 1)
        span = cum[k1] - cum[k]
        a = np.where(span > 0, (target - cum[k]) / np.where(span > 0, span, 1.0), 0.0)
        point = plan_xy[k] + a[:, None] * (plan_xy[k1] - plan_xy[k])
        point = np.where(past_end[:, None], plan_xy[safe_last], point)
        dx, dy = point[:, 0] - p[:, 0], point[:, 1] - p[:, 1]
        c, sn = np.cos(p[:, 2]), np.sin(p[:, 2])
        g = np.stack([c * dx + sn * dy, -sn * dx + c * dy], axis=1)
        g[lst < f] = 0.0
        goals[s : s + _CHUNK] = g
    return goals


class PlanTracker:
    """The global plan as TrajectoryPlannerROS receives it, step after step: the part the robot
    has driven past is pruned for good (the first point within 1 m at or after the previous
    step's start), then transformGlobalPlan's window (up to the first point beyond R, half the
    local costmap's larger side) — what `vagn ingest` stores per step. A new plan (a different
    array) starts again from its beginning."""

    def __init__(self, clip_radius_m: float) -> None:
        self.clip_radius_m = float(clip_radius_m)
        self.reset()

    def reset(self) -> None:
        self._plan: np.ndarray | None = None
        self._start = 0
        self._window = (0, -1)

    def update(self, plan: np.ndarray, x: float, y: float) -> np.ndarray:
        """This step's clipped plan (K×3, empty when no plan point is within R)."""
        plan = np.asarray(plan, dtype=np.float64).reshape(-1, 3)
        if self._plan is None or (plan is not self._plan and not same_plan(plan, self._plan)):
            self._plan, self._start = plan, 0
        xy = np.array([[x, y]])
        self._start = int(pruned_starts(plan[:, :2], xy, self._start)[0])
        first, last = clip_windows(plan[:, :2], xy, self.clip_radius_m,
                                   np.array([self._start]))
        self._window = (int(first[0]), int(last[0]))
        return plan[self._window[0] : self._window[1] + 1]

    def local_goal(self, pose: np.ndarray, lookahead_m: float) -> np.ndarray:
        """The point `lookahead_m` along the current window from its point nearest the robot,
        in the robot frame (x forward, y left), as `vagn ingest`'s local_goal (call `update`
        first)."""
        if self._plan is None:
            return np.zeros(2)
        first, last = self._window
        return local_goals(self._plan[:, :2], np.array([first]), np.array([last]),
                           np.asarray(pose, dtype=np.float64).reshape(1, 3), lookahead_m)[0]


def same_plan(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two plans are the same poses (a republished plan, not a new one)."""
    return a.shape == b.shape and bool(np.array_equal(a, b))
