"""The closed loop's speed: move_base (its local costmap and planner) driving the robot in the
simulator, steps per second; and the closed-loop refinement of the default demo.

`closed_loop_steps_per_s`: the DWA row's controller (the default parameter set) drives the
built-in course from seed 1 for STEPS planning steps (lidar only, no camera): per step the
costmap takes the scan and move_base runs its control cycle. The baseline is the simulator
alone replaying the same commands, so the ratio is the share of a closed-loop step that is the
simulator's. Best of REPEATS.

The refinement (`vagn.tune.core.refine_library`, two workers, the config's budget) of the
simulator's default demo (simulated, ingested, segmented by hand, Eq. 1-tuned with two workers
first, untimed), against the evaluation's trial loop (`run_trial`: DWA on the built-in course,
seed 1, one process) measured in the same run:
* `refine_default_demo_s`: its wall time; baseline: the time the evaluation's loop would take
  to drive the same control cycles on two workers;
* `closed_loop_cycles_per_s`: the refinement's control cycles per second of one worker (all
  cycles / the contexts' summed times); baseline: the evaluation loop's steps per second;
* `closed_loop_candidates_per_s`: candidate sets scored per second of wall time; baseline:
  the evaluation loop at the same cycles per candidate on two workers.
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
from vagn.eval.closed_loop import dwa_controller, run_trial
from vagn.ingest import ingest
from vagn.segment.core import segment
from vagn.sim.course import Course
from vagn.sim.simulate import simulate
from vagn.sim.world import Simulator
from vagn.tune.core import refine_library, tune

STEPS = 600
REPEATS = 3


def main() -> None:
    config = Config.from_yaml()
    course = Course.from_yaml()
    best_loop = best_sim = float("inf")
    for _ in range(REPEATS):
        ctl = dwa_controller(config)
        sim = Simulator(course, config, render=False)
        ctl.attach(sim)  # move_base's own replanning, as run_trial gives it
        ctl.reset(1)
        obs = sim.reset(1)
        commands = []
        start = time.perf_counter()
        for k in range(STEPS):
            v, w = ctl.command(obs, k * sim.step_dt_s, sim.plan)
            commands.append((v, w))
            obs = sim.step(v, w).observation
        best_loop = min(best_loop, time.perf_counter() - start)
        sim = Simulator(course, config, render=False)
        sim.reset(1)
        start = time.perf_counter()
        for v, w in commands:
            sim.step(v, w)
        best_sim = min(best_sim, time.perf_counter() - start)
    print(f"closed loop: {STEPS} steps in {best_loop:.2f} s; the simulator alone {best_sim:.2f} s")
    figure("closed_loop_steps_per_s", STEPS / best_loop, "steps/s", baseline=STEPS / best_sim,
           note=f"DWA's default set on the built-in course, seed 1, {STEPS} planning steps, "
                f"lidar only; baseline: the simulator replaying the same commands; best of "
                f"{REPEATS}")


def eval_loop_steps_per_s(config: Config, course: Course) -> float:
    """The evaluation's trial loop (run_trial, DWA, seed 1): planning steps per second."""
    ctl = dwa_controller(config)
    run_trial(course, config, ctl, 0, time_limit_s=5.0)  # warm (numba, caches)
    start = time.perf_counter()
    trial = run_trial(course, config, dwa_controller(config), 1, time_limit_s=60.0)
    return trial.num_steps / (time.perf_counter() - start)


def refinement() -> None:
    config = Config.from_yaml()
    course = Course.from_yaml()
    root = Path(tempfile.mkdtemp(prefix="vagn-bench-refine-"))
    try:
        sim = simulate(root / "demo.bag", config=config, seed=0)
        demo_dir = ingest([sim.bag], root / "demo", config).out
        segment(demo_dir, manual=sim.segments)
        tune(demo_dir, root / "library_eq1.yaml", config, workers=2, seed=0)
        start = time.perf_counter()
        result = refine_library(demo_dir, root / "library_eq1.yaml", root / "library.yaml",
                                config, workers=2, seed=0)
        wall = time.perf_counter() - start
        records = [e.fit["closed_loop"] for e in result.library.contexts.values()
                   if not e.fit["closed_loop"]["fallback"]]
        cycles = sum(r["cycles"] for r in records)
        candidates = sum(r["evaluations"] for r in records)
        worker_s = sum(result.times_s.values())
        for row in result.closed_loop_table():
            print(*row)
        eval_rate = eval_loop_steps_per_s(config, course)
    finally:
        shutil.rmtree(root, ignore_errors=True)
    print(f"refinement: {candidates} candidates, {cycles} control cycles in {wall:.1f} s "
          f"({worker_s:.1f} worker-s); the evaluation's loop: {eval_rate:.0f} steps/s")
    figure("refine_default_demo_s", wall, "s", baseline=cycles / (2 * eval_rate),
           note="the closed-loop refinement of the default demo, 2 workers, the config's "
                "budget; baseline: the evaluation's trial loop driving as many control cycles "
                "on 2 workers")
    figure("closed_loop_cycles_per_s", cycles / worker_s, "cycles/s", baseline=eval_rate,
           note="the refinement's control cycles per worker-second; baseline: the "
                "evaluation's trial loop (run_trial, DWA, built-in course, seed 1)")
    figure("closed_loop_candidates_per_s", candidates / wall, "candidates/s",
           baseline=2 * eval_rate / (cycles / candidates),
           note="candidate sets scored per second (2 workers); baseline: the evaluation's loop "
                "at as many cycles per candidate on 2 workers")


if __name__ == "__main__":
    main()
    refinement()
