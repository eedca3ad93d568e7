"""`vagn tune`: one CMA-ES run per context, in parallel, into a parameter library.

The demo's steps are turned into replay steps once (scans accumulated into move_base's local
costmap), split by context (`segments.yaml`), and each context is tuned on its own steps with
its own seed (derived from `--seed` and the context's index), so neither the number of workers
nor their order changes the library. Workers are spawned processes (forking a process whose
numba threads have run deadlocks), each building the replay steps once and taking an equal
share of the cores for the compiled replay. Checkpoints live in
`<library>.checkpoint/`, one per context, and are removed once the library is written.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import multiprocessing as mp
import os
import queue
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from vagn.config import Config
from vagn.errors import VagnError
from vagn.ingest import Demo
from vagn.planners.params import ParameterSpace, space_for
from vagn.planners.replay import ReplayStep, build_steps
from vagn.segment.segments import Segmentation
from vagn.tune.cmaes import ContextFit, context_seed, run_cmaes
from vagn.tune.library import ContextEntry, Library
from vagn.tune.objective import ContextObjective

if TYPE_CHECKING:
    from vagn.tune.refine import RefineFit

Progress = Callable[[str, int, int, float], None]  # context, evaluations, budget, best loss


@dataclass(frozen=True)
class TuneResult:
    library: Library
    path: Path
    times_s: dict[str, float]  #: wall time per context (kept out of the library: it would
    #: make two runs with the same seed differ)

    def table(self) -> list[tuple[str, int, float, float, int, float, bool]]:
        """Per context: name, steps, loss (defaults), loss (tuned), evaluations, time, fallback."""
        rows = []
        for name, e in self.library.contexts.items():
            f = e.fit
            rows.append((name, int(f.get("steps", 0)), float(f.get("loss_default", np.nan)),
                         float(f.get("loss_tuned", np.nan)), int(f.get("evaluations", 0)),
                         self.times_s.get(name, 0.0), e.fallback))
        return rows

    def whole_demo_lines(self) -> list[str]:
        """The whole demo driven with the Eq. 1 and the refined sets, a line each."""
        whole = self.library.meta.get("closed_loop", {}).get("whole_demo", {})
        lines = []
        for name in ("eq1", "refined"):
            d = whole.get(name)
            if d is None:
                continue
            hd = d.get("hausdorff_m")
            lines.append(f"whole demo, {name} sets (lag {whole['lag_s']:g} s): {d['outcome']} "
                         f"in {d['duration_s']:.1f} s, Hausdorff "
                         f"{'-' if hd is None else f'{hd:.2f}'} m")
        return lines

    def closed_loop_table(self) -> list[tuple[str, int, int, str, str, str]]:
        """Per refined context: name, starts, held out, training and held-out losses (Eq. 1's
        set → the chosen one), which set was chosen; [] when the library was not refined."""
        rows = []
        for name, e in self.library.contexts.items():
            r = e.fit.get("closed_loop")
            if r is None:
                continue
            if r.get("fallback"):
                rows.append((name, int(r["starts"]), 0, "-", "-",
                             "Eq. 1 (no start)" if not r["starts"] else "Eq. 1 (one start)"))
                continue

            def pair(kind: str, r: dict[str, Any] = r) -> str:
                a, b = r.get(f"{kind}_eq1"), r.get(f"{kind}_refined")
                return "-" if a is None or b is None else f"{a['loss']:.4f} → {b['loss']:.4f}"

            rows.append((name, int(r["starts"]), int(r["held_out"]), pair("train"),
                         pair("holdout"), str(r["chosen"])))
        return rows


# The replay steps and settings of this process's contexts (a worker's, or the parent's).
_SHARED: dict[str, Any] = {}


def _share(shared: dict[str, Any]) -> None:
    _SHARED.clear()
    _SHARED.update(shared)
    if shared.get("mode", "eq1") == "eq1":
        _SHARED["steps"] = build_steps(Demo.load(shared["demo_dir"]), shared["config"])
        return
    from vagn.sim.rebuilt import RebuiltWorld
    from vagn.tune.closed_loop import ClosedLoopProblem

    world = RebuiltWorld.open(shared["demo_dir"], shared["config"], shared["world_dir"])
    _SHARED["problem"] = ClosedLoopProblem(world, shared["config"], shared["space"],
                                           shared["fixed"])


def tune(
    demo_dir: Path,
    out: Path,
    config: Config,
    *,
    segments: Path | None = None,
    workers: int = 1,
    seed: int = 0,
    budget: int | None = None,
    resume: bool = False,
    progress: Progress | None = None,
    closed_loop: bool | None = None,
    eq1_out: Path | None = None,
) -> TuneResult:
    """Tune every context of the demo and write the library to `out` (see the module doc).
    `closed_loop` (None: `tune.closed_loop.enabled`) then refines each context's set in the
    world rebuilt from the demo (`vagn.tune.closed_loop`); `eq1_out` also writes the Eq. 1
    library there (the library `closed_loop` off gives, byte for byte)."""
    tc = config.tune
    refining = tc.closed_loop.enabled if closed_loop is None else bool(closed_loop)
    budget = tc.budget if budget is None else budget
    if budget < 1:
        raise VagnError("--budget must be at least 1 evaluation")
    if workers < 1:
        raise VagnError("--workers must be at least 1")
    demo = Demo.load(demo_dir)
    seg_path = segments if segments is not None else Path(demo_dir) / "segments.yaml"
    if not seg_path.is_file():
        raise VagnError(f"{seg_path}: no segments (run `vagn segment` first, or give --segments)")
    segmentation = Segmentation.load(seg_path)
    labels = segmentation.labels(np.asarray(demo.stamp_ns), where=str(seg_path))
    space = space_for(config.planner.name).with_bounds(dict(tc.bounds), dict(tc.start))
    counts = np.bincount(labels, minlength=len(segmentation.contexts))
    small = [(c, int(n)) for c, n in zip(segmentation.contexts, counts) if n < tc.min_steps]
    if small and tc.too_few_steps == "error":
        name, n = small[0]
        raise VagnError(
            f"context '{name}' has only {n} steps (tune.min_steps is {tc.min_steps}); segment "
            "it into more, or set tune.too_few_steps: default to keep the defaults for it"
        )
    fixed = dict(config.planner.fixed(config.robot))
    fingerprint = _fingerprint(demo, labels, segmentation, config, seed, budget)
    world = _demo_world(Path(demo_dir), demo, config) if refining else None
    checkpoints = Path(str(out) + ".checkpoint")
    if checkpoints.exists() and not resume:
        shutil.rmtree(checkpoints)
    checkpoints.mkdir(parents=True, exist_ok=True)

    jobs = [(k, name) for k, name in enumerate(segmentation.contexts)
            if counts[k] >= tc.min_steps]
    shared = dict(
        demo_dir=Path(demo_dir), labels=labels, space=space, fixed=fixed, config=config,
        budget=budget, seed=seed, checkpoints=checkpoints, resume=resume,
        fingerprint=fingerprint,
    )
    try:
        fits = _run_all(jobs, workers, progress, budget, shared)
    finally:
        _SHARED.clear()

    entries: dict[str, ContextEntry] = {}
    for k, name in enumerate(segmentation.contexts):
        if name in fits:
            fit = fits[name]
            entries[name] = ContextEntry(fit.values, {
                "steps": int(counts[k]), "loss_default": round(fit.loss_default, 6),
                "loss_tuned": round(fit.loss_tuned, 6), "evaluations": fit.evaluations,
                "generations": fit.generations, "restarts": fit.restarts, "seed": fit.seed,
            })
        else:
            entries[name] = ContextEntry(dict(space.to_values(_start_vector(space))),
                                         {"steps": int(counts[k])}, fallback=True)
    library = Library(
        planner=space.planner, names=tuple(space.names),
        default=dict(space.to_values(_start_vector(space))), contexts=entries, fixed=fixed,
        bounds={p.name: (p.lower, p.upper) for p in space.parameters},
        inflation_layer=config.local_costmap.inflation_layer,
        meta={"demo": Path(demo_dir).name, "segments": seg_path.name, "seed": seed,
              "budget": budget,
              "free": list(tc.free_names(space.planner)),
              "weights": {"v": tc.weight_v, "w": tc.weight_w},
              "loss": "mean over the context's steps of sqrt(weight_v dv^2 + weight_w dw^2)",
              "cost_scaling_factor": config.local_costmap.cost_scaling_factor},
    )
    times = {name: fit.time_s for name, fit in fits.items()}
    if refining:
        if eq1_out is not None:
            eq1_out.parent.mkdir(parents=True, exist_ok=True)
            library.write(eq1_out)
        library, refine_times = _refine_all(library, shared, workers, progress, segmentation,
                                            labels, world)
        times = {n: times.get(n, 0.0) + refine_times.get(n, 0.0) for n in library.contexts}
    out.parent.mkdir(parents=True, exist_ok=True)
    library.write(out)
    shutil.rmtree(checkpoints, ignore_errors=True)
    return TuneResult(library, out, times)


def refine_library(demo_dir: Path, eq1_library: Path, out: Path, config: Config, *,
                   segments: Path | None = None, workers: int = 1, seed: int = 0,
                   resume: bool = False, progress: Progress | None = None) -> TuneResult:
    """The closed-loop refinement alone, from an Eq. 1 library `vagn tune` wrote for this demo
    with the same config and seed: what `tune(..., closed_loop=True)` writes after its Eq. 1
    search (the library's `meta.seed` must be `seed`)."""
    library = Library.load(eq1_library)
    if library.meta.get("seed") != seed:
        raise VagnError(f"{eq1_library}: tuned with seed {library.meta.get('seed')}, not {seed}")
    demo = Demo.load(demo_dir)
    seg_path = segments if segments is not None else Path(demo_dir) / "segments.yaml"
    segmentation = Segmentation.load(seg_path)
    labels = segmentation.labels(np.asarray(demo.stamp_ns), where=str(seg_path))
    space = space_for(config.planner.name).with_bounds(dict(config.tune.bounds),
                                                       dict(config.tune.start))
    world = _demo_world(Path(demo_dir), demo, config)
    checkpoints = Path(str(out) + ".checkpoint")
    if checkpoints.exists() and not resume:
        shutil.rmtree(checkpoints)
    checkpoints.mkdir(parents=True, exist_ok=True)
    shared = dict(
        demo_dir=Path(demo_dir), labels=labels, space=space,
        fixed=dict(config.planner.fixed(config.robot)), config=config, seed=seed,
        checkpoints=checkpoints, resume=resume,
        fingerprint=_fingerprint(demo, labels, segmentation, config, seed,
                                 int(library.meta.get("budget", 0))),
    )
    refined, times = _refine_all(library, shared, workers, progress, segmentation, labels,
                                 world)
    out.parent.mkdir(parents=True, exist_ok=True)
    refined.write(out)
    shutil.rmtree(checkpoints, ignore_errors=True)
    return TuneResult(refined, out, times)


def _demo_world(demo_dir: Path, demo: Demo, config: Config) -> Any:
    """The demo's rebuilt world (`DEMO/world/`, checked against the demo), or built in memory
    when it has none: before anything is written, so that a demo whose world cannot be
    rebuilt (no poses or scans, too few scans) is refused with nothing written."""
    from vagn.sim.rebuilt import WorldMap, build_world, world_dir_of

    world_dir = world_dir_of(demo_dir)
    if (world_dir / "manifest.json").is_file():
        world = WorldMap.load(world_dir)
        world.check_demo(demo)
        return world
    return build_world(demo, config)


def _refine_all(library: Library, shared: dict[str, Any], workers: int,
                progress: Progress | None, segmentation: Segmentation,
                labels: np.ndarray, world: Any) -> tuple[Library, dict[str, float]]:
    """Each tuned context's Eq. 1 set refined in closed loop (`vagn.tune.refine`)."""
    from vagn.sim.rebuilt import demo_poses, demo_sha256, world_dir_of

    config: Config = shared["config"]
    cl = config.tune.closed_loop
    demo_dir = Path(shared["demo_dir"])
    world_dir = world_dir_of(demo_dir)
    demo = Demo.load(demo_dir)
    if not (world_dir / "manifest.json").is_file():
        # the demo's world is one of its artifacts: written once, beside its other files
        world.save(world_dir, trajectory_xy=demo_poses(demo)[:, :2])
    eq1 = {name: dict(e.parameters) for name, e in library.contexts.items() if not e.fallback}
    refine_shared = {
        **shared, "mode": "closed_loop", "world_dir": world_dir, "eq1": eq1,
        "budget": cl.budget,
        "fingerprint": hashlib.sha256(json.dumps([
            shared["fingerprint"], config.to_dict()["tune"]["closed_loop"],
            config.to_dict()["move_base"], config.to_dict()["world"], demo_sha256(demo),
            eq1], sort_keys=True, default=str).encode()).hexdigest(),
    }
    # the longest contexts first, so that the workers finish together (results do not depend
    # on the order)
    counts = np.bincount(labels, minlength=len(segmentation.contexts))
    jobs = sorted(((k, name) for k, name in enumerate(segmentation.contexts) if name in eq1),
                  key=lambda job: -int(counts[job[0]]))
    try:
        tagged = None if progress is None else (
            lambda name, done, total, best: progress(f"{name} closed loop", done, total, best))
        fits = _run_all(jobs, workers, tagged, cl.budget, refine_shared)
    finally:
        _SHARED.clear()
    contexts = dict(library.contexts)
    times: dict[str, float] = {}
    for name, fit in fits.items():
        entry = contexts[name]
        if isinstance(fit, int):  # fewer than two starts: its Eq. 1 set, flagged
            why = (f"no start: no segment of the context is {cl.min_start_s:g} s long"
                   if fit == 0 else "one start: none to hold out and select on")
            record: dict[str, Any] = {"fallback": True, "starts": fit, "why": why,
                                      "eq1_parameters": dict(entry.parameters)}
            contexts[name] = ContextEntry(entry.parameters, {**entry.fit, "closed_loop": record})
            continue
        times[name] = fit.time_s
        contexts[name] = ContextEntry(fit.values, {**entry.fit, "closed_loop": {
            "fallback": False, **fit.record(eq1[name])}}, entry.fallback)
    refined = dataclasses.replace(library, contexts=contexts)
    meta = {**library.meta, "closed_loop": {
        **config.to_dict()["tune"]["closed_loop"],
        "objective": "vagn.tune.closed_loop (README: closed-loop refinement)",
        "world": {"sha256": demo_sha256(demo), "frame": world.manifest["frame"],
                  "plan": world.plan_source},
        "whole_demo": _whole_demo(world, demo, config, labels, segmentation,
                                  {"eq1": library, "refined": refined})}}
    return dataclasses.replace(refined, meta=meta), times


def _whole_demo(world: Any, demo: Demo, config: Config, labels: np.ndarray,
                segmentation: Segmentation, libraries: dict[str, Library]) -> dict[str, Any]:
    """Each library's sets driving the whole demo in its rebuilt world, switched as the
    robot would switch them (`vagn.tune.whole_demo`): where one context's set leaves the
    robot for the next."""
    from vagn.sim.rebuilt import RebuiltWorld
    from vagn.tune.whole_demo import drive_whole_demo, policy_lag_s

    rebuilt = RebuiltWorld(world, demo, config)
    lag = policy_lag_s(config)
    out: dict[str, Any] = {"lag_s": lag}
    for name, lib in libraries.items():
        sets = {n: dict(e.parameters) for n, e in lib.contexts.items() if not e.fallback}
        d = drive_whole_demo(rebuilt, labels, tuple(segmentation.contexts), sets, config,
                             lag_s=lag, planner=lib.planner, fixed=lib.fixed).to_dict()
        d.pop("switches")  # the time line of switches: long, and the boundaries say it
        out[name] = d
    return out


def _start_vector(space: ParameterSpace) -> np.ndarray:
    return np.asarray([space.start[n] for n in space.names], dtype=np.float64)


def _fingerprint(demo: Demo, labels: np.ndarray, seg: Segmentation, config: Config, seed: int,
                 budget: int) -> str:
    h = hashlib.sha256()
    h.update(np.asarray(demo.stamp_ns).tobytes())
    h.update(np.asarray(demo.command).tobytes())
    h.update(labels.tobytes())
    h.update(json.dumps([list(seg.contexts), config.to_dict()["tune"],
                         config.to_dict()["planner"], config.to_dict()["local_costmap"],
                         config.to_dict()["robot"], seed, budget], sort_keys=True).encode())
    return h.hexdigest()


def _objective(index: int) -> ContextObjective:
    s = _SHARED
    steps: list[ReplayStep] = s["steps"]
    chosen = np.flatnonzero(s["labels"] == index)
    config: Config = s["config"]
    return ContextObjective(
        steps=[steps[i] for i in chosen], space=s["space"],
        free=config.tune.free_names(s["space"].planner),
        fixed=s["fixed"], cost_scaling_factor=config.local_costmap.cost_scaling_factor,
        weight_v=config.tune.weight_v, weight_w=config.tune.weight_w,
    )


def _tune_one(index: int, name: str, report: Callable[[int, float], None] | None) -> ContextFit:
    s = _SHARED
    config: Config = s["config"]
    return run_cmaes(
        _objective(index), budget=s["budget"], popsize=config.tune.popsize,
        sigma0=config.tune.sigma0, seed=context_seed(s["seed"], index),
        checkpoint=s["checkpoints"] / f"{name}.pkl", resume=s["resume"],
        fingerprint=s["fingerprint"], progress=report,
    )


_QUEUE: Any = None


def _worker_init(threads: int, progress_queue: Any, shared: dict[str, Any]) -> None:
    global _QUEUE
    _QUEUE = progress_queue
    import numba

    numba.set_num_threads(threads)
    _share(shared)


def _refine_one(index: int, name: str,
                report: Callable[[int, float], None] | None) -> RefineFit | int:
    """Context `index`'s Eq. 1 set refined in closed loop; the number of its starts instead
    when it has none to hold out (fewer than two)."""
    from vagn.tune.closed_loop import ClosedLoopObjective
    from vagn.tune.refine import refine

    s = _SHARED
    config: Config = s["config"]
    cl = config.tune.closed_loop
    problem = s["problem"]
    seed = context_seed(s["seed"], index)
    starts = problem.starts(s["labels"], index, seed)
    if not any(st.held_out for st in starts):
        # nothing to select on: a set fitted to one start is not adopted unchecked
        return len(starts)
    objective = ClosedLoopObjective(problem, s["space"],
                                    config.tune.closed_loop_free(s["space"].planner),
                                    tuple(starts), s["eq1"][name])
    return refine(objective, budget=cl.budget, popsize=cl.popsize, sigma0=cl.sigma0,
                  seed=seed, finalists=cl.finalists,
                  checkpoint=s["checkpoints"] / f"{name}.closed_loop.pkl", resume=s["resume"],
                  fingerprint=s["fingerprint"], progress=report)


def _run_one(index: int, name: str, report: Callable[[int, float], None] | None) -> Any:
    if _SHARED.get("mode", "eq1") == "eq1":
        return _tune_one(index, name, report)
    return _refine_one(index, name, report)


def _worker(job: tuple[int, str]) -> tuple[str, Any]:
    index, name = job

    def report(evaluations: int, best: float) -> None:
        _QUEUE.put((name, evaluations, best))

    return name, _run_one(index, name, report)


def _run_all(
    jobs: list[tuple[int, str]], workers: int, progress: Progress | None, budget: int,
    shared: dict[str, Any],
) -> dict[str, Any]:
    fits: dict[str, Any] = {}
    if workers == 1 or len(jobs) <= 1:
        _share(shared)
        for index, name in jobs:
            def report(evaluations: int, best: float, name: str = name) -> None:
                if progress is not None:
                    progress(name, evaluations, budget, best)

            fits[name] = _run_one(index, name, report)
        return fits
    ctx = mp.get_context("spawn")
    workers = min(workers, len(jobs))
    threads = max(1, (os.cpu_count() or 1) // workers)
    progress_queue = ctx.Queue()
    with ctx.Pool(workers, initializer=_worker_init,
                  initargs=(threads, progress_queue, shared)) as pool:
        pending = pool.map_async(_worker, jobs, chunksize=1)
        while True:
            try:
                name, evaluations, best = progress_queue.get(timeout=0.2)
                if progress is not None:
                    progress(name, evaluations, budget, best)
            except queue.Empty:
                if pending.ready():
                    break
        for name, fit in pending.get():
            fits[name] = fit
    while not progress_queue.empty():  # the last reports
        name, evaluations, best = progress_queue.get()
        if progress is not None:
            progress(name, evaluations, budget, best)
    return fits
