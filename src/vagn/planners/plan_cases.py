"""`vagn plan-case`: what would the planner command here, and why?"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

from vagn.errors import VagnError
from vagn.planners.case import PlanCase, read_cases, unwrap
from vagn.planners.result import PlanResult


def decide(case: PlanCase) -> PlanResult:
    """One planning decision by the case's planner model."""
    if case.planner == "trajectory_planner":
        from vagn.planners.trajectory_planner import plan_trajectory_planner

        return plan_trajectory_planner(case)
    from vagn.planners.dwa import plan_dwa

    return plan_dwa(case)


def check_params(case: PlanCase) -> None:
    """Reject unknown or mistyped parameters before any planning."""
    if case.planner == "trajectory_planner":
        from vagn.planners.trajectory_planner import TpParams

        TpParams.from_params(case.params)
    else:
        from vagn.planners.dwa import DwaParams

        DwaParams.from_params(case.params)


def plan_cases(path: Path, with_trajectories: bool = True) -> Iterator[str]:
    """One JSON result line per case of `path`, in order. Every case is parsed (and bad input
    reported, naming the line and key) before the first result is produced."""
    entries = read_cases(path)
    cases = []
    for i, entry in enumerate(entries):
        where = f"{path}:{i + 1}"
        case = PlanCase.from_dict(unwrap(entry), where=where)
        try:
            check_params(case)
        except VagnError as err:
            raise VagnError(f"{where}: {err.message}") from None
        cases.append(case)
    for case in cases:
        yield json.dumps(decide(case).to_json(with_trajectories))
