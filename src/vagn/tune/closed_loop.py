"""The closed-loop objective: how far move_base, driven with a candidate set θ_k in the world
rebuilt from the demo (`vagn.sim.rebuilt`), behaves from the demonstration on context k.

Eq. 1 scores the planner on the demonstrator's own states, one step at a time; this objective
lets the planner's choices act on where the robot goes next. For context k:

**Starts.** Each of k's segments (a run of consecutive steps labelled k) gets a start at its
first step and then every `start_every_s`, as long as `min_start_s` of the segment lies ahead.
A start's *stretch* is the demonstration from it to the earlier of the segment's end and
`horizon_s` later; a closest approach to an obstacle (a local minimum, over ±`past_obstacle_s`,
of the demonstrator's clearance below `obstacle_clearance_m`) inside the stretch, or within
`past_obstacle_s` after it, extends it to `past_obstacle_s` past that approach — so that no
rollout ends while passing a bin. Of a context's starts, in time order, the 2nd, 5th, … (every
`holdout_every`-th from the second) are *held out*: the search never sees them, the final set
is selected on them.

**A rollout.** The world's scans are exact within 0.5 m beyond the local costmap's
obstacle and raytrace ranges; a farther return takes its cell's middle: 8× cheaper, and the
same costmap (such a return is neither marked nor clears farther than raytrace_range) but for
a beam that would have grazed a far cell's corner and found nothing behind it. The robot is reset to the start's demonstrated pose and measured velocity with
the demo's recorded plan from that step on (`RebuiltWorld.reset`), and move_base's loop (the
evaluation's `PlannerController`: local costmap from the cast scans, the plan, the compiled
planner with its flags, replanning, recoveries) drives it with θ_k at `controller_frequency`
until it crosses the stretch's *finish line* (the line through the stretch's last pose,
across the demonstrator's heading there, within 2 m of it), collides, move_base aborts, or
`time_factor` × the demonstrator's time on the stretch + `time_slack_s` passes, or it
stalls (`stall_timeout_s` within 5 cm: e.g. a start the demonstrator passed a bin closer
than the planner's padded footprint allows, where the planner finds no valid trajectory). The scan noise
(`scan_noise_std_m`) is drawn from the start's own seed: every candidate sees the same starts
and the same noise. With `perturbations` > 1 a start is also driven from states moved by up to
±`perturb_xy_m` and ±`perturb_yaw_rad` (drawn from its seed, the same for every candidate),
its rollouts sharing its weight.

**A rollout's loss** (D: the stretch's poses, R: the rollout's, both at the control rate; the
progress of a sample is its arc length along D's polyline, `vagn.eval.metrics.path_progress_m`):

    L_r = w_path · ½ (mean_{r∈R} min_{d∈D} |r − d| + mean_{d∈D} min_{r∈R} |d − r|)      [m]
        + w_speed · mean_{r∈R} sqrt(H_v (v_r − v_D(s_r))² + H_ω (ω_r − ω_D(s_r))²)
        + w_clearance · mean_{r∈R} |min(c_r, cap) − min(c_D(s_r), cap)|                   [m]
        + w_unknown · (ticks with the footprint on unknown cells) / (ticks driven)
        + w_not_arrived · (1 − max_r s_r / length(D))

v, ω are measured velocities; v_D(s), ω_D(s), c_D(s) the demonstration's at progress s
(linear in arc length, `vagn.eval.metrics.demo_speed_at`); H_v, H_ω are Eq. 1's
`tune.weight_v`, `tune.weight_w`; c is the clearance: the distance from the robot's unpadded
footprint to the nearest of the world's returns (`WorldMap.points`, those of occupied cells),
capped at `clearance_cap_m` (`vagn.sim.occupancy.footprint_clearances`).

**A candidate's loss** over a set of starts: the mean of L_r weighted by each stretch's
number of steps in context k (so a context's segments weigh by their steps), plus
`w_collision` for every rollout that collided (unweighted, and larger than any other sum of
terms: a candidate that collides never beats one that does not).

Everything is deterministic for a given world, start and seed. `score_candidate` is the one
function that evaluates one candidate (an executor can run it anywhere).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.distance import cdist

from vagn.config import ClosedLoopTuneConfig, Config
from vagn.eval.closed_loop import FixedChoice, PlannerController
from vagn.eval.metrics import arc_length_m, demo_speed_at, path_progress_m
from vagn.planners.params import ParameterSpace
from vagn.sim import occupancy as oc
from vagn.sim.rebuilt import RebuiltWorld, Rollout, demo_poses, drive
from vagn.tune.objective import FreeVector

FINISH_HALF_WIDTH_M = 2.0  #: the finish line's reach on either side of the stretch's end
SET = "candidate"  #: the controller's name for the candidate set
EXACT_MARGIN_M = 0.5  #: the scans are exact this far beyond what the local costmap reads


# ------------------------------------------------------------------------------- the demo side
def closest_approaches(clearance_m: np.ndarray, window: int, below_m: float) -> np.ndarray:
    """The steps where the clearance is a local minimum over ±`window` steps and below
    `below_m` (the demonstrator passing an obstacle)."""
    c = np.asarray(clearance_m, dtype=np.float64)
    if len(c) == 0:
        return np.zeros(0, dtype=np.int64)
    padded = np.pad(c, window, mode="edge")
    view = np.lib.stride_tricks.sliding_window_view(padded, 2 * window + 1)
    return np.flatnonzero((c <= view.min(axis=1)) & (c < below_m))


@dataclass(frozen=True)
class Start:
    """One start of a context: a demonstrated state and the stretch it is scored on."""

    step: int  #: the demo step it starts at
    end_step: int  #: the stretch's last step (inclusive)
    segment: int  #: which of the context's segments (in time order)
    weight: float  #: the stretch's steps in the context
    held_out: bool
    seed: int  #: its scan-noise seed (the same for every candidate)


def context_segments(labels: np.ndarray, k: int) -> list[tuple[int, int]]:
    """The runs of consecutive steps labelled k, as (first, end) with end exclusive."""
    on = np.concatenate([[False], np.asarray(labels) == k, [False]])
    edges = np.flatnonzero(np.diff(on.astype(np.int8)))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])]


def context_starts(labels: np.ndarray, k: int, rate_hz: float, approaches: np.ndarray,
                   cfg: ClosedLoopTuneConfig, seed: int) -> list[Start]:
    """Context k's starts (see the module doc), in time order."""
    labels = np.asarray(labels)
    n = len(labels)
    every = max(1, round(cfg.start_every_s * rate_hz))
    need = max(1, round(cfg.min_start_s * rate_hz))
    horizon = max(1, round(cfg.horizon_s * rate_hz))
    past = round(cfg.past_obstacle_s * rate_hz)
    found: list[tuple[int, int, int, float]] = []
    for j, (a, b) in enumerate(context_segments(labels, k)):
        for s in range(a, b, every):
            if b - s < need:
                break
            end = min(b - 1, s + horizon)
            near = approaches[(approaches > s) & (approaches <= end + past)]
            if len(near):
                end = max(end, min(n - 1, int(near.max()) + past))
            weight = float(np.count_nonzero(labels[s:end + 1] == k))
            found.append((s, end, j, weight))
    starts = []
    for i, (s, end, j, weight) in enumerate(found):
        held = len(found) > 1 and i % cfg.holdout_every == 1
        noise = int(np.random.SeedSequence([seed, k, s]).generate_state(1)[0])
        starts.append(Start(s, end, j, weight, held, noise))
    return starts


