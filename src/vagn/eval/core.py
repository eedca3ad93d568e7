"""`vagn evaluate`: every method of the paper, N closed-loop trials each, into a report.

Inputs are the artifacts the pipeline made: the demo (the demonstration the metrics compare
against and the end-to-end baselines clone), the exported bundles of the V and VG predictors,
and the single-θ library. On the demo's own course the demonstration is the demo itself; on
another course (generalisation, the paper's future work), and for a real robot's demo, the
simulator's demonstrator drives that course with `demonstrator_seed`, and the same trained
artifacts are evaluated there. Which course is driven, and whether the demo itself may be the
reference there, is `vagn.eval.provenance`'s: never a silent fallback to the built-in course.

Trials of all methods share their seeds (sensor noise, lighting, start jitter), run in
`workers` spawned processes (numba's threads do not survive fork), and give the same report for
the same seed whatever the number of workers. Trial seeds (`trial_seeds`) are drawn from their
own stream into [`TRIAL_SEED_MIN`, 2·`TRIAL_SEED_MIN`), a range no demonstration seed may enter
(`vagn simulate --seed` and `--demonstrator-seed` take the small integers below it), so no
trial replays the noise, lighting and human of the demonstration it is compared with or of the
demo the methods were trained on.
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing as mp
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from vagn.atomic import replace_path, temporary_sibling
from vagn.config import Config
from vagn.errors import VagnError
from vagn.eval import methods as m
from vagn.eval.baselines import E2E_METHODS, EndToEndPolicy, train_end_to_end
from vagn.eval.closed_loop import (
    Trial,
    default_time_limit_s,
    demonstration_trial,
    run_trial,
    trial_from_demo,
)
from vagn.eval.metrics import summarize_all, trial_metrics
from vagn.eval.provenance import evaluation_course, recorded_course
from vagn.eval.report import write_report
from vagn.eval.result import EvaluationResult
from vagn.ingest import Demo
from vagn.runtime.bundle import load_bundle
from vagn.sim.course import Course, course_sha256
from vagn.tune.library import Library

START_JITTER_M = 0.05
START_JITTER_RAD = 0.05

#: trial seeds lie in [TRIAL_SEED_MIN, 2·TRIAL_SEED_MIN) (int64 still holds them); a
#: demonstration seed must lie below
TRIAL_SEED_MIN = 2**62
#: the spawn key of the trial seeds' stream (a hashed name: no other stream of vagn uses it)
_TRIAL_STREAM = int.from_bytes(hashlib.sha256(b"vagn.eval.trial-seeds").digest()[:4], "little")

Progress = Callable[[str, int, int], None]  # method, trials done, trials


def trial_seeds(seed: int, trials: int) -> list[int]:
    """The simulator seeds of trials 0…trials−1 of an evaluation with `seed`: shared by every
    method, the first n the same for any number of trials, distinct, and all in
    [TRIAL_SEED_MIN, 2·TRIAL_SEED_MIN) (see the module docstring)."""
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise VagnError(f"--seed must be a whole number ≥ 0, got {seed!r}")
    words = np.random.SeedSequence(seed, spawn_key=(_TRIAL_STREAM,)).generate_state(
        trials, np.uint64)
    out = [TRIAL_SEED_MIN + (int(w) >> 2) for w in words]  # 62 bits above the floor
    if len(set(out)) != len(out):  # about trials² / 2⁶³: never, but a repeat must not pass
        raise VagnError(f"--seed {seed}: two of its {trials} trial seeds coincide; "
                        "take another --seed")
    return out


def _check_demonstration_seed(seed: int | None, what: str) -> None:
    if seed is None:
        return
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < TRIAL_SEED_MIN:
        raise VagnError(f"{what} must be a whole number in [0, 2^62) (trial seeds lie above), "
                        f"got {seed!r}")


def evaluate(demo_dir: Path, out: Path, config: Config, *, bundle_v: Path | None,
             bundle_vg: Path | None, single_theta: Path | None, course: Path | None = None,
             trials: int = 10, seed: int = 0, workers: int = 1,
             methods: Sequence[str] | None = None, baselines_dir: Path | None = None,
             e2e_epochs: int | None = None, progress: Progress | None = None,
             demonstrator_seed: int | None = None, bundle_v_eq1: Path | None = None,
             bundle_vg_eq1: Path | None = None, bundle_v_single: Path | None = None,
             bundle_vg_single: Path | None = None) -> EvaluationResult:
    """Run `trials` trials of every method in `methods` and write the report into `out`.

    The demonstration compared against is the demo, which must have been recorded on `course`
    (None: the demo's recorded course, found among the built-in ones), or, with
    `demonstrator_seed`, the simulator's demonstrator on `course` (another course than the
    demo's: generalisation; or any course for a real robot's demo, where `course` is then
    required): `vagn.eval.provenance.evaluation_course`. `methods` None: the eight of
    `METHODS`, the Eq. 1 rows (`EQ1_METHODS`) whose bundles `bundle_*_eq1` are given, and the
    single-frame predictors' rows (`SINGLE_FRAME_METHODS`) whose `bundle_*_single` are."""
    started = time.perf_counter()
    if methods is None:
        methods = default_methods(bundle_v_eq1, bundle_vg_eq1, bundle_v_single,
                                  bundle_vg_single)
    unknown = [x for x in methods if x not in m.ALL_METHODS]
    if unknown:
        raise VagnError(f"unknown method '{unknown[0]}' (known: {', '.join(m.ALL_METHODS)})")
    if trials < 1 or workers < 1:
        raise VagnError("--trials and --workers must be ≥ 1")
    _check_demonstration_seed(demonstrator_seed, "--demonstrator-seed")
    seeds = trial_seeds(seed, trials)
    demo = Demo.load(demo_dir)
    record = recorded_course(demo)
    if record is not None:
        _check_demonstration_seed(record.seed, f"{demo_dir}: the recorded seed")
    the_course = evaluation_course(demo, course, demonstrator_seed)
    # on the course the simulator recorded the demo on, the demo's map→odom (the localiser's,
    # or the course's start where vagn simulate puts the odometry frame) places it on the map:
    # trial_from_demo's placement holds there, and only there
    demonstration = (trial_from_demo(demo, the_course) if demonstrator_seed is None
                     else demonstration_trial(the_course, config, demonstrator_seed))
    controllers = _controllers(methods, config, the_course, demo_dir,
                               {"VAGN-V": bundle_v, "VAGN-VG": bundle_vg,
                                "VAGN-V-eq1": bundle_v_eq1, "VAGN-VG-eq1": bundle_vg_eq1,
                                "VAGN-V-single": bundle_v_single,
                                "VAGN-VG-single": bundle_vg_single},
                               single_theta, baselines_dir or out.parent / "baselines", seed,
                               e2e_epochs)
    limit = default_time_limit_s(demonstration)
    tasks = [(name, ctrl, the_course, config, s, limit)
             for name, ctrl in controllers.items() for s in seeds]
    done: dict[str, int] = {}
    results: list[Trial] = []
    for trial in _run(tasks, workers):
        results.append(trial)
        done[trial.method] = done.get(trial.method, 0) + 1
        if progress is not None:
            progress(trial.method, done[trial.method], trials)
    order = {s: i for i, s in enumerate(seeds)}
    results.sort(key=lambda t: (list(controllers).index(t.method), order[t.seed]))
    footprint = np.asarray(config.robot.footprint)
    metrics = [trial_metrics(t, demonstration, the_course, footprint) for t in results]
    summaries = summarize_all(metrics)
    result = EvaluationResult(
        out, the_course.name, summaries, metrics, demonstration, time.perf_counter() - started,
        course_sha256=course_sha256(the_course),
        reference="demo" if demonstrator_seed is None else "demonstrator",
        demonstrator_seed=demonstrator_seed, trial_seeds=seeds)
    tmp = temporary_sibling(out, directory=True)
    try:
        write_report(tmp, result, results, the_course, config, trials)
        replace_path(tmp, out)
    except BaseException:
        import shutil

        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return result


