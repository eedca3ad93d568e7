"""Tuning the simulator's default demonstration: the whole library, with the default budget.

The demo (~820 steps, six contexts) is simulated, ingested and segmented by hand from the
simulator's ground truth, as the paper does; then `vagn tune` runs with the config's default
budget (1,000 objective evaluations per context, one evaluation = one parameter set over all of
that context's steps) and two workers. Figures: `tune_default_demo_s` (wall time of the tuning,
including building the replay steps in each worker) and `tune_evals_per_s`. The paper reports
about six hours for this step (real-time bag replay through move_base); the target here is
≤ 120 s.

Their baseline is the same tuning with the reference planner model (Python, `replay_model`)
instead of the compiled batched replay, and it is *extrapolated* — the reference would take
hours: per context, the tuner's own first CMA-ES generation (`run_cmaes` with the context's
seed, popsize and sigma0 in its box-scaled coordinates: the 16 sets the tuning itself drew
first) is replayed by the model on `SAMPLE_STEPS` evenly spaced steps of that context, warm
(the steps' costs and path/goal grids built beforehand, as the tuner's replay has them) and
best of `REPEATS`; its time per (parameter set, step) there, times the (parameter set, step)
replays the tuning made in that context, summed over the contexts. What the extrapolation
assumes: that the first generation's sets cost the model what the whole run's do (later
generations concentrate near the optimum; the sweeps cover the sample counts' whole boxes),
and that the sampled steps cost what all of the context's do. As a check of the first, the
tuned set's time per step on the same steps is printed beside it, and the same extrapolation
with the tuned sets (the end of the run) instead is given in the note: on the default demo the
tuned sets cost the model 0.4–3× what the first generation does, context by context.

`tune_first_generation_s` is measured, not extrapolated: the compiled replay
(`replay_population_fast`, warm, best of `REPEATS`) on exactly those sets and steps, against
the model's time on them.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np
from common import best_of, figure

from vagn.config import Config
from vagn.ingest import Demo, ingest
from vagn.planners.fast_replay import prepare, replay_population_fast
from vagn.planners.params import space_for
from vagn.planners.replay import ReplayStep, build_steps, plan_step, replay_model
from vagn.segment.core import segment
from vagn.segment.segments import Segmentation
from vagn.sim.simulate import simulate
from vagn.tune.cmaes import context_seed, run_cmaes
from vagn.tune.core import tune
from vagn.tune.library import Library
from vagn.tune.objective import ContextObjective

SAMPLE_STEPS = 12  #: steps per context the reference is timed on
REPEATS = 2  #: best of this many timings, on both sides


@dataclass
class _Recording(ContextObjective):
    """The tuner's objective, remembering every population it is asked to evaluate."""

    asked: list[np.ndarray] = field(default_factory=list)

    def commands(self, population: np.ndarray) -> np.ndarray:
        self.asked.append(np.array(population))
        return super().commands(population)


@dataclass(frozen=True)
class Sample:
    context: str
    steps: list[ReplayStep]
    params: list[dict[str, Any]]
    radii: list[float]


def first_generations(demo_dir: Path, config: Config, seed: int) -> list[Sample]:
    """Per context, the tuner's first CMA-ES generation (as `vagn.tune.core` builds the
    objective and seeds `run_cmaes`) and SAMPLE_STEPS evenly spaced steps of the context."""
    tc = config.tune
    demo = Demo.load(demo_dir)
    segmentation = Segmentation.load(Path(demo_dir) / "segments.yaml")
    labels = segmentation.labels(np.asarray(demo.stamp_ns))
    space = space_for(config.planner.name).with_bounds(dict(tc.bounds), dict(tc.start))
    fixed = dict(config.planner.fixed(config.robot))
    steps = build_steps(demo, config)
    samples = []
    for index, name in enumerate(segmentation.contexts):
        chosen = np.flatnonzero(labels == index)
        if len(chosen) < tc.min_steps:
            continue
        objective = _Recording(
            steps=[steps[i] for i in chosen], space=space, free=tc.free_names(space.planner),
            fixed=fixed, cost_scaling_factor=config.local_costmap.cost_scaling_factor,
            weight_v=tc.weight_v, weight_w=tc.weight_w,
        )
        # the start's evaluation, then exactly one generation of popsize
        run_cmaes(objective, budget=1 + tc.popsize, popsize=tc.popsize, sigma0=tc.sigma0,
                  seed=context_seed(seed, index))
        generation = objective.asked[1]
        assert len(generation) == tc.popsize, "run_cmaes asked no full first generation"
        sets = [objective.values(x) for x in generation]
        at = np.unique(np.linspace(0, len(chosen) - 1, SAMPLE_STEPS).round().astype(int))
        samples.append(Sample(
            name, [objective.steps[i] for i in at],
            [{**fixed, **space.planner_params(v)} for v in sets],
            [float(space.inflation_params(v).get("inflation_radius", 0.0)) for v in sets],
        ))
    return samples


