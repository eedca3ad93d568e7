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

`plan` is the global plan the world publishes now (M×3 x, y, yaw, map frame; `Simulator.plan`).
Two optional members: `attach(simulator)`, called by `run_trial` before `reset`, gives the
controller the course's static map (for move_base's own replanning), and `aborted: bool`, read
after every command, ends the trial early (move_base gave up on the goal).

`PlannerController` is the geometric planner of every VAGN method: move_base as ROS runs it
(`vagn.planners.move_base`: the local costmap from every scan, the plan as TrajectoryPlannerROS
gets it, the local planner with its persistent flags, replanning, patience, the recovery
behaviours, abort), driven from the simulator's observations, with the course's global planner
for move_base's own replanning (`CoursePlanner`). The local planner's parameter set is chosen
by a `choose(observation, sim_time_s) -> set name | None` callable, optionally at a fixed rate
(the context predictor's 5 Hz); None means the default set. TrajectoryPlanner commands come
from the compiled replay kernel (`vagn.planners.fast_replay`), which equals the Python model
command for command; dwa_local_planner (and parameter features the kernel does not handle) use
the Python models, which are exact but slow.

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

import numpy as np

from vagn.atomic import write_with
from vagn.config import Config, GlobalPlannerConfig, MoveBaseConfig, RobotConfig
from vagn.errors import VagnError
from vagn.planners.laser import LaserGeometry, LaserPose, project_scan
from vagn.planners.local_costmap import LocalCostmap, ros_footprint
from vagn.planners.local_planner import (
    LocalPlanner,
    PlannerFlags,
    ResolvedSet,
    angle_diff,
    resolve_set,
)
from vagn.planners.move_base import GlobalPlanner, MoveBase, Scan
from vagn.planners.params import space_for
from vagn.planners.plan import PlanTracker
from vagn.planners.recovery import RotateRecovery
from vagn.planners.replay import ReplayStep
from vagn.sim.course import Course
from vagn.sim.global_planner import plan_global_path
from vagn.sim.world import Observation, Simulator

# the move_base loop's pieces (LocalCostmap, MoveBaseConfig, PlannerFlags, PlanTracker,
# ResolvedSet, resolve_set) live in vagn.planners, below the worlds; importable here too
__all__ = [
    "DEFAULT_SET",
    "DEMONSTRATOR",
    "OUTCOMES",
    "Chooser",
    "Controller",
    "CoursePlanner",
    "FixedChoice",
    "GroundTruthChoice",
    "LocalCostmap",
    "MoveBaseConfig",
    "PlanTracker",
    "PlannerController",
    "PlannerFlags",
    "PlanningWorld",
    "ResolvedSet",
    "Trial",
    "default_time_limit_s",
    "demonstration_trial",
    "dwa_controller",
    "fixed_controller",
    "oracle_controller",
    "resolve_set",
    "run_trial",
    "run_trials",
    "trial_from_demo",
]
_angle_diff = angle_diff  # vagn.planners.local_planner.angle_diff (tests use the old name)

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
    spot for that long is given up on — the harness's own rule (`config.harness`), not
    move_base's (whose oscillation timeout and patience are `config.move_base`): the trial ends
    early as a "timeout", with `meta["stalled"]` true, which saves the simulation of the rest.
    A controller that reports `aborted` (move_base gave up on the goal) ends the trial the same
    way, with `meta["aborted"]` true and its `abort_reason`; a controller's `counts` (failed
    cycles, replans, recoveries, escapes) and `recovery_log` (the recovery behaviours move_base
    ran: time, name, trigger) go to the meta as well.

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
              "aborted": aborted, **_controller_counts(controller),
              **_move_base_log(controller)},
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


def _move_base_log(controller: object) -> dict[str, Any]:
    """move_base's recoveries and abort reason, for a controller that runs it."""
    mb = getattr(controller, "move_base", None)
    if not isinstance(mb, MoveBase):
        return {}
    out: dict[str, Any] = {"recovery_log": [
        {"t_s": round(e.t_s, 6), "name": e.name, "trigger": e.trigger,
         "cleared_cells": e.cleared_cells} for e in mb.log]}
    if mb.aborted:
        out["abort_reason"] = mb.abort_reason
    return out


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
    """An ingested demo (`vagn.ingest.Demo`: pose, velocity, command, stamps) as a `Trial`, in
    the course's map frame, where the trials drive.

    Demo poses are in the odometry frame, which drifts. Where the demo has the localiser's
    map→odom (`Demo.map_to_odom`) its poses are placed with it, step by step (`Demo.map_pose`);
    a demo without one is placed by the fixed `map_from_odom` (x, y, yaw of the odometry frame
    in the map), by default the course's start, where `vagn simulate` puts the odometry frame.
    A given `map_from_odom` overrides the demo's map→odom. Contexts are the course's ground
    truth at the placed poses."""
    if map_from_odom is None and getattr(demo, "map_to_odom", None) is not None:
        poses = np.asarray(demo.map_pose, dtype=np.float64)
    else:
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