# ------------------------------------------------------------------------------- the scores
@dataclass(frozen=True)
class RolloutScore:
    """One rollout's terms (see the module doc) and its loss L_r (without the collision)."""

    start_step: int
    outcome: str
    steps: int
    path_m: float
    speed: float
    clearance_m: float
    unknown_share: float
    progress_share: float
    collided: bool
    loss: float


@dataclass(frozen=True)
class CandidateScore:
    loss: float  #: weighted mean of the rollouts' L_r + w_collision per collision
    collisions: int
    rollouts: tuple[RolloutScore, ...]

    def summary(self) -> dict[str, float]:
        """The loss and its terms' means (for the library's fit record)."""
        r = self.rollouts

        def mean(name: str) -> float:
            return float(np.mean([getattr(x, name) for x in r])) if r else math.nan

        return {"loss": round(self.loss, 6), "collisions": self.collisions,
                "rollouts": len(r), "path_m": round(mean("path_m"), 4),
                "speed": round(mean("speed"), 4), "clearance_m": round(mean("clearance_m"), 4),
                "unknown_share": round(mean("unknown_share"), 4),
                "progress_share": round(mean("progress_share"), 4)}


class ClosedLoopProblem:
    """What every candidate of a context is driven in and scored against: the rebuilt world,
    the demo's states and clearances, the planner's space, and the weights."""

    def __init__(self, world: RebuiltWorld, config: Config, space: ParameterSpace,
                 fixed: Mapping[str, Any]) -> None:
        self.world, self.config, self.space = world, config, space
        # the local costmap marks returns within obstacle_range and clears up to
        # raytrace_range: a farther return's exact range changes nothing it holds
        lc = config.local_costmap
        world.exact_within_m = max(lc.obstacle_range_m, lc.raytrace_range_m) + EXACT_MARGIN_M
        world.scan_noise_std_m = config.tune.closed_loop.scan_noise_std_m
        self.fixed = dict(fixed)
        self.cfg = config.tune.closed_loop
        demo = world.demo
        self.poses = demo_poses(demo)
        self.velocity = np.asarray(demo.velocity, dtype=np.float64)[:, [0, 2]]
        self.stamp_s = (np.asarray(demo.stamp_ns, dtype=np.int64)
                        - int(demo.stamp_ns[0])) / 1e9
        self.rate_hz = (1.0 / float(np.median(np.diff(self.stamp_s)))
                        if len(self.stamp_s) > 1 else config.move_base.controller_frequency)
        self.footprint = np.asarray(config.robot.footprint, dtype=np.float64)
        self.clearance = self.clearances_m(self.poses)
        window = max(1, round(self.cfg.past_obstacle_s * self.rate_hz))
        self.approaches = closest_approaches(self.clearance, window,
                                             self.cfg.obstacle_clearance_m)

    def clearances_m(self, poses: np.ndarray) -> np.ndarray:
        """The unpadded footprint's distance to the world's returns at each pose, capped."""
        w = self.world
        return oc.footprint_clearances(poses, self.footprint, w.occupancy, w.cells, w.frame,
                                       self.cfg.clearance_cap_m)

    def starts(self, labels: np.ndarray, k: int, seed: int) -> list[Start]:
        return context_starts(labels, k, self.rate_hz, self.approaches, self.cfg, seed)

    def controller(self, values: Mapping[str, Any]) -> PlannerController:
        return PlannerController(self.config, {SET: dict(values)}, FixedChoice(SET),
                                 planner=self.space.planner, fixed=self.fixed,
                                 needs_images=False, name=SET)

    def start_poses(self, start: Start) -> list[tuple[float, float, float] | None]:
        """The states a start is driven from: the demonstrated one (None), then
        `perturbations` − 1 moved by uniform draws from the start's own seed."""
        cfg = self.cfg
        rng = np.random.default_rng(np.random.SeedSequence([start.seed, 1]))
        x, y, yaw = (float(v) for v in self.poses[start.step])
        out: list[tuple[float, float, float] | None] = [None]
        for _ in range(cfg.perturbations - 1):
            dx, dy = rng.uniform(-cfg.perturb_xy_m, cfg.perturb_xy_m, 2)
            dyaw = rng.uniform(-cfg.perturb_yaw_rad, cfg.perturb_yaw_rad)
            out.append((x + float(dx), y + float(dy), yaw + float(dyaw)))
        return out

    def rollout(self, controller: PlannerController, start: Start,
                pose: tuple[float, float, float] | None = None) -> Rollout:
        stretch = self.poses[start.step:start.end_step + 1, :2]
        end = stretch[-1]
        back = stretch[max(0, len(stretch) - 6)]
        heading = end - back
        if float(np.hypot(*heading)) < 1e-6:
            yaw = float(self.poses[start.end_step, 2])
            heading = np.array([math.cos(yaw), math.sin(yaw)])
        heading = heading / float(np.hypot(*heading))

        def finished(obs: Any) -> bool:
            d = np.array([obs.state.x_m, obs.state.y_m]) - end
            return bool(d @ heading >= 0.0 and np.hypot(*d) <= FINISH_HALF_WIDTH_M)

        limit = (self.cfg.time_factor * (self.stamp_s[start.end_step] - self.stamp_s[start.step])
                 + self.cfg.time_slack_s)
        return drive(self.world, controller, start.seed, step=start.step, time_limit_s=limit,
                     stall_timeout_s=self.cfg.stall_timeout_s, until=finished, pose=pose)

    def score(self, rollout: Rollout, start: Start) -> RolloutScore:
        """L_r of one rollout (see the module doc)."""
        w = self.cfg.weights
        tc = self.config.tune
        d_xy = self.poses[start.step:start.end_step + 1, :2]
        r_xy = rollout.poses[:, :2]
        dist = cdist(r_xy, d_xy)
        path_m = 0.5 * (float(dist.min(axis=1).mean()) + float(dist.min(axis=0).mean()))
        progress = path_progress_m(d_xy, r_xy)
        length = float(arc_length_m(d_xy)[-1]) if len(d_xy) > 1 else 0.0
        dv = rollout.velocities[:, 0] - demo_speed_at(
            d_xy, self.velocity[start.step:start.end_step + 1, 0], progress)
        dw = rollout.velocities[:, 1] - demo_speed_at(
            d_xy, self.velocity[start.step:start.end_step + 1, 1], progress)
        speed = float(np.sqrt(tc.weight_v * dv * dv + tc.weight_w * dw * dw).mean())
        c_r = self.clearances_m(rollout.poses)
        c_d = demo_speed_at(d_xy, self.clearance[start.step:start.end_step + 1], progress)
        clearance = float(np.abs(c_r - c_d).mean())
        ticks = max(1, (len(rollout.times_s) - 1) * self.world.ticks_per_step)
        unknown = min(1.0, rollout.unknown_ticks / ticks)
        reached = 1.0 if length < 1e-6 else min(1.0, max(0.0, float(progress.max()) / length))
        if rollout.outcome in ("until", "goal"):  # crossed the finish line, or the goal
            reached = 1.0
        loss = (w.path * path_m + w.speed * speed + w.clearance * clearance
                + w.unknown * unknown + w.not_arrived * (1.0 - reached))
        return RolloutScore(start.step, rollout.outcome, len(rollout.times_s), path_m, speed,
                            clearance, unknown, reached, rollout.outcome == "collision", loss)


