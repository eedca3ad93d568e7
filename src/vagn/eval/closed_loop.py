"""Closed-loop trials: a method drives the simulated robot from the start to the goal.

A *controller* turns what the robot senses into a velocity command, once per planning step
(one scan, `sim.scan_rate_hz`); `run_trial` steps the simulator with it until the robot is at
the goal, has collided, or the time limit has passed, and records a `Trial`. The demonstration
the metrics compare against is recorded in the same shape (`demonstration_trial` runs the
simulator's demonstrator; `trial_from_demo` reads an ingested demo).

The controller protocol (`Controller`)::

    reset(trial_seed)                            # a fresh episode
    command(observation, sim_time_s, plan)       # -> (v_mps, w_radps)
    active_set: str | None                       # optional: logged per step
    needs_images: bool                           # optional (default True): camera rendered?
    name: str                                    # optional: the method's label

`plan` is the global plan move_base holds now (M×3 x, y, yaw, map frame; `Simulator.plan`).
Two optional members: `attach(simulator)`, called by `run_trial` before `reset`, gives the
controller the course's static map (for move_base's own replanning), and `aborted: bool`, read
after every command, ends the trial early (move_base gave up on the goal).

`PlannerController` is the geometric planner of every VAGN method: at every scan it updates
move_base's local costmap from the scan (the rolling obstacle layer of
`vagn.planners.local_costmap`, compiled here: `FastObstacleLayer`, the same cells and
distances), cuts the plan as TrajectoryPlannerROS would get it (`PlanTracker`: the pruned
start carried from step to step and transformGlobalPlan's window, as `vagn ingest` does), and
asks the planner for the command with the active parameter set. The active set is chosen by a
`choose(observation, sim_time_s) -> set name | None` callable, optionally at a fixed rate (the
context predictor's 5 Hz); None means the default set. TrajectoryPlanner commands come from the
compiled replay kernel (`vagn.planners.fast_replay`), which equals the Python model command for
command; dwa_local_planner (and parameter features the kernel does not handle) use the Python
models, which are exact but slow.

Convenience constructors: `dwa_controller` (the configured default set, fixed: the paper's DWA
row), `fixed_controller` (one set throughout: single-θ), `oracle_controller` (the library
switched by the ground-truth context). Everything here is picklable (no lambdas), so trials
can be farmed out to worker processes (use the "spawn" start method: numba's threads do not
survive fork).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numba
import numpy as np

from vagn.atomic import write_with
from vagn.config import Config
from vagn.errors import VagnError
from vagn.ingest.plan import clip_windows, local_goals, pruned_starts
from vagn.planners.costmap import Grid, footprint_radii, padded_footprint
from vagn.planners.local_costmap import RollingObstacleLayer
from vagn.planners.params import ParameterSpace, space_for
from vagn.planners.replay import ReplayStep, plan_step
from vagn.sim.course import Course
from vagn.sim.global_planner import plan_global_path
from vagn.sim.world import Observation, Simulator

OUTCOMES = ("goal", "collision", "timeout")
DEFAULT_SET = "default"  #: the name of the default parameter set in a PlannerController
DEMONSTRATOR = "demonstrator"  #: the active set logged for the demonstration's steps
TRIAL_FORMAT_VERSION = 1

#: choose(observation, sim_time_s) -> the name of the parameter set to use, or None (default)
Chooser = Callable[[Observation, float], "str | None"]


@runtime_checkable
class Controller(Protocol):
    """What `run_trial` drives the robot with (see the module docstring)."""

    def reset(self, trial_seed: int) -> None: ...

    def command(
        self, observation: Observation, sim_time_s: float, plan: np.ndarray
    ) -> tuple[float, float]: ...


# ---------------------------------------------------------------------------------- the record
@dataclass(frozen=True, eq=False)
class Trial:
    """One run from the start, step by step (map frame).

    Row i is the planning step at `times_s[i]`: the pose and measured velocity the robot had
    then, the command it was given for the step, the ground-truth context at its pose and the
    parameter set that was active. The last row is the state the trial ended in (at the goal,
    in collision, or at the time limit); its command is (0, 0): move_base stops the robot.
    """

    method: str
    seed: int
    outcome: str  #: "goal" | "collision" | "timeout"
    context_names: tuple[str, ...]  #: the course's, in class-index order
    times_s: np.ndarray  #: N, seconds since the trial's first step
    poses: np.ndarray  #: N×3 x, y, yaw (m, m, rad)
    velocities: np.ndarray  #: N×2 measured (v, ω)
    commands: np.ndarray  #: N×2 commanded (v, ω)
    contexts: np.ndarray  #: N ground-truth context indices at the pose
    active_sets: tuple[str, ...]  #: N names of the active parameter set ("" when none)
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def num_steps(self) -> int:
        return len(self.times_s)

    @property
    def success(self) -> bool:
        """Reached the goal without a collision."""
        return self.outcome == "goal"

    @property
    def duration_s(self) -> float:
        return float(self.times_s[-1] - self.times_s[0]) if self.num_steps else 0.0

    @property
    def speeds_mps(self) -> np.ndarray:
        """The measured linear speed |v| at every step."""
        return np.abs(self.velocities[:, 0])

    @property
    def path_length_m(self) -> float:
        return float(np.hypot(*np.diff(self.poses[:, :2], axis=0).T).sum())

    def context_labels(self) -> list[str]:
        return [self.context_names[int(k)] for k in self.contexts]

    # -- files: one .npz (arrays) with the rest as JSON inside it ------------------------------
    def save(self, path: str | Path) -> Path:
        """Write the trial to `path` (.npz), atomically."""
        path = Path(path)
        header = {
            "format_version": TRIAL_FORMAT_VERSION, "method": self.method, "seed": self.seed,
            "outcome": self.outcome, "context_names": list(self.context_names),
            "meta": self.meta,
        }

        def write(tmp: Path) -> None:
            with open(tmp, "wb") as f:
                np.savez(
                    f, header=np.asarray(json.dumps(header)), times_s=self.times_s,
                    poses=self.poses, velocities=self.velocities, commands=self.commands,
                    contexts=self.contexts, active_sets=np.asarray(self.active_sets, dtype=str),
                )

        return write_with(path, write)

    @classmethod
    def load(cls, path: str | Path) -> Trial:
        path = Path(path)
        if not path.is_file():
            raise VagnError(f"trial not found: {path}")
        try:
            with np.load(path, allow_pickle=False) as z:
                header = json.loads(str(z["header"]))
                arrays = {k: np.asarray(z[k]) for k in z.files if k != "header"}
        except (OSError, ValueError, KeyError) as err:
            raise VagnError(f"{path}: not a trial file ({err})") from None
        if header.get("format_version") != TRIAL_FORMAT_VERSION:
            raise VagnError(f"{path}: trial format_version {header.get('format_version')!r} "
                            f"is not supported (this vagn reads {TRIAL_FORMAT_VERSION})")
        return cls(
            method=str(header["method"]), seed=int(header["seed"]),
            outcome=str(header["outcome"]), context_names=tuple(header["context_names"]),
            times_s=arrays["times_s"], poses=arrays["poses"], velocities=arrays["velocities"],
            commands=arrays["commands"], contexts=arrays["contexts"].astype(np.int64),
            active_sets=tuple(str(s) for s in arrays["active_sets"]),
            meta=dict(header.get("meta") or {}),
        )


# ---------------------------------------------------------------------------------- trials
class _SimulatorCache:
    """One simulator per (course, config, render), reused across trials (reset re-seeds all of
    its state); a process-local cache, so worker processes build their own."""

    def __init__(self) -> None:
        self._entries: list[tuple[Course, Config, bool, Simulator]] = []

    def get(self, course: Course, config: Config, render: bool) -> Simulator:
        for c, cfg, r, sim in self._entries:
            if c is course and cfg is config and r == render:
                return sim
        sim = Simulator(course, config, render=render)
        self._entries = [*self._entries[-3:], (course, config, render, sim)]
        return sim


_SIMULATORS = _SimulatorCache()


def run_trial(
    course: Course,
    config: Config,
    controller: Controller,
    seed: int,
    time_limit_s: float = 120.0,
    start_jitter_m: float = 0.0,
    *,
    start_jitter_rad: float = 0.0,
    method: str | None = None,
    render: bool | None = None,
    stall_timeout_s: float | None = None,
    stall_distance_m: float = 0.05,
) -> Trial:
    """Drive the robot with `controller` from the (jittered) start until it reaches the goal
    (`sim.goal_tolerance_m`), collides (any footprint overlap, checked at the physics rate; a
    collision on the step that reaches the goal counts as a collision), or `time_limit_s` of
    simulated time has passed.

    With `stall_timeout_s`, a robot whose centre has stayed within `stall_distance_m` of one
    spot for that long is given up on (move_base's oscillation timeout): the trial ends early
    as a "timeout", with `meta["stalled"]` true, which saves the simulation of the rest. A
    controller that reports `aborted` (move_base gave up: `MoveBaseConfig`) ends the trial the
    same way, with `meta["aborted"]` true; a controller's `counts` (replans, failed cycles,
    escapes) go to the meta as well.

    `seed` draws the sensor noise, the lighting and the start jitter (uniform within
    ±start_jitter_m in x and y, ±start_jitter_rad in yaw) and is handed to
    `controller.reset`. The camera is rendered unless `render` is False or the controller says
    it `needs_images = False`."""
    if time_limit_s <= 0:
        raise VagnError(f"time_limit_s must be positive, got {time_limit_s}")
    if stall_timeout_s is not None and stall_timeout_s <= 0:
        raise VagnError(f"stall_timeout_s must be positive, got {stall_timeout_s}")
    if render is None:
        render = bool(getattr(controller, "needs_images", True))
    sim = _SIMULATORS.get(course, config, render)
    obs = sim.reset(seed, start_jitter_m=start_jitter_m, start_jitter_rad=start_jitter_rad)
    attach = getattr(controller, "attach", None)
    if callable(attach):
        attach(sim)
    controller.reset(seed)
    max_steps = max(1, math.ceil(time_limit_s / sim.step_dt_s - 1e-9))
    rows: list[tuple[Observation, tuple[float, float], str]] = []
    outcome = "timeout"
    stalled = aborted = False
    t0 = obs.stamp_ns
    anchor, anchor_t = (obs.state.x_m, obs.state.y_m), 0.0
    for _ in range(max_steps):
        t = (obs.stamp_ns - t0) / 1e9
        if stall_timeout_s is not None:
            if math.hypot(obs.state.x_m - anchor[0], obs.state.y_m - anchor[1]) > stall_distance_m:
                anchor, anchor_t = (obs.state.x_m, obs.state.y_m), t
            elif t - anchor_t >= stall_timeout_s:
                stalled = True
                break
        v, w = controller.command(obs, t, sim.plan)
        v, w = float(v), float(w)
        if getattr(controller, "aborted", False):  # move_base aborted the goal: it stops
            aborted = True
            break
        rows.append((obs, (v, w), _active_name(controller)))
        result = sim.step(v, w)
        obs = result.observation
        if result.collided:
            outcome = "collision"
            break
        if result.reached_goal:
            outcome = "goal"
            break
    rows.append((obs, (0.0, 0.0), _active_name(controller)))
    label = method if method is not None else str(
        getattr(controller, "name", type(controller).__name__)
    )
    return _record(
        rows, course, label, seed, outcome, t0,
        meta={"time_limit_s": float(time_limit_s), "start_jitter_m": float(start_jitter_m),
              "start_jitter_rad": float(start_jitter_rad), "stalled": stalled,
              "aborted": aborted, **_controller_counts(controller)},
    )


def run_trials(
    course: Course,
    config: Config,
    controller: Controller,
    seeds: Sequence[int],
    time_limit_s: float = 120.0,
    start_jitter_m: float = 0.0,
    **kw: Any,
) -> list[Trial]:
    """`run_trial` for every seed, in order (one process)."""
    return [run_trial(course, config, controller, s, time_limit_s, start_jitter_m, **kw)
            for s in seeds]


def _controller_counts(controller: object) -> dict[str, Any]:
    counts = getattr(controller, "counts", None)
    return {} if not isinstance(counts, Mapping) else {k: int(v) for k, v in counts.items()}


def _active_name(controller: object) -> str:
    name = getattr(controller, "active_set", None)
    return "" if name is None else str(name)


def _record(
    rows: Sequence[tuple[Observation, tuple[float, float], str]],
    course: Course,
    method: str,
    seed: int,
    outcome: str,
    t0_ns: int,
    meta: dict[str, Any] | None = None,
) -> Trial:
    obs = [o for o, _, _ in rows]
    return Trial(
        method=method,
        seed=int(seed),
        outcome=outcome,
        context_names=tuple(course.context_names),
        times_s=np.asarray([(o.stamp_ns - t0_ns) / 1e9 for o in obs], dtype=np.float64),
        poses=np.asarray([o.pose for o in obs], dtype=np.float64).reshape(-1, 3),
        velocities=np.asarray([(o.state.v_mps, o.state.w_radps) for o in obs],
                              dtype=np.float64).reshape(-1, 2),
        commands=np.asarray([c for _, c, _ in rows], dtype=np.float64).reshape(-1, 2),
        contexts=np.asarray([o.context for o in obs], dtype=np.int64),
        active_sets=tuple(a for _, _, a in rows),
        meta=dict(meta or {}),
    )


def demonstration_trial(course: Course, config: Config, seed: int = 0) -> Trial:
    """The simulator's demonstrator run for `seed` (`vagn simulate --seed` records the same
    run), in the shape of a `Trial` (method "demonstration", outcome "goal"). Its last row is
    the demonstrator at rest at the goal, its commands the human's."""
    from vagn.sim.simulate import demonstrate

    sim = _SIMULATORS.get(course, config, False)
    rows: list[tuple[Observation, tuple[float, float], str]] = []

    def on_step(o: Observation, command: tuple[float, float], _: object) -> None:
        rows.append((o, (float(command[0]), float(command[1])), DEMONSTRATOR))

    demonstrate(sim, seed, on_step)
    return _record(rows, course, "demonstration", seed, "goal", rows[0][0].stamp_ns)


