"""Tuning the simulator's default demonstration: the whole library, with the default budget.

The demo (~820 steps, six contexts) is simulated, ingested and segmented by hand from the
simulator's ground truth, as the paper does; then `vagn tune` runs with the config's default
budget (1,000 objective evaluations per context, one evaluation = one parameter set over all of
that context's steps) and two workers. Figures: `tune_default_demo_s` (wall time of the tuning,
including building the replay steps) and `tune_evals_per_s`. The baseline, measured in the same
run, is the same work done by the reference planner model (Python) instead of the compiled
batched replay: its time per (parameter set, step) on a sample of steps, times the number of
(parameter set, step) evaluations the tuning made. The paper reports about six hours for this
step (real-time bag replay through move_base); the target here is ≤ 120 s.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import figure

from vagn.config import Config
from vagn.ingest import Demo, ingest
from vagn.planners.replay import build_steps, replay_model
from vagn.segment.core import segment
from vagn.sim.simulate import simulate
from vagn.tune.core import tune
from vagn.tune.library import Library


def model_seconds_per_step(demo_dir: Path, config: Config, library: Library) -> float:
    """The reference model's time for one parameter set on one step (tuned sets, a sample)."""
    steps = build_steps(Demo.load(demo_dir), config)[::40]
    space = library.space
    fixed = library.fixed
    start = time.perf_counter()
    n = 0
    for name in library.contexts:
        values = library.values(name)
        params = {**fixed, **space.planner_params(values)}
        radius = float(space.inflation_params(values)["inflation_radius"])
        replay_model(steps, space.planner, params, radius,
                     config.local_costmap.cost_scaling_factor)
        n += len(steps)
    return (time.perf_counter() - start) / n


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
        evals = sum(int(e.fit.get("evaluations", 0)) for e in lib.contexts.values())
        step_evals = sum(int(e.fit.get("evaluations", 0)) * int(e.fit.get("steps", 0))
                         for e in lib.contexts.values())
        per_step = model_seconds_per_step(demo_dir, config, lib)
        baseline = per_step * step_evals
        for name, steps, before, after, n, secs, _ in result.table():
            print(f"{name}: {steps} steps, loss {before:.4f} → {after:.4f}, {n} evaluations, "
                  f"{secs:.1f} s")
        print(f"{evals} evaluations ({step_evals} parameter-set × step replays) in {wall:.1f} s; "
              f"the reference model would take {baseline:.0f} s ({per_step * 1e3:.1f} ms a step)")
        figure("tune_default_demo_s", wall, "s", baseline=baseline)
        figure("tune_evals_per_s", evals / wall, "evals/s", baseline=evals / baseline)
    finally:
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