def score_candidate(problem: ClosedLoopProblem, values: Mapping[str, Any],
                    starts: Sequence[Start]) -> CandidateScore:
    """One candidate set (all of the space's parameters, ROS names) driven from every start
    and scored (see the module doc). The one function an executor runs per candidate."""
    controller = problem.controller(values)
    scores: list[RolloutScore] = []
    weights_list: list[float] = []
    for s in starts:
        poses = problem.start_poses(s)
        for pose in poses:  # a perturbed start's rollouts share its weight
            rollout = (problem.rollout(controller, s) if pose is None
                       else problem.rollout(controller, s, pose))
            scores.append(problem.score(rollout, s))
            weights_list.append(s.weight / len(poses))
    weights = np.array(weights_list, dtype=np.float64)
    losses = np.array([r.loss for r in scores], dtype=np.float64)
    base = float((weights * losses).sum() / weights.sum()) if weights.sum() > 0 else (
        float(losses.mean()) if len(losses) else 0.0)
    collisions = sum(r.collided for r in scores)
    return CandidateScore(base + problem.cfg.weights.collision * collisions, collisions,
                          tuple(scores))


@dataclass
class ClosedLoopObjective(FreeVector):
    """The closed-loop loss of context k for CMA-ES: a vector of the free parameters → the
    candidate's loss over the training starts (`losses`), or any starts (`score`)."""

    problem: ClosedLoopProblem
    space: ParameterSpace
    free: tuple[str, ...]
    starts: tuple[Start, ...]  #: all of the context's starts (training and held out)
    origin: Mapping[str, float | int]  #: the set the refinement starts from (Eq. 1's)

    @property
    def training(self) -> tuple[Start, ...]:
        return tuple(s for s in self.starts if not s.held_out)

    @property
    def held_out(self) -> tuple[Start, ...]:
        return tuple(s for s in self.starts if s.held_out)

    @property
    def start(self) -> np.ndarray:
        return self.vector(self.origin)

    def base_values(self) -> dict[str, float]:
        return {n: float(self.origin[n]) for n in self.space.names}

    def score(self, x: np.ndarray, starts: Sequence[Start]) -> CandidateScore:
        return score_candidate(self.problem, self.values(x), starts)

    def scores(self, population: np.ndarray) -> list[CandidateScore]:
        """Each candidate's score over the training starts (in turn: `score_candidate` is
        where another executor would fan them out)."""
        population = np.atleast_2d(np.asarray(population, dtype=np.float64))
        return [self.score(x, self.training) for x in population]

    def losses(self, population: np.ndarray) -> np.ndarray:
        return np.array([s.loss for s in self.scores(population)])