def trial_from_demo(
    demo: Any,
    course: Course,
    map_from_odom: tuple[float, float, float] | None = None,
) -> Trial:
    """An ingested demo (`vagn.ingest.Demo`: pose, velocity, command, stamps) as a `Trial`.

    Demo poses are in the odometry frame; `map_from_odom` (x, y, yaw of the odometry frame in
    the map) places them on the course; by default the course's start, where `vagn simulate`
    puts the odometry frame. Contexts are the course's ground truth at the placed poses."""
    ox, oy, oyaw = course.start if map_from_odom is None else map_from_odom
    pose = np.asarray(demo.pose, dtype=np.float64)
    c, s = math.cos(oyaw), math.sin(oyaw)
    poses = np.column_stack([
        ox + c * pose[:, 0] - s * pose[:, 1],
        oy + s * pose[:, 0] + c * pose[:, 1],
        np.arctan2(np.sin(pose[:, 2] + oyaw), np.cos(pose[:, 2] + oyaw)),
    ])
    vel = np.asarray(demo.velocity, dtype=np.float64)
    stamps = np.asarray(demo.stamp_ns, dtype=np.int64)
    return Trial(
        method="demonstration",
        seed=-1,
        outcome="goal",
        context_names=tuple(course.context_names),
        times_s=(stamps - stamps[0]) / 1e9,
        poses=poses,
        velocities=np.column_stack([vel[:, 0], vel[:, 2]]),
        commands=np.asarray(demo.command, dtype=np.float64).reshape(-1, 2),
        contexts=course.context_at(poses[:, :2]).astype(np.int64),
        active_sets=(DEMONSTRATOR,) * len(stamps),
        meta={"source": str(getattr(demo, "path", ""))},
    )


