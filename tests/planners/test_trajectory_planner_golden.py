"""ROS Noetic's own TrajectoryPlanner answers, reproduced case by case."""

from __future__ import annotations

from typing import Any

import pytest

from tests.planners.golden import golden_cases, mismatch
from vagn.planners.case import PlanCase
from vagn.planners.trajectory_planner import plan_trajectory_planner

CASES = golden_cases("trajectory_planner")


def test_the_golden_set_is_complete() -> None:
    assert len(CASES) == 287
    assert sum("trajectories" in c["expected"] for c in CASES) == 60


@pytest.mark.parametrize("golden", CASES, ids=[c["id"] for c in CASES])
def test_golden_case(golden: dict[str, Any]) -> None:
    result = plan_trajectory_planner(PlanCase.from_dict(golden["case"]))
    assert mismatch(result, golden["expected"]) is None, mismatch(result, golden["expected"])
