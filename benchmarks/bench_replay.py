"""TrajectoryPlanner replay throughput: the fast batched replay against the slow reference.

Two pinned cases, each a 125-step context of generated steps (the Jackal's 10 m × 10 m local
costmap at 0.05 m, 3–9 bins whose edges lie 0.3–2.5 m from the robot's body, a bent plan,
odometry speeds up to 1.5 m/s; `tests/planners/test_fast_replay.synthetic_steps`), planned by
the TrajectoryPlanner with sim_time 1.7 s, sim_granularity 0.025, angular_sim_granularity
0.025, dwa true, controller_frequency 20, the Jackal's acc limits 10/20, min_vel_x 0.1,
min_in_place_vel_theta 0.314, escape_vel −0.5, min_vel_theta = −max_vel_theta (vagn's coupling):

  A. APPLD's defaults: max_vel_x 0.5, max_vel_theta 1.57, vx_samples 6, vtheta_samples 20,
     occdist_scale 0.1, path_distance_bias 0.75, goal_distance_bias 1.0, inflation_radius 0.3;
  B. the box's largest sample counts (20, 60) with max_vel_x 2.0, otherwise as A.

Trajectories are the samples ROS evaluates on each step (phases F, R and, when needed, B);
points are the rollout points ROS's loop visits (to each trajectory's first failing point),
counted by a full evaluation (`replay_counts`). The reference is the plain per-trajectory loop
of `tests/planners/tp_reference.py`, timed on a few steps and scaled per step (it also builds
its own path/goal grids with a Python BFS; that part is timed separately and left out of its
figures). The per-step numpy model (`replay`) is printed for comparison, timed on a subset of
steps where it is slow. Building the steps and their grids is not part of the timed replay; its
cost per step is printed.

Figures (baseline: the reference, in the same run): replay_trajectories_per_s_a/_b,
replay_points_per_s_a/_b, replay_context_eval_ms_a/_b (milliseconds for one parameter set over
the 125-step context).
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
from tests.planners.tp_reference import fifo_grid, reference_plan, seeds_of  # noqa: E402

from vagn.planners.costmap import footprint_cells, oriented_footprint  # noqa: E402
from vagn.planners.fast_replay import (  # noqa: E402
    prepare,
    replay_counts,
    replay_fast,
    replay_population_fast,
)
from vagn.planners.replay import ReplayStep, replay_model  # noqa: E402
from vagn.planners.trajectory_planner import (  # noqa: E402
    TrajectoryPlannerModel,
    _ros_yaw_roundtrip,
)

N_STEPS = 125
CSF = 10.0
RADIUS = 0.3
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
REFERENCE_STEPS = {"a": 8, "b": 3}  #: steps the reference is timed on
MODEL_STEPS = {"a": N_STEPS, "b": 25}  #: steps the per-step model is timed on


def reference_grid_time(step: ReplayStep, params: dict[str, Any]) -> float:
    """The reference's own path/goal grid BFS for one step (s), as reference_plan builds it."""
    case = step.case("trajectory_planner", params, RADIUS, CSF)
    plan = TrajectoryPlannerModel(case)._plan()
    x, y, th = (float(np.float32(v)) for v in case.pose)
    start = time.perf_counter()
    within = set(footprint_cells(case.grid, oriented_footprint(case.footprint, x, y, th), True))
    seeds = seeds_of(case, [(float(a), float(b)) for a, b in plan[:, :2]])
    fifo_grid(case, seeds, within)
    fifo_grid(case, seeds[-1:], set())
    return time.perf_counter() - start


