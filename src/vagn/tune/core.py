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

import hashlib
import json
import multiprocessing as mp
import os
import queue
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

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


# The replay steps and settings of this process's contexts (a worker's, or the parent's).
_SHARED: dict[str, Any] = {}


def _share(shared: dict[str, Any]) -> None:
    _SHARED.clear()
    _SHARED.update(shared)
    _SHARED["steps"] = build_steps(Demo.load(shared["demo_dir"]), shared["config"])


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
) -> TuneResult:
    """Tune every context of the demo and write the library to `out` (see the module doc)."""
    tc = config.tune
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
    out.parent.mkdir(parents=True, exist_ok=True)
    library.write(out)
    shutil.rmtree(checkpoints, ignore_errors=True)
    return TuneResult(library, out, {name: fit.time_s for name, fit in fits.items()})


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


def _worker(job: tuple[int, str]) -> tuple[str, ContextFit]:
    index, name = job

    def report(evaluations: int, best: float) -> None:
        _QUEUE.put((name, evaluations, best))

    return name, _tune_one(index, name, report)


def _run_all(
    jobs: list[tuple[int, str]], workers: int, progress: Progress | None, budget: int,
    shared: dict[str, Any],
) -> dict[str, ContextFit]:
    fits: dict[str, ContextFit] = {}
    if workers == 1 or len(jobs) <= 1:
        _share(shared)
        for index, name in jobs:
            def report(evaluations: int, best: float, name: str = name) -> None:
                if progress is not None:
                    progress(name, evaluations, budget, best)

            fits[name] = _tune_one(index, name, report)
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
