"""TrajectoryPlanner replay throughput: the compiled, pruned replay against the Python model.

Two pinned cases, each a 125-step context of generated steps (the Jackal's 10 m × 10 m local
costmap at 0.05 m, 3–9 bins whose edges lie 0.3–2.5 m from the robot's body, a bent plan,
odometry speeds up to 1.5 m/s; `tests/planners/test_fast_replay.synthetic_steps`), planned by
the TrajectoryPlanner with sim_time 1.7 s, sim_granularity 0.025, angular_sim_granularity
0.025, dwa true, controller_frequency 20, the Jackal's acc limits 10/20, min_vel_x 0.1,
min_in_place_vel_theta 0.314, escape_vel −0.5, min_vel_theta = −max_vel_theta (vagn's coupling):

  A. APPLD's defaults: max_vel_x 0.5, max_vel_theta 1.57, vx_samples 6, vtheta_samples 20,
     occdist_scale 0.1, path_distance_bias 0.75, goal_distance_bias 1.0, inflation_radius 0.3;
  B. the box's largest sample counts (20, 60) with max_vel_x 2.0, otherwise as A.

Both sides replay all 125 steps with the same parameter set, warm (the steps' costs and
path/goal grids built beforehand and shared: `prepare`, which fills the model's own grid cache;
one untimed run each first), best of `REPEATS` on both sides. The reference is the Python model
(`replay_model`: `plan_step` → `TrajectoryPlannerModel`, numpy per step), which evaluates every
sample in full, as ROS's loop does; the compiled replay gives the same commands (checked) but
skips work that cannot change them (lower bounds, a cheap first pass; `fast_replay`'s
docstring). Two kinds of rate follow from that:

* `..._equivalent`: the full evaluation's counts (`replay_counts`: every sample, each point up
  to its first failing one) divided by the pruned replay's time — how fast the same decisions
  come, not work done;
* `..._evaluated`: the work the pruned replay actually did (`replay_work`): trajectories
  evaluated in full (footprint walks) and their points, per second of its time. Its first pass
  (centre cells only, for the bounds) is counted apart and printed in the note.

The baseline of every rate is the model's, which does the full evaluation's work (the two
counts are equal for it). Building the steps and their grids is not part of either timed
replay; its cost per step is printed.

Figures: replay_trajectories_per_s_equivalent_a/_b, replay_points_per_s_equivalent_a/_b,
replay_trajectories_evaluated_per_s_a/_b, replay_points_evaluated_per_s_a/_b,
replay_context_eval_ms_a/_b (milliseconds for one parameter set over the 125-step context).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(ROOT))

import numba  # noqa: E402
import numpy as np  # noqa: E402
from common import best_of, figure  # noqa: E402
from tests.planners.test_fast_replay import synthetic_steps  # noqa: E402

from vagn.planners.fast_replay import (  # noqa: E402
    prepare,
    replay_counts,
    replay_fast,
    replay_population_fast,
    replay_work,
)
from vagn.planners.replay import replay_model  # noqa: E402

N_STEPS = 125
CSF = 10.0
RADIUS = 0.3
REPEATS = 3  #: best of this many timings, on both sides
FAST_LOOPS = 5  #: the compiled replay's timing is of this many back-to-back replays (~ms each)
COMMON: dict[str, Any] = {
    "sim_time": 1.7,
    "sim_granularity": 0.025,
    "angular_sim_granularity": 0.025,
    "dwa": True,
    "controller_frequency": 20.0,
    "acc_lim_x": 10.0,
    "acc_lim_theta": 20.0,
    "min_vel_x": 0.1,
    "min_in_place_vel_theta": 0.314,
    "escape_vel": -0.5,
    "holonomic_robot": False,
    "meter_scoring": True,
    "occdist_scale": 0.1,
    "path_distance_bias": 0.75,
    "goal_distance_bias": 1.0,
    "max_vel_theta": 1.57,
    "min_vel_theta": -1.57,
}
CASES: dict[str, dict[str, Any]] = {
    "a": {**COMMON, "max_vel_x": 0.5, "vx_samples": 6, "vtheta_samples": 20},
    "b": {**COMMON, "max_vel_x": 2.0, "vx_samples": 20, "vtheta_samples": 60},
}


def fast_seconds(steps: list[Any], params: dict[str, Any]) -> float:
    """The compiled replay's time for one parameter set over `steps` (s), best of REPEATS."""

    def run() -> None:
        for _ in range(FAST_LOOPS):
            replay_fast(steps, params, RADIUS, CSF)

    return best_of(REPEATS, run) / FAST_LOOPS