def reference_run(steps: list[ReplayStep], params: dict[str, Any]) -> tuple[float, np.ndarray]:
    """(seconds, commands) of the reference over `steps`."""
    cmds = np.zeros((len(steps), 3))
    start = time.perf_counter()
    for i, step in enumerate(steps):
        ok, (sx, sy, sth), _ = reference_plan(step.case("trajectory_planner", params, RADIUS, CSF))
        if ok:
            cmds[i] = (sx, sy, _ros_yaw_roundtrip(sth))
    return time.perf_counter() - start, cmds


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
    print(f"numba {numba.__version__}, {numba.get_num_threads()} threads")
    lines: list[tuple[str, float, str, float | None]] = []
    for name, params in CASES.items():
        cmds, counts = replay_counts(steps, [params], [RADIUS], CSF)
        traj_per_step = counts[0, :, 0]
        pts_per_step = counts[0, :, 1]
        n_traj, n_pts = int(traj_per_step.sum()), int(pts_per_step.sum())
        fast = replay_fast(steps, params, RADIUS, CSF)
        assert np.array_equal(fast, cmds[0]), "pruned and full evaluations disagree"
        fast_s = best_of(9, lambda params=params: replay_fast(steps, params, RADIUS, CSF))

        k = MODEL_STEPS[name]
        sub = steps[:k]
        model = replay_model(sub, "trajectory_planner", params, RADIUS, CSF)  # also warms its grids
        same_model = int((model == fast[:k]).all(axis=1).sum())
        start = time.perf_counter()
        replay_model(sub, "trajectory_planner", params, RADIUS, CSF)
        model_s = (time.perf_counter() - start) * N_STEPS / k

        r = REFERENCE_STEPS[name]
        ref_total_s, ref_cmds = reference_run(steps[:r], params)
        ref_grid_s = sum(reference_grid_time(s, params) for s in steps[:r])
        ref_traj_s = ref_total_s - ref_grid_s
        same_ref = int((ref_cmds == fast[:r]).all(axis=1).sum())
        ref_traj, ref_pts = int(traj_per_step[:r].sum()), int(pts_per_step[:r].sum())
        ref_ctx_s = ref_traj_s / r * N_STEPS

        print(
            f"case {name.upper()}: {n_traj} trajectories, {n_pts} points over {N_STEPS} steps "
            f"({n_pts / n_traj:.1f} points each); commands equal to the model on {same_model}/{k} "
            f"steps, to the reference on {same_ref}/{r}"
        )
        print(
            f"  fast replay: {fast_s * 1e3:.2f} ms per parameter set, "
            f"{n_traj / fast_s / 1e6:.2f} M trajectories/s, {n_pts / fast_s / 1e6:.1f} M points/s"
        )
        print(
            f"  numpy model (replay), timed on {k} steps, scaled per step: "
            f"{model_s * 1e3:.0f} ms per parameter set, {n_traj / model_s / 1e3:.1f} k "
            f"trajectories/s, {n_pts / model_s / 1e6:.2f} M points/s"
        )
        print(
            f"  reference (tp_reference.py), timed on {r} steps, scaled per step: "
            f"{ref_total_s / r * 1e3:.0f} ms per step, of which its own grid BFS "
            f"{ref_grid_s / r * 1e3:.0f} ms; without it {ref_ctx_s:.1f} s per parameter set, "
            f"{ref_traj / ref_traj_s:.0f} trajectories/s, {ref_pts / ref_traj_s / 1e3:.0f} k "
            f"points/s"
        )
        lines += [
            (f"replay_trajectories_per_s_{name}", n_traj / fast_s, "traj/s", ref_traj / ref_traj_s),
            (f"replay_points_per_s_{name}", n_pts / fast_s, "points/s", ref_pts / ref_traj_s),
            (f"replay_context_eval_ms_{name}", fast_s * 1e3, "ms", ref_ctx_s * 1e3),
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
    pop_s = best_of(3, lambda: replay_population_fast(steps, population, radii, CSF))
    print(
        f"population of 16 (box draws) in one call: {pop_s * 1e3:.0f} ms, "
        f"{counts[:, :, 0].sum() / pop_s / 1e6:.2f} M trajectories/s, "
        f"{counts[:, :, 1].sum() / pop_s / 1e6:.1f} M points/s"
    )
    for name, value, unit, baseline in lines:
        figure(name, value, unit, baseline=baseline)


if __name__ == "__main__":
    main()