def time_sample(sample: Sample, planner: str, csf: float) -> tuple[float, float]:
    """(model, compiled replay) seconds for the sample's sets over its steps, warm, best of
    REPEATS each."""
    prepare(sample.steps, sample.radii, csf)  # costs and grids, in the model's cache too
    plan_step(sample.steps[0], planner, sample.params[0], sample.radii[0], csf)

    def model() -> None:
        for params, radius in zip(sample.params, sample.radii):
            replay_model(sample.steps, planner, params, radius, csf)

    def fast() -> None:
        replay_population_fast(sample.steps, sample.params, sample.radii, csf)

    fast()
    return best_of(REPEATS, model), best_of(REPEATS, fast)


def tuned_seconds_per_step(sample: Sample, lib: Library, csf: float) -> float:
    """The reference model's time per step for the context's tuned set on the sample's steps
    (warm, best of REPEATS): how far the end of the run is from its first generation."""
    values = lib.values(sample.context)
    params = {**lib.fixed, **lib.space.planner_params(values)}
    radius = float(lib.space.inflation_params(values).get("inflation_radius", 0.0))
    prepare(sample.steps, [radius], csf)
    return best_of(REPEATS, lambda: replay_model(
        sample.steps, lib.planner, params, radius, csf)) / len(sample.steps)


def main() -> None:
    config = Config.from_yaml()
    root = Path(tempfile.mkdtemp(prefix="vagn-bench-tune-"))
    try:
        sim = simulate(root / "demo.bag", config=config, seed=0)
        demo_dir = ingest([sim.bag], root / "demo", config).out
        segment(demo_dir, manual=sim.segments)
        start = time.perf_counter()
        result = tune(demo_dir, root / "library.yaml", config, workers=2, seed=0)
        wall = time.perf_counter() - start
        lib = result.library
        for name, steps, before, after, n, secs, _ in result.table():
            print(f"{name}: {steps} steps, loss {before:.4f} → {after:.4f}, {n} evaluations, "
                  f"{secs:.1f} s")

        csf = config.local_costmap.cost_scaling_factor
        evals = step_evals = 0
        baseline = model_total = fast_total = tuned_total = 0.0
        pairs = 0
        for sample in first_generations(demo_dir, config, seed=0):
            fit = lib.contexts[sample.context].fit
            n_evals, n_steps = int(fit["evaluations"]), int(fit["steps"])
            model_s, fast_s = time_sample(sample, lib.planner, csf)
            k = len(sample.params) * len(sample.steps)
            per_pair = model_s / k
            baseline += per_pair * n_evals * n_steps
            evals += n_evals
            step_evals += n_evals * n_steps
            model_total += model_s
            fast_total += fast_s
            pairs += k
            tuned = tuned_seconds_per_step(sample, lib, csf)
            tuned_total += tuned * n_evals * n_steps
            print(f"  {sample.context}: reference {per_pair * 1e3:.1f} ms per (set, step) on "
                  f"{len(sample.params)} sets × {len(sample.steps)} steps (the tuned set: "
                  f"{tuned * 1e3:.1f} ms); compiled {fast_s / k * 1e6:.0f} µs")
        print(f"{evals} evaluations ({step_evals} parameter-set × step replays) in {wall:.1f} s; "
              f"the reference model would take {baseline:.0f} s (extrapolated from {pairs} "
              f"(set, step) pairs: {model_total / pairs * 1e3:.1f} ms each on average; with "
              f"the tuned sets' times instead {tuned_total:.0f} s)")
        note = (f"baseline extrapolated: the reference model's warm time per (set, step) on the "
                f"tuner's first CMA-ES generation ({config.tune.popsize} sets per context) over "
                f"{SAMPLE_STEPS} evenly spaced steps per context ({pairs} pairs, "
                f"{model_total:.1f} s), times the tuning's {step_evals} (set, step) replays; "
                f"with the tuned sets' times instead: {tuned_total:.0f} s")
        figure("tune_default_demo_s", wall, "s", baseline=baseline, note=note)
        figure("tune_evals_per_s", evals / wall, "evals/s", baseline=evals / baseline, note=note)
        figure("tune_first_generation_s", fast_total, "s", baseline=model_total,
               note=f"measured: the compiled replay and the reference model on the same "
                    f"{pairs} (set, step) pairs, warm, best of {REPEATS}")
    finally:
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