def default_methods(bundle_v_eq1: Path | None = None, bundle_vg_eq1: Path | None = None,
                    bundle_v_single: Path | None = None,
                    bundle_vg_single: Path | None = None) -> tuple[str, ...]:
    """The eight methods, the Eq. 1 rows of the Eq. 1 bundles given and the single-frame
    predictors' rows of theirs."""
    extra = []
    if bundle_v_eq1 is not None:
        extra.append("VAGN-V-eq1")
    if bundle_vg_eq1 is not None:
        extra.append("VAGN-VG-eq1")
    if extra:
        extra.append("VAGN-oracle-eq1")
    for name, bundle in (("VAGN-V-single", bundle_v_single),
                         ("VAGN-VG-single", bundle_vg_single)):
        if bundle is not None:
            extra.append(name)
    return m.METHODS + tuple(extra)


def _controllers(methods: Sequence[str], config: Config, course: Course, demo_dir: Path,
                 bundle_paths: dict[str, Path | None], single_theta: Path | None,
                 baselines_dir: Path, seed: int, e2e_epochs: int | None) -> dict[str, Any]:
    out: dict[str, Any] = {}
    bundles = {name: load_bundle(path) for name, path in bundle_paths.items()
               if path is not None}
    for name in methods:
        if name == "DWA":
            out[name] = m.dwa(config)
        elif name in E2E_METHODS:
            out[name] = m.EndToEndController(
                _baseline(name, demo_dir, config, baselines_dir, seed, e2e_epochs), config)
        elif name in bundle_paths:
            if name not in bundles:
                flag = name[5:].lower()
                raise VagnError(f"{name} needs its bundle (--bundle-{flag})")
            b = bundles[name]
            out[name] = m.vagn_controller(config, b, b.model_file(), name)
        elif name in ("VAGN-oracle", "VAGN-oracle-eq1"):
            tail = name[len("VAGN-oracle"):]
            either = bundles.get(f"VAGN-VG{tail}") or bundles.get(f"VAGN-V{tail}")
            if either is None:
                raise VagnError(f"{name} needs a bundle (its library): --bundle-vg{tail} or "
                                f"--bundle-v{tail}")
            out[name] = m.oracle(config, either, course, name=name)
        elif name == "single-theta":
            if single_theta is None:
                raise VagnError("single-theta needs its library (--single-theta)")
            lib = Library.load(single_theta)
            (only,) = lib.contexts
            out[name] = m.single_theta(config, lib.values(only))
    return out