def default_time_limit_s(demonstration: Trial, factor: float = 3.0, minimum_s: float = 30.0) -> float:
    """A time limit for trials: `factor` times the demonstration's duration, at least
    `minimum_s`."""
    return max(minimum_s, factor * demonstration.duration_s)


# ---------------------------------------------------------------------------------- the plan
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
        if self._plan is None or (plan is not self._plan and not _same(plan, self._plan)):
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


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and bool(np.array_equal(a, b))


# ---------------------------------------------------------------------------------- costmap
class FastObstacleLayer(RollingObstacleLayer):
    """`RollingObstacleLayer` with its per-ray clearing and its distance transform compiled:
    the same lethal cells and the same float32 distances (tests compare the two), in well
    under a millisecond instead of tens."""

    def _clear_rays(self, grid: Grid, sensor: tuple[float, float, float],
                    pts: np.ndarray) -> None:
        start = grid.world_to_map(sensor[0], sensor[1])
        if start is None or len(pts) == 0:
            return
        _clear_rays(
            self.cells, grid.origin_x, grid.origin_y, grid.resolution, grid.size_x,
            grid.size_y, float(sensor[0]), float(sensor[1]), start[0], start[1],
            np.ascontiguousarray(pts[:, :2], dtype=np.float64), self.raytrace_cells,
        )

    def _distance(self, lethal: np.ndarray) -> np.ndarray:
        return np.sqrt(_squared_edt(lethal)).astype(np.float32)


