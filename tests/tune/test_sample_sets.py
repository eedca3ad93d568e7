"""The sample-set bound (vagn.tune.sample_sets) against the planner model's own samples and
replayed errors, and the screen in vagn.tune.cmaes that uses it."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from tests.tune.conftest import small_config
from tests.tune.test_tune import _as_demonstration, _objective
from vagn.planners.trajectory_planner import TrajectoryPlannerModel
from vagn.tune.cmaes import _screen
from vagn.tune.objective import ContextObjective
from vagn.tune.sample_sets import SAMPLE_SET, SampleSetBound, bound_for


def _draws(obj: ContextObjective, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = rng.uniform(obj.lower, obj.upper, size=(n, len(obj.lower)))
    x[:, obj.integer_indices] = np.round(x[:, obj.integer_indices])
    return np.vstack([obj.start[None, :], x])


def _sample_set(x: np.ndarray, obj: ContextObjective) -> list[np.ndarray]:
    return [x[:, [obj.free.index(n)]] for n in SAMPLE_SET]


def _reference(obj: ContextObjective, x: np.ndarray) -> np.ndarray:
    """The slow, obvious bound: per step, the model's own window and samples (phase F; phase R
    before its in-place clamp, with ±min_in_place_vel_theta; the escape; zero), the nearest by
    brute force. Steps within xy_goal_tolerance of the plan's end count 0."""
    values = obj.values(x)
    params = {**obj.fixed, **obj.space.planner_params(values)}
    out = []
    for step in obj.steps:
        model = TrajectoryPlannerModel(step.case("trajectory_planner", params, 0.0, 10.0))
        p = model.p
        plan = model._plan()
        if len(plan) == 0 or math.hypot(plan[-1][0] - step.pose[0],
                                        plan[-1][1] - step.pose[1]) <= p.xy_goal_tolerance:
            out.append(0.0)
            continue
        f32 = np.float32
        vx_min, dvx, th_min, dth = model._window(
            float(f32(step.pose[0])), float(f32(step.pose[1])), float(f32(step.vel[0])),
            float(f32(step.vel[2])), plan[-1])
        forward = model._forward_samples(vx_min, dvx, th_min, dth)
        rotate = model._rotate_samples(th_min, dth)
        m = p.min_in_place_vel_theta
        v = np.concatenate([forward.vx, np.zeros(len(rotate.vth_unclamped) + 2),
                            [p.escape_vel, 0.0]])
        w = np.concatenate([forward.vth, rotate.vth_unclamped, [m, -m], [0.0, 0.0]])
        a_v, a_w = step.command
        out.append(float(np.min(np.sqrt(obj.weight_v * (v - a_v) ** 2
                                        + obj.weight_w * (w - a_w) ** 2))))
    return np.asarray(out)


@pytest.fixture(scope="module")
def objective(small_demo: Path) -> ContextObjective:
    return _objective(small_demo, "GO", small_config())


def _bound(obj: ContextObjective) -> SampleSetBound:
    bound = bound_for(obj.steps, obj.space.planner, obj.fixed, obj.weight_v, obj.weight_w)
    assert bound is not None
    return bound


def test_the_bound_is_the_nearest_sample_of_the_models_own_set(
        objective: ContextObjective) -> None:
    bound = _bound(objective)
    x = _draws(objective, 6, seed=1)
    fast = bound.per_step(*_sample_set(x, objective))
    for k in range(len(x)):
        np.testing.assert_allclose(fast[k], _reference(objective, x[k]), rtol=0, atol=1e-9)


def test_no_weights_do_better_than_the_bound(objective: ContextObjective) -> None:
    bound = _bound(objective)
    x = _draws(objective, 40, seed=2)
    errors = objective.step_errors(objective.commands(x))
    per_step = bound.per_step(*_sample_set(x, objective))
    assert np.all(per_step <= errors + 1e-9)
    assert np.any(per_step > 0.01)  # and it is not vacuous
    mvx, nvx, mvt, nth = (c[:, 0] for c in _sample_set(x, objective))
    full = bound.bound(mvx, nvx, mvt, nth)
    assert np.all(bound.bound_v(mvx, nvx) <= full + 1e-12)
    assert np.all(bound.bound_w(mvt, nth) <= full + 1e-12)


def test_a_planner_made_demo_bounds_zero_at_its_truth_and_the_screen_finds_it(
        objective: ContextObjective) -> None:
    found = held = 0
    for truth in _draws(objective, 6, seed=3)[1:]:
        demo = _as_demonstration(objective, truth)
        bound = _bound(demo)
        t = [c[0, 0] for c in _sample_set(truth[None, :], demo)]
        assert bound.bound(*t)[0] < 1e-12
        start = demo.start
        loss = float(demo.losses(start[None, :])[0])
        screened, decisive = _screen(demo, bound, start, loss)
        x = start.copy()
        for j, v in screened.items():
            x[j] = v
        assert bound.bound(*(c[0, 0] for c in _sample_set(x[None, :], demo)))[0] < 1e-3
        # the counts are the truth's (not a superset), the velocities where they matter
        found += int(all(x[demo.free.index(n)] == truth[demo.free.index(n)]
                         for n in ("vx_samples", "vtheta_samples")))
        held += int(decisive)
    assert found == 6
    # and held fixed in every draw: the first draw's defaults' error is mostly the weights'
    # (bound 0.019 of a loss of 0.19), but its screened set leaves a bound of nearly zero
    assert held == 6


def test_the_bound_does_not_apply_to_dwa_or_a_holonomic_robot(
        objective: ContextObjective) -> None:
    assert bound_for(objective.steps, "dwa_local_planner", objective.fixed, 1.0, 0.25) is None
    holonomic = {**objective.fixed, "holonomic_robot": True}
    assert bound_for(objective.steps, "trajectory_planner", holonomic, 1.0, 0.25) is None
