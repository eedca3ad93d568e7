"""`vagn plan-case`: what would the planner command here, and why?"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

from vagn.planners.case import PlanCase, read_cases, unwrap
from vagn.planners.result import PlanResult


def decide(case: PlanCase) -> PlanResult:
    """One planning decision by the case's planner model."""
    if case.planner == "trajectory_planner":
        from vagn.planners.trajectory_planner import plan_trajectory_planner

        return plan_trajectory_planner(case)
    from vagn.planners.dwa import plan_dwa

    return plan_dwa(case)


def plan_cases(path: Path, with_trajectories: bool = True) -> Iterator[str]:
    """One JSON result line per case of `path`, in order. Every case is parsed (and bad input
    reported, naming the line and key) before the first result is produced."""
    entries = read_cases(path)
    cases = [PlanCase.from_dict(unwrap(e), where=f"{path}:{i + 1}") for i, e in enumerate(entries)]
    for case in cases:
        yield json.dumps(decide(case).to_json(with_trajectories))
