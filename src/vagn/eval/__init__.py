"""Closed-loop evaluation in the simulator: every method drives the course, the metrics compare
its trials with the demonstration.

* `vagn.eval.closed_loop`: `run_trial` / `run_trials` (a controller drives the simulated robot
  from start to goal → `Trial`), the controller protocol, `PlannerController` (move_base's local
  planner with switchable parameter sets: DWA, single-θ, VAGN-oracle, VAGN-V/VG through a
  `choose` callable), the demonstration as a `Trial` (`demonstration_trial`,
  `trial_from_demo`);
* `vagn.eval.metrics`: the metrics, defined once (success, Hausdorff distance, per-context
  clearance and speed difference), per trial (`trial_metrics`) and per method (`summarize`);
* `vagn.eval.baselines`: the end-to-end baselines (E2E-G/V/VG).

The submodules are imported explicitly (this package imports none of them: numba and torch load
only where they are used).
"""