@numba.njit(cache=True, nogil=True)
def _clear_rays(
    cells: np.ndarray, origin_x: float, origin_y: float, res: float, size_x: int, size_y: int,
    ox: float, oy: float, x0: int, y0: int, pts: np.ndarray, max_cells: int,
) -> None:  # pragma: no cover (compiled)
    """RollingObstacleLayer._clear_rays, operation for operation: each ray clipped to the
    window, then cleared along its Bresenham cells for at most `max_cells` major-axis steps."""
    end_x = origin_x + size_x * res
    end_y = origin_y + size_y * res
    for k in range(pts.shape[0]):
        wx = pts[k, 0]
        wy = pts[k, 1]
        a = wx - ox
        b = wy - oy
        if wx < origin_x:
            t = (origin_x - ox) / a
            wx = origin_x
            wy = oy + b * t
        if wy < origin_y:
            t = (origin_y - oy) / b
            wx = ox + a * t
            wy = origin_y
        if wx > end_x:
            t = (end_x - ox) / a
            wx = end_x - 0.001
            wy = oy + b * t
        if wy > end_y:
            t = (end_y - oy) / b
            wx = ox + a * t
            wy = end_y - 0.001
        if wx < origin_x or wy < origin_y:
            continue
        x1 = int((wx - origin_x) / res)
        y1 = int((wy - origin_y) / res)
        if x1 >= size_x or y1 >= size_y:
            continue
        dx = x1 - x0
        dy = y1 - y0
        dist = math.sqrt(float(dx * dx + dy * dy))  # = math.hypot for integers
        scale = 1.0 if dist == 0.0 else min(1.0, max_cells / dist)
        adx = abs(dx)
        ady = abs(dy)
        major = adx if adx >= ady else ady
        steps = int(scale * major)
        if steps > major:
            steps = major
        # the Bresenham walk of costmap.bresenham, its first steps + 1 cells
        inc = 1 if x1 >= x0 else -1
        jnc = 1 if y1 >= y0 else -1
        if adx >= ady:
            xinc1, yinc1, xinc2, yinc2 = 0, jnc, inc, 0
            den, num, numadd = adx, adx // 2, ady
        else:
            xinc1, yinc1, xinc2, yinc2 = inc, 0, 0, jnc
            den, num, numadd = ady, ady // 2, adx
        x = x0
        y = y0
        for _ in range(steps + 1):
            cells[y, x] = False
            num += numadd
            if num >= den:
                num -= den
                x += xinc1
                y += yinc1
            x += xinc2
            y += yinc2


@numba.njit(cache=True, nogil=True)
def _squared_edt(lethal: np.ndarray) -> np.ndarray:  # pragma: no cover (compiled)
    """The exact squared Euclidean distance (cells², float64) from every cell's centre to the
    nearest True cell's (Felzenszwalb–Huttenlocher); its square root is scipy's
    distance_transform_edt(~lethal). At least one cell must be True."""
    ny, nx = lethal.shape
    big = np.inf
    g = np.empty((ny, nx))
    for x in range(nx):  # along each column: the distance to the nearest True cell
        last = -1
        for y in range(ny):
            if lethal[y, x]:
                last = y
            g[y, x] = big if last < 0 else float(y - last)
        last = -1
        for y in range(ny - 1, -1, -1):
            if lethal[y, x]:
                last = y
            if last >= 0:
                d = float(last - y)
                if d < g[y, x]:
                    g[y, x] = d
    out = np.empty((ny, nx))
    v = np.empty(nx, dtype=np.int64)
    z = np.empty(nx + 1)
    for y in range(ny):  # along each row: the lower envelope of the parabolas (q − v)² + g_v²
        k = -1
        for q in range(nx):
            gq = g[y, q]
            if gq == big:
                continue
            fq = gq * gq
            while k >= 0:
                p = v[k]
                gp = g[y, p]
                s = ((fq + q * q) - (gp * gp + p * p)) / (2.0 * (q - p))
                if s <= z[k]:
                    k -= 1
                else:
                    break
            k += 1
            v[k] = q
            z[k] = -np.inf if k == 0 else s
            z[k + 1] = np.inf
        j = 0
        for q in range(nx):
            while z[j + 1] < q:
                j += 1
            p = v[j]
            gp = g[y, p]
            out[y, q] = float((q - p) * (q - p)) + gp * gp
    return out


# ---------------------------------------------------------------------------------- choosers
@dataclass(frozen=True)
class FixedChoice:
    """choose(): always the same set."""

    name: str | None

    def __call__(self, observation: Observation, sim_time_s: float) -> str | None:
        return self.name


