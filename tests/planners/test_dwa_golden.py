"""ROS Noetic's own dwa_local_planner answers (tests/data/planner_golden), reproduced case by case."""

from __future__ import annotations

from typing import Any

import pytest

from tests.planners.golden import golden_cases, mismatch
from vagn.planners.case import PlanCase
from vagn.planners.dwa import plan_dwa

CASES = golden_cases("dwa_local_planner")


def test_the_golden_set_is_complete() -> None:
    assert len(CASES) == 286
    assert sum("trajectories" in c["expected"] for c in CASES) == 60


@pytest.mark.parametrize("golden", CASES, ids=[c["id"] for c in CASES])
def test_golden_case(golden: dict[str, Any]) -> None:
    expected = golden["expected"]
    result = plan_dwa(PlanCase.from_dict(golden["case"]))
    # ok, the command (1e-9), the best cost and, where listed, every trajectory in order
    # (velocities 1e-9, costs 1e-6 relative)
    assert mismatch(result, expected) is None, mismatch(result, expected)
    # the README's own tolerance for the published command
    got = dict(zip(("vx", "vy", "vth"), result.cmd))
    assert got == pytest.approx(expected["cmd"], rel=0, abs=1e-12)
    if result.ok:
        assert result.trajectories[result.best_index].cost == result.best_cost