# ---------------------------------------------------------------------------------- planner
@runtime_checkable
class PlanningWorld(Protocol):
    """A world with its own static map and scan (a rebuilt world): what
    `PlannerController.attach` takes from it instead of a course."""

    @property
    def global_planner(self) -> GlobalPlanner: ...

    @property
    def laser_geometry(self) -> LaserGeometry: ...

    @property
    def laser_mount(
        self,
    ) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]: ...


@dataclass(frozen=True)
class CoursePlanner:
    """The course world's global planner as move_base's planner thread calls it: a plan from
    the robot's position to the goal on the static map (`plan_global_path`), None when there
    is none (the position not free for the footprint, or no path)."""

    course: Course
    robot: RobotConfig
    planner: GlobalPlannerConfig

    def __call__(self, x: float, y: float) -> np.ndarray | None:
        try:
            return plan_global_path(self.course, self.robot, self.planner, start_xy=(x, y))
        except VagnError:
            return None


class PlannerController:
    """move_base with switchable parameter sets for its local planner (see the module
    docstring): the closed loop of `vagn.planners.move_base` driven from the simulator's
    observations.

    `parameter_sets` maps set names to {ROS name: value} (a library's context sets; missing
    tuned parameters take the configured defaults). The default set is `parameter_sets
    ["default"]` when given, else the configured default (the Jackal/BARN set of
    `config.tune.start` over the built-in starts); move_base is taken as launched with it (the
    rotate recovery's limits). `choose(observation, sim_time_s)` returns the set to use (None:
    the default set); with `choose_rate_hz` it is asked only that often (from the first step
    on) and its answer holds in between. A `choose` with a `reset(seed)` method is reset with
    the controller. `planner` defaults to `config.planner.name`, `fixed` to
    `config.planner.fixed(config.robot)` (a library's `fixed`, when it differs, should be
    passed), `move_base` to `config.move_base`.

    State carried from scan to scan, as on the robot (cleared by `reset`): the local costmap,
    the plan's pruned start, TrajectoryPlanner's stuck/rotating/escape flags (`flags`,
    docs/trajectory_planner.md §7; shared by all sets: dynamic_reconfigure leaves them alone) and move_base's state
    machine (`move_base`: replanning from the robot's pose with the course's global planner,
    patience, recoveries, abort). `counts` tallies the episode's failed cycles, replans,
    recoveries, backups, escapes and in-place rotations."""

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
        self.planner = planner or config.planner.name
        self.space = space_for(self.planner).with_bounds(
            dict(config.tune.bounds), dict(config.tune.start)
        )
        fixed = dict(config.planner.fixed(config.robot) if fixed is None else fixed)
        lc = config.local_costmap
        sets = {DEFAULT_SET: dict(self.space.start), **{k: dict(v) for k, v in
                                                       (parameter_sets or {}).items()}}
        resolved = {
            k: resolve_set(v, self.space, fixed, lc.inflation_radius_m, lc.cost_scaling_factor)
            for k, v in sets.items()
        }
        self.local_planner = LocalPlanner(self.planner, resolved)
        self.choose = choose
        if choose_rate_hz is not None and choose_rate_hz <= 0:
            raise VagnError(f"choose_rate_hz must be positive, got {choose_rate_hz}")
        self.choose_period_s = None if choose_rate_hz is None else 1.0 / choose_rate_hz
        self.needs_images = needs_images
        self.name = name
        robot = config.robot
        self.footprint = ros_footprint(robot.footprint, robot.footprint_padding_m)
        mb = config.move_base if move_base is None else move_base
        rotate = RotateRecovery.as_launched(
            self.planner, resolved[DEFAULT_SET].planner_params, mb.rotate_recovery)
        self.move_base = MoveBase(mb, self.local_planner, lc, self.footprint, rotate)
        lidar = config.sim.lidar
        # the scan as its LaserScan message has it (float32 fields)
        self._course_geometry = LaserGeometry(
            lidar.angle_min_rad, lidar.angle_increment_rad, lidar.num_beams, lidar.range_min_m,
            lidar.range_max_m)
        mx, my, mz = (float(v) for v in lidar.mount_xyz_m)
        self._course_mount = ((mx, my, mz), (0.0, 0.0, 0.0, 1.0))
        self._geometry, self._mount = self._course_geometry, self._course_mount
        self.reset(0)

    # -- what move_base holds -----------------------------------------------------------------
    @property
    def sets(self) -> dict[str, ResolvedSet]:
        return self.local_planner.sets

    @property
    def flags(self) -> PlannerFlags:
        return self.local_planner.flags

    @property
    def counts(self) -> dict[str, int]:
        return self.move_base.counts

    @property
    def aborted(self) -> bool:
        """move_base gave up on the goal (`run_trial` ends the trial)."""
        return self.move_base.aborted

    @property
    def last_step(self) -> ReplayStep | None:
        """The local planner's latest planning problem (the costmap, the clipped plan, the
        odometry), as the replay builds it from a demo step."""
        return self.move_base.last_step

    # -- the protocol ---------------------------------------------------------------------------
    def reset(self, trial_seed: int) -> None:
        self.move_base.reset()
        self.active_set: str = DEFAULT_SET
        self._next_choice_s: float | None = None
        reset = getattr(self.choose, "reset", None)
        if callable(reset):
            reset(trial_seed)

    def attach(self, simulator: Simulator | PlanningWorld) -> None:
        """The world this controller drives in (`run_trial` calls this; without it move_base
        cannot plan by itself, and a plan it asks for fails). A world with its own static map
        (`PlanningWorld`, e.g. `vagn.sim.rebuilt.RebuiltWorld`) gives move_base its global
        planner and the scan's geometry and mounting; a course `Simulator` gives its course
        (`CoursePlanner`), and the scan is the configured lidar's."""
        if isinstance(simulator, PlanningWorld):
            self.move_base.global_planner = simulator.global_planner
            self._geometry, self._mount = simulator.laser_geometry, simulator.laser_mount
            return
        self.move_base.global_planner = CoursePlanner(
            simulator.course, self.config.robot, self.config.sim.global_planner)
        self._geometry, self._mount = self._course_geometry, self._course_mount

    def command(
        self, observation: Observation, sim_time_s: float, plan: np.ndarray
    ) -> tuple[float, float]:
        """One scan: pick the set, then move_base (`vagn.planners.move_base.MoveBase.step`):
        the costmap takes the scan, `plan` is the plan the world publishes now, and a due
        control cycle or a running recovery decides the command. (v, ω)."""
        t = float(sim_time_s)
        track = getattr(self.choose, "track", None)
        if callable(track):  # a chooser that follows the robot's motion (odometry) every step
            track(observation)
        self._choose(observation, t)
        pose, sensor, pts = self.scan_points(observation)
        s = observation.state
        scan = Scan(pose, (float(s.v_mps), float(s.w_radps)), sensor, pts)
        return self.move_base.step(scan, t, plan, self.active_set)

    # -- pieces (public for tests and diagnostics) -------------------------------------------
    def scan_points(
        self, observation: Observation
    ) -> tuple[tuple[float, float, float], tuple[float, float, float], np.ndarray]:
        """The robot's pose, the laser's position and the scan's returns (K×3, float32) in the
        map frame, as the obstacle layer takes them (`vagn.planners.laser.project_scan`;
        `vagn.planners.replay.build_steps` does the same for a demo step)."""
        s = observation.state
        pose = (float(s.x_m), float(s.y_m), float(s.yaw_rad))
        lc = self.config.local_costmap
        obs = project_scan(observation.scan_ranges_m, self._geometry,
                           LaserPose.of_robot(pose, *self._mount),
                           min_obstacle_height_m=lc.min_obstacle_height_m,
                           max_obstacle_height_m=lc.max_obstacle_height_m)
        return pose, obs.origin, obs.points

    def plan(self, step: ReplayStep, set_name: str) -> tuple[float, float, float]:
        """The planner's command (vx, vy, ω) on `step` with one of the sets (no flags)."""
        return self.local_planner.plan(step, set_name)

    def reference_plan(self, step: ReplayStep, set_name: str) -> tuple[float, float, float]:
        """The same command from the Python model (slow: for checks)."""
        return self.local_planner.reference_plan(step, set_name)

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
