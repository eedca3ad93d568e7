"""The fast TrajectoryPlanner model agrees with the slow reference on random situations."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.planners.random_cases import random_tp_case
from tests.planners.tp_reference import reference_plan
from vagn.planners.case import PlanCase
from vagn.planners.trajectory_planner import plan_trajectory_planner


def check(seed: int) -> tuple[bool, float]:
    case = PlanCase.from_dict(random_tp_case(seed))
    fast = plan_trajectory_planner(case)
    ok, sample, cost = reference_plan(case)
    assert fast.ok == ok, seed
    if ok and fast.best_index < 0:  # at the goal with its yaw: stop
        assert fast.cmd == sample == (0.0, 0.0, 0.0), seed
    elif ok:
        chosen = fast.trajectories[fast.best_index]
        assert (chosen.vx, chosen.vy, chosen.vth) == sample, seed
        assert fast.best_cost == pytest.approx(cost, rel=1e-12, abs=1e-12), seed
    return ok, cost


@pytest.mark.slow
@settings(max_examples=1000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**31 - 1))
def test_fast_model_chooses_the_reference_sample(seed: int) -> None:
    check(seed)


def test_edge_kinds_are_covered() -> None:
    """Boxed-in robots fail or back up; the others mostly move: the generator hits every branch."""
    outcomes = {kind: [check(seed) for seed in range(kind, 160, 8)] for kind in range(8)}
    assert any(not ok or cost == 1.0 for ok, cost in outcomes[3])
    assert sum(ok for ok, _ in outcomes[0]) >= 10
    assert sum(ok for ok, _ in outcomes[5]) >= 10  # at the goal: stop or rotate