@dataclass(frozen=True)
class GroundTruthChoice:
    """choose(): the set of the ground-truth context at the robot (VAGN-oracle); the default
    set for a context the library has no set for."""

    context_names: tuple[str, ...]
    known: frozenset[str]

    def __call__(self, observation: Observation, sim_time_s: float) -> str | None:
        name = self.context_names[observation.context]
        return name if name in self.known else None


# ---------------------------------------------------------------------------------- move_base
@dataclass(frozen=True)
class MoveBaseConfig:
    """What move_base does around the local planner (its own parameters, not the planner's).

    Defaults are the Jackal/BARN move_base_params.yaml ([BARN] `jackal_helper/configs/params/`):
    controller_patience 15 s, oscillation_timeout 0 (off), recovery_behavior_enabled false.
    On a failed cycle (the pruned plan is empty, or no valid trajectory) move_base publishes
    zero and, while less than `controller_patience_s` has passed since the last valid command,
    goes back to PLANNING: a new global plan from the robot's pose, handed to the local planner
    (setPlan) for the next cycle (`replan_on_failure`). Once the patience is spent it goes to
    CLEARING: with no recovery behaviours (BARN) it aborts the goal. So does an oscillation
    timeout (the robot not `oscillation_distance_m` from where it was that long ago) when
    `oscillation_timeout_s` > 0. move_base's default recovery behaviours (costmap resets, the
    in-place rotation) are not modelled: with `recovery_behaviors` true the patience or
    oscillation timeout replans and starts the patience anew instead of aborting (a modelling
    choice; never the robot's default here).
    """

    controller_patience_s: float = 15.0
    oscillation_timeout_s: float = 0.0  #: 0: off (BARN; move_base's default too)
    oscillation_distance_m: float = 0.5  #: move_base's default (BARN leaves it)
    replan_on_failure: bool = True
    recovery_behaviors: bool = False  #: BARN: recovery_behavior_enabled false


@dataclass
class PlannerFlags:
    """TrajectoryPlanner's state kept from one findBestPath to the next (docs/trajectory_planner.md §7): the
    in-place rotation flags, the pose they were set at, and the escape (backup) mode. ROS's
    strafe flags are left out: only a holonomic robot sets them, and the compiled kernel does
    not handle holonomic_robot."""

    stuck_left: bool = False
    stuck_right: bool = False
    rotating_left: bool = False
    rotating_right: bool = False
    escaping: bool = False
    prev_xy: tuple[float, float] = (0.0, 0.0)  #: the constructor's 0, 0
    escape_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def after_valid(self, pose: tuple[float, float, float], sx: float, sth: float,
                    oscillation_reset_dist: float, escape_reset_dist: float,
                    escape_reset_theta: float) -> None:
        """The block that runs when phase F or R found a valid trajectory (sx, sth)."""
        x, y, _ = pose
        if not sx > 0:
            if sth < 0:
                self.stuck_right = self.stuck_right or self.rotating_right
                self.rotating_right = True
            elif sth > 0:
                self.stuck_left = self.stuck_left or self.rotating_left
                self.rotating_left = True
            self.prev_xy = (x, y)
        self._oscillation_reset(x, y, oscillation_reset_dist)
        self._escape_reset(pose, escape_reset_dist, escape_reset_theta)

    def after_backup(self, pose: tuple[float, float, float], cost: float,
                     oscillation_reset_dist: float, escape_reset_dist: float,
                     escape_reset_theta: float) -> None:
        """Phase B (its cost before ROS replaces −1 by 1: the kernel reports 1 then, which is
        also > −2)."""
        x, y, _ = pose
        self._oscillation_reset(x, y, oscillation_reset_dist)
        if not self.escaping and cost > -2.0:
            self.escaping = True
            self.escape_pose = pose
        self._escape_reset(pose, escape_reset_dist, escape_reset_theta)

    def _oscillation_reset(self, x: float, y: float, reset_dist: float) -> None:
        if math.hypot(x - self.prev_xy[0], y - self.prev_xy[1]) > reset_dist:
            self.stuck_left = self.stuck_right = False
            self.rotating_left = self.rotating_right = False

    def _escape_reset(self, pose: tuple[float, float, float], reset_dist: float,
                      reset_theta: float) -> None:
        ex, ey, eth = self.escape_pose
        d = math.hypot(pose[0] - ex, pose[1] - ey)
        if d > reset_dist or abs(_angle_diff(eth, pose[2])) > reset_theta:
            self.escaping = False


def _angle_diff(a: float, b: float) -> float:
    """angles::shortest_angular_distance(a, b): b − a wrapped to [−π, π]."""
    d = math.fmod(b - a, 2.0 * math.pi)
    d = math.fmod(d + 2.0 * math.pi, 2.0 * math.pi)  # normalize_angle_positive
    return d - 2.0 * math.pi if d > math.pi else d


# ---------------------------------------------------------------------------------- planner
@dataclass(frozen=True)
class ResolvedSet:
    """One parameter set as the planner gets it: the planner's parameters (the fixed ones from
    the config, the tuned ones, the ROS couplings), the inflation radius and scaling."""

    planner_params: dict[str, Any]
    inflation_radius: float
    cost_scaling_factor: float