def main() -> None:
    start = time.perf_counter()
    steps = synthetic_steps(2024, N_STEPS, edge_cases=False)
    generate_s = time.perf_counter() - start
    start = time.perf_counter()
    prepare(steps, [RADIUS], CSF)
    prepare_s = time.perf_counter() - start
    print(
        f"precompute per step (not timed below): generating the step (costmap window, distance "
        f"transform) {generate_s / N_STEPS * 1e3:.2f} ms, packing and path/goal grids "
        f"{prepare_s / N_STEPS * 1e3:.2f} ms"
    )
    replay_fast(steps[:2], CASES["a"], RADIUS, CSF)  # compile (or load the JIT cache)
    print(f"numba {numba.__version__}, {numba.get_num_threads()} threads; best of {REPEATS} "
          f"on both sides, all {N_STEPS} steps, warm")
    lines: list[tuple[str, float, str, float, str]] = []
    for name, params in CASES.items():
        cmds, counts = replay_counts(steps, [params], [RADIUS], CSF)
        n_traj, n_pts = int(counts[0, :, 0].sum()), int(counts[0, :, 1].sum())
        pruned, work = replay_work(steps, [params], [RADIUS], CSF)
        w_traj, w_pts, p_roll, p_cells = (int(v) for v in work[0].sum(axis=0))
        fast = replay_fast(steps, params, RADIUS, CSF)  # also the untimed warm-up run
        assert np.array_equal(fast, cmds[0]), "pruned and full evaluations disagree"
        assert np.array_equal(fast, pruned[0]), "replay_work is not the pruned replay"
        fast_s = fast_seconds(steps, params)

        model = replay_model(steps, "trajectory_planner", params, RADIUS, CSF)  # warm-up
        same = int((model == fast).all(axis=1).sum())

        def run_model(params: dict[str, Any] = params) -> None:
            replay_model(steps, "trajectory_planner", params, RADIUS, CSF)

        model_s = best_of(REPEATS, run_model)

        print(
            f"case {name.upper()}: full evaluation {n_traj} trajectories, {n_pts} points over "
            f"{N_STEPS} steps ({n_pts / n_traj:.1f} points each); commands equal to the "
            f"model's on {same}/{N_STEPS} steps"
        )
        print(
            f"  pruned replay did: {w_traj} trajectories in full ({w_traj / n_traj:.1%}) with "
            f"{w_pts} points ({w_pts / n_pts:.1%}); first pass {p_roll} rollouts, {p_cells} "
            f"centre cells"
        )
        print(
            f"  compiled replay: {fast_s * 1e3:.2f} ms per parameter set; equivalent "
            f"{n_traj / fast_s / 1e6:.2f} M trajectories/s, {n_pts / fast_s / 1e6:.1f} M "
            f"points/s; evaluated {w_traj / fast_s / 1e6:.3f} M trajectories/s, "
            f"{w_pts / fast_s / 1e6:.2f} M points/s (+ first pass {p_roll / fast_s / 1e6:.2f} M "
            f"rollouts/s, {p_cells / fast_s / 1e6:.1f} M cells/s)"
        )
        print(
            f"  model (replay_model): {model_s * 1e3:.0f} ms per parameter set, "
            f"{n_traj / model_s / 1e3:.1f} k trajectories/s, {n_pts / model_s / 1e6:.2f} M "
            f"points/s (every sample in full)"
        )
        first = (f"first pass (centre cells only, for the bounds) {p_roll} rollouts, {p_cells} "
                 f"cells, not counted")
        equivalent = (f"full evaluation's counts ({n_traj} trajectories, {n_pts} points over "
                      f"{N_STEPS} steps) / the pruned replay's time; not work done")
        lines += [
            (f"replay_trajectories_per_s_equivalent_{name}", n_traj / fast_s, "traj/s",
             n_traj / model_s, equivalent),
            (f"replay_points_per_s_equivalent_{name}", n_pts / fast_s, "points/s",
             n_pts / model_s, equivalent),
            (f"replay_trajectories_evaluated_per_s_{name}", w_traj / fast_s, "traj/s",
             n_traj / model_s, f"trajectories the pruned replay evaluated in full ({w_traj}) "
             f"/ its time; baseline: the model's, every sample in full; {first}"),
            (f"replay_points_evaluated_per_s_{name}", w_pts / fast_s, "points/s",
             n_pts / model_s, f"points of the pruned replay's full evaluations ({w_pts}) / "
             f"its time; baseline: the model's, every sample in full; {first}"),
            (f"replay_context_eval_ms_{name}", fast_s * 1e3, "ms", model_s * 1e3,
             f"one parameter set over the {N_STEPS} steps, both warm, best of {REPEATS}"),
        ]

    # a CMA-ES population (16 members drawn over APPLD's box) in one call
    rng = np.random.default_rng(7)
    population, radii = [], []
    for _ in range(16):
        max_vel_theta = float(rng.uniform(0.7, 2.2))
        member = {
            **COMMON,
            "max_vel_x": float(rng.uniform(0.2, 2.0)),
            "max_vel_theta": max_vel_theta,
            "min_vel_theta": -max_vel_theta,
            "vx_samples": int(rng.integers(3, 21)),
            "vtheta_samples": int(rng.integers(3, 61)),
            "occdist_scale": float(rng.uniform(0, 1)),
            "path_distance_bias": float(rng.uniform(0, 1)),
            "goal_distance_bias": float(rng.uniform(0, 1)),
        }
        population.append(member)
        radii.append(float(rng.uniform(0.0, 0.5)))
    prepare(steps, radii, CSF)
    _, counts = replay_counts(steps, population, radii, CSF)
    _, work = replay_work(steps, population, radii, CSF)
    replay_population_fast(steps, population, radii, CSF)
    pop_s = best_of(REPEATS, lambda: replay_population_fast(steps, population, radii, CSF))
    print(
        f"population of 16 (box draws) in one call: {pop_s * 1e3:.0f} ms; equivalent "
        f"{counts[:, :, 0].sum() / pop_s / 1e6:.2f} M trajectories/s, "
        f"{counts[:, :, 1].sum() / pop_s / 1e6:.1f} M points/s; evaluated "
        f"{work[:, :, 0].sum() / pop_s / 1e6:.3f} M trajectories/s, "
        f"{work[:, :, 1].sum() / pop_s / 1e6:.2f} M points/s"
    )
    for name, value, unit, baseline, note in lines:
        figure(name, value, unit, baseline=baseline, note=note)


if __name__ == "__main__":
    main()