def _baseline(method: str, demo_dir: Path, config: Config, cache: Path, seed: int,
              epochs: int | None) -> EndToEndPolicy:
    """Train (or load from `cache`, keyed by the demo's manifest, seed and epochs) a baseline."""
    manifest = (Path(demo_dir) / "manifest.json").read_bytes()
    key = hashlib.sha256(manifest + json.dumps([method, seed, epochs,
                                                config.context.__repr__()]).encode()).hexdigest()
    path = cache / f"{method}-{key[:16]}.pt"
    if path.is_file():
        policy = torch.load(path, weights_only=False)
        assert isinstance(policy, EndToEndPolicy)
        return policy
    policy = train_end_to_end(method, demo_dir, config, seed=seed, epochs=epochs)
    from vagn.atomic import write_with

    write_with(path, lambda tmp: torch.save(policy, tmp))
    return policy


def _one(task: tuple[str, Any, Course, Config, int, float]) -> Trial:
    name, controller, course, config, trial_seed, limit = task
    return run_trial(course, config, controller, trial_seed, time_limit_s=limit,
                     start_jitter_m=START_JITTER_M, start_jitter_rad=START_JITTER_RAD,
                     method=name,  # the harness's stall rule (not move_base's):
                     stall_timeout_s=config.harness.stall_timeout_s,
                     stall_distance_m=config.harness.stall_distance_m)


def _init_worker() -> None:
    torch.set_num_threads(1)


def _run(tasks: list[tuple[str, Any, Course, Config, int, float]],
         workers: int) -> Iterator[Trial]:
    if workers == 1:
        for task in tasks:
            yield _one(task)
        return
    ctx = mp.get_context("spawn")
    with ctx.Pool(workers, initializer=_init_worker) as pool:
        yield from pool.imap_unordered(_one, tasks)