def resolve_set(
    values: Mapping[str, Any],
    space: ParameterSpace,
    fixed: Mapping[str, Any],
    default_inflation_radius: float,
    default_cost_scaling_factor: float,
) -> ResolvedSet:
    """A set of ROS names → values (a library entry; missing tuned parameters take the space's
    starts) as the planner model takes it. Names outside the tuned space go to the planner as
    they are, except `cost_scaling_factor` (the inflation layer's)."""
    values = dict(values)
    csf = float(values.pop("cost_scaling_factor", default_cost_scaling_factor))
    extra = {k: v for k, v in values.items() if k not in space.names}
    full = {**space.start, **{k: v for k, v in values.items() if k in space.names}}
    for p in space.parameters:
        if p.integer:
            full[p.name] = int(round(float(full[p.name])))
    params = {**dict(fixed), **space.planner_params(full), **extra}
    radius = float(space.inflation_params(full).get("inflation_radius", default_inflation_radius))
    return ResolvedSet(params, radius, csf)


class PlannerController:
    """move_base's local planner with switchable parameter sets (see the module docstring).

    `parameter_sets` maps set names to {ROS name: value} (a library's context sets; missing
    tuned parameters take the configured defaults). The default set is `parameter_sets
    ["default"]` when given, else the configured default (the Jackal/BARN set of
    `config.tune.start` over the built-in starts). `choose(observation, sim_time_s)` returns the
    set to use (None: the default set); with `choose_rate_hz` it is asked only that often (from
    the first step on) and its answer holds in between. A `choose` with a `reset(seed)` method
    is reset with the controller. `planner` defaults to `config.planner.name`, `fixed` to
    `config.planner.fixed(config.robot)` (a library's `fixed`, when it differs, should be
    passed).

    State carried from cycle to cycle, as on the robot (cleared by `reset`): the local
    costmap, the plan's pruned start, TrajectoryPlanner's stuck/rotating/escape flags
    (`flags`, docs/trajectory_planner.md §7; shared by all sets: dynamic_reconfigure leaves them alone) and
    move_base's reaction to failed cycles (`move_base`: replanning from the robot's pose with
    the simulator's global planner on the static map, patience, abort). `counts` tallies
    failed cycles, replans, backups and escapes of the episode."""

    def __init__(
        self,
        config: Config,
        parameter_sets: Mapping[str, Mapping[str, Any]] | None = None,
        choose: Chooser | None = None,
        *,
        choose_rate_hz: float | None = None,
        planner: str | None = None,
        fixed: Mapping[str, Any] | None = None,
        needs_images: bool = True,
        name: str = "planner",
        move_base: MoveBaseConfig | None = None,
    ) -> None:
        self.config = config
        self.move_base = MoveBaseConfig() if move_base is None else move_base
        self._course: Course | None = None
        self.planner = planner or config.planner.name
        self.space = space_for(self.planner).with_bounds(
            dict(config.tune.bounds), dict(config.tune.start)
        )
        fixed = dict(config.planner.fixed(config.robot) if fixed is None else fixed)
        lc = config.local_costmap
        sets = {DEFAULT_SET: dict(self.space.start), **{k: dict(v) for k, v in
                                                       (parameter_sets or {}).items()}}
        self.sets: dict[str, ResolvedSet] = {
            k: resolve_set(v, self.space, fixed, lc.inflation_radius_m, lc.cost_scaling_factor)
            for k, v in sets.items()
        }
        self.choose = choose
        if choose_rate_hz is not None and choose_rate_hz <= 0:
            raise VagnError(f"choose_rate_hz must be positive, got {choose_rate_hz}")
        self.choose_period_s = None if choose_rate_hz is None else 1.0 / choose_rate_hz
        self.needs_images = needs_images
        self.name = name
        robot = config.robot
        self.footprint = padded_footprint(np.asarray(robot.footprint), robot.footprint_padding_m)
        self.inscribed, self.circumscribed = footprint_radii(self.footprint)
        lidar = config.sim.lidar
        self._angles = lidar.angle_min_rad + lidar.angle_increment_rad * np.arange(
            lidar.num_beams
        )
        self._cos, self._sin = np.cos(self._angles), np.sin(self._angles)
        self._mount = np.asarray(lidar.mount_xyz_m, dtype=np.float64)
        self._fast: dict[str, tuple[np.ndarray, np.ndarray] | None] = {}
        self._tp: dict[str, Any] = {}
        self.reset(0)

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["last_step"] = None  # its caches may hold compiled-code objects
        return state

    # -- the protocol ---------------------------------------------------------------------------
    def reset(self, trial_seed: int) -> None:
        lc = self.config.local_costmap
        self.layer = FastObstacleLayer(
            lc.width_m, lc.height_m, lc.resolution_m, lc.obstacle_range_m, lc.raytrace_range_m
        )
        self.tracker = PlanTracker(lc.plan_clip_radius_m)
        self.active_set: str = DEFAULT_SET
        self._next_choice_s: float | None = None
        self.last_step: ReplayStep | None = None
        self.flags = PlannerFlags()
        self.aborted = False
        self.counts: dict[str, int] = {"failed_cycles": 0, "replans": 0, "backups": 0,
                                       "escapes": 0, "rotations": 0}
        self._own_plan: np.ndarray | None = None  # move_base's plan after its own replanning
        self._given_plan: np.ndarray | None = None  # the last plan the caller handed in
        self._last_valid_s: float | None = None
        self._osc_xy: tuple[float, float] | None = None
        self._osc_s = 0.0
        reset = getattr(self.choose, "reset", None)
        if callable(reset):
            reset(trial_seed)

    def attach(self, simulator: Simulator) -> None:
        """The course whose static map move_base's own replanning uses (`run_trial` calls
        this; without it a failed cycle only publishes zero)."""
        self._course = simulator.course

    def command(
        self, observation: Observation, sim_time_s: float, plan: np.ndarray
    ) -> tuple[float, float]:
        """One move_base control cycle: update the costmap with this scan, pick the set, run
        the local planner with its persistent state; on failure publish zero and replan
        (`MoveBaseConfig`). (v, ω)."""
        t = float(sim_time_s)
        if self._last_valid_s is None:  # move_base: last_valid_control_ = the goal's arrival
            self._last_valid_s = t
        self._choose(observation, t)
        step = self.planning_step(observation, self._current_plan(plan))
        cmd, ok = self.cycle(step, self.active_set)
        mb = self.move_base
        if mb.oscillation_timeout_s > 0:
            xy = (step.pose[0], step.pose[1])
            if self._osc_xy is None or math.hypot(xy[0] - self._osc_xy[0], xy[1] - self._osc_xy[1]
                                                  ) >= mb.oscillation_distance_m:
                self._osc_xy, self._osc_s = xy, t
            elif t - self._osc_s > mb.oscillation_timeout_s:
                self._clearing(step, t)
                return 0.0, 0.0
        if ok:
            self._last_valid_s = t
            return float(cmd[0]), float(cmd[2])
        self.counts["failed_cycles"] += 1
        if t - self._last_valid_s > mb.controller_patience_s:
            self._clearing(step, t)
        elif mb.replan_on_failure:
            self.replan(step.pose[0], step.pose[1])
        return 0.0, 0.0

    def cycle(self, step: ReplayStep, set_name: str) -> tuple[tuple[float, float, float], bool]:
        """TrajectoryPlannerROS.computeVelocityCommands on `step` with one set and the
        persistent flags (updated): (the command, whether it succeeded)."""
        rs = self.sets[set_name]
        member = self._member(set_name) if self.planner == "trajectory_planner" else None
        if member is None:  # the Python models: stateless (a fresh planner every cycle)
            result = plan_step(step, self.planner, rs.planner_params, rs.inflation_radius,
                               rs.cost_scaling_factor)
            return result.cmd, bool(result.ok)
        from vagn.planners import fast_replay as fr

        f = self.flags
        res = fr.plan_cycle(step, member, rs.inflation_radius, rs.cost_scaling_factor,
                            escaping=f.escaping, stuck_left=f.stuck_left,
                            stuck_right=f.stuck_right)
        p = self._tp[set_name]
        pose = tuple(float(np.float32(v)) for v in step.pose)  # findBestPath's float32 pose
        limits = (p.oscillation_reset_dist, p.escape_reset_dist, p.escape_reset_theta)
        if res.phase in (fr.PHASE_FORWARD, fr.PHASE_ROTATE):
            f.after_valid(pose, res.cmd[0], res.cmd[2], *limits)  # type: ignore[arg-type]
            if res.phase == fr.PHASE_ROTATE:
                self.counts["rotations"] += 1
        elif res.phase == fr.PHASE_BACKUP:
            was = f.escaping
            f.after_backup(pose, res.cost, *limits)  # type: ignore[arg-type]
            self.counts["backups"] += 1
            self.counts["escapes"] += int(f.escaping and not was)
        if res.phase == fr.PHASE_NONE:
            return (0.0, 0.0, 0.0), False
        if res.phase == fr.PHASE_GOAL:  # stop / rotate to the goal's yaw (flags not updated)
            return res.cmd, True
        return res.cmd, res.cost >= 0

    def replan(self, x: float, y: float) -> bool:
        """move_base's PLANNING state: a new global plan from (x, y) to the course's goal on the
        static map (the simulator's global planner), handed to the local planner for the next
        cycle. False when there is no course (`attach`) or no plan from here."""
        if self._course is None:
            return False
        try:
            new = plan_global_path(self._course, self.config.robot,
                                   self.config.sim.global_planner, start_xy=(x, y))
        except VagnError:
            return False
        self._own_plan = new
        self.counts["replans"] += 1
        return True

    def _clearing(self, step: ReplayStep, t: float) -> None:
        """move_base's CLEARING state: with recovery behaviours off, abort the goal."""
        if not self.move_base.recovery_behaviors:
            self.aborted = True
            return
        self.replan(step.pose[0], step.pose[1])  # modelling choice (see MoveBaseConfig)
        self._last_valid_s = t
        self._osc_xy, self._osc_s = (step.pose[0], step.pose[1]), t

    def _current_plan(self, given: np.ndarray) -> np.ndarray:
        """The plan move_base holds: the caller's, unless move_base replanned since the caller
        last handed in a different one (a new publication wins again)."""
        given = np.asarray(given)
        if self._given_plan is None or (given is not self._given_plan
                                        and not _same(given, self._given_plan)):
            self._given_plan = given
            self._own_plan = None
        return given if self._own_plan is None else self._own_plan

    # -- pieces (public for tests and diagnostics) -------------------------------------------
    def scan_points(
        self, observation: Observation
    ) -> tuple[tuple[float, float, float], tuple[float, float, float], np.ndarray]:
        """The robot's pose, the laser's position and the scan's returns (K×3) in the map frame,
        as the costmap takes them (`vagn.planners.replay.build_steps` does the same for a demo
        step)."""
        s = observation.state
        x, y, th = float(s.x_m), float(s.y_m), float(s.yaw_rad)
        c, sn = math.cos(th), math.sin(th)
        r = np.asarray(observation.scan_ranges_m, dtype=np.float64)
        ok = np.isfinite(r)
        mx, my, mz = (float(v) for v in self._mount)
        lx = r[ok] * self._cos[ok] + mx  # the laser's returns in the robot frame (no rotation)
        ly = r[ok] * self._sin[ok] + my
        pts = np.column_stack([x + c * lx - sn * ly, y + sn * lx + c * ly, np.full(len(lx), mz)])
        return (x, y, th), (x + c * mx - sn * my, y + sn * mx + c * my, mz), pts

    def planning_step(self, observation: Observation, plan: np.ndarray) -> ReplayStep:
        """The planning problem of this scan (the costmap updated with it, the clipped plan, the
        odometry), as the replay builds it from a demo step; kept as `last_step`."""
        pose, sensor, pts = self.scan_points(observation)
        x, y, th = pose
        s = observation.state
        window = self.layer.update(pose, sensor, pts, self.footprint)
        step = ReplayStep(
            window=window,
            pose=(x, y, th),
            vel=(float(s.v_mps), 0.0, float(s.w_radps)),
            plan=self.tracker.update(plan, x, y),
            command=(0.0, 0.0),
            footprint=self.footprint,
            inscribed_radius=self.inscribed,
            circumscribed_radius=self.circumscribed,
        )
        self.last_step = step
        return step

    def plan(self, step: ReplayStep, set_name: str) -> tuple[float, float, float]:
        """The planner's command (vx, vy, ω) on `step` with one of the sets."""
        rs = self.sets[set_name]
        if self.planner == "trajectory_planner":
            member = self._member(set_name)
            if member is not None:
                return _fast_plan(step, member, rs)
        return plan_step(step, self.planner, rs.planner_params, rs.inflation_radius,
                         rs.cost_scaling_factor).cmd

    def reference_plan(self, step: ReplayStep, set_name: str) -> tuple[float, float, float]:
        """The same command from the Python model (slow: for checks)."""
        rs = self.sets[set_name]
        fresh = ReplayStep(step.window, step.pose, step.vel, step.plan, step.command,
                           step.footprint, step.inscribed_radius, step.circumscribed_radius)
        return plan_step(fresh, self.planner, rs.planner_params, rs.inflation_radius,
                         rs.cost_scaling_factor).cmd

    def _choose(self, observation: Observation, t: float) -> None:
        if self.choose is None:
            return
        if self._next_choice_s is not None and t < self._next_choice_s - 1e-6:
            return
        name = self.choose(observation, t)
        name = DEFAULT_SET if name is None else str(name)
        if name not in self.sets:
            raise VagnError(f"{self.name}: no parameter set '{name}' "
                            f"(known: {', '.join(self.sets)})")
        self.active_set = name
        if self.choose_period_s is not None:
            base = t if self._next_choice_s is None else self._next_choice_s
            self._next_choice_s = base + self.choose_period_s

    def _member(self, set_name: str) -> tuple[np.ndarray, np.ndarray] | None:
        """The compiled kernel's packed parameter rows for a set (None: not handled there)."""
        if set_name not in self._fast:
            from vagn.planners import fast_replay as fr
            from vagn.planners.trajectory_planner import TpParams

            rs = self.sets[set_name]
            p = TpParams.from_params(rs.planner_params)
            self._tp[set_name] = p
            try:
                fr._check(p)
            except VagnError:
                self._fast[set_name] = None
            else:
                pf, pi = fr._member_rows(p, 0)
                pf[fr._RADIUS] = rs.inflation_radius
                pf[fr._CERT] = fr._CERT_MIN
                self._fast[set_name] = (pf, pi)
        return self._fast[set_name]


def _fast_plan(
    step: ReplayStep, member: tuple[np.ndarray, np.ndarray], rs: ResolvedSet
) -> tuple[float, float, float]:
    """One step, one set, through the compiled replay kernel (`fast_replay._plan_one`, exactly
    what `fast_replay._run` runs per job)."""
    from vagn.planners import fast_replay as fr

    sf, si, fp = fr._static(step)
    costs, pg = fr._grids(step, rs.inflation_radius, rs.cost_scaling_factor)
    dist = np.ascontiguousarray(step.window.distance_cells, dtype=np.float32)
    out = np.zeros(3)
    stats = np.zeros(2, dtype=np.int64)
    fr._plan_one(sf, si, member[0], member[1], fp, dist, costs, pg, False, out, stats)
    return float(out[0]), float(out[1]), float(out[2])


# ---------------------------------------------------------------------------------- methods
def dwa_controller(config: Config, *, name: str = "DWA") -> PlannerController:
    """The planner with the configured default parameters, fixed (the paper's DWA row)."""
    return PlannerController(config, {}, None, needs_images=False, name=name)


def fixed_controller(
    config: Config, parameters: Mapping[str, Any], *, name: str = "single-θ"
) -> PlannerController:
    """The planner with one parameter set throughout (e.g. single-θ: tuned on the whole
    demonstration)."""
    return PlannerController(config, {name: parameters}, FixedChoice(name), needs_images=False,
                             name=name)


def oracle_controller(
    config: Config,
    parameter_sets: Mapping[str, Mapping[str, Any]],
    course: Course,
    *,
    choose_rate_hz: float | None = None,
    name: str = "VAGN-oracle",
) -> PlannerController:
    """The library switched by the ground-truth context at the robot (`observation.context`),
    `choose_rate_hz` times a second (None: at every planning step); a context without a set
    gets the default set."""
    known = frozenset(k for k in parameter_sets if k != DEFAULT_SET)
    return PlannerController(
        config, parameter_sets, GroundTruthChoice(tuple(course.context_names), known),
        choose_rate_hz=choose_rate_hz, needs_images=False, name=name,
    )
