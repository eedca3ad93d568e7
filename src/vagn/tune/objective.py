"""Eq. 1 of the paper for one context: how far the replayed planner's commands are from the
demonstrated ones, for a whole CMA-ES population at once.

A candidate is a vector of the *free* parameters in ROS units; the others stay at their start.
Its loss is the mean over the context's steps of ||a − f(g, θ)||_H = sqrt(H_v·Δv² + H_ω·Δω²),
where a is the demonstrated (v, ω) and f the planner model's command when replayed from that
step's local costmap, odometry and plan (`vagn.planners.replay`). The mean, not the sum, so that
contexts of different lengths read alike; it has the same optimum.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from vagn.planners.params import ParameterSpace
from vagn.planners.replay import ReplayStep, replay_population
from vagn.tune.sample_sets import SampleSetBound, bound_for

#: a candidate whose replay gives a non-finite loss gets this instead (never NaN for CMA-ES)
PENALTY = 1e6


class FreeVector:
    """A search vector of the *free* parameters (in `free`'s order, ROS units) in a parameter
    space; the others stay at `base_values()` (the space's start unless a subclass says)."""

    space: ParameterSpace
    free: tuple[str, ...]

    @property
    def index(self) -> list[int]:
        return [self.space.names.index(n) for n in self.free]

    def base_values(self) -> dict[str, float]:
        return {n: float(self.space.start[n]) for n in self.space.names}

    def vector(self, values: Mapping[str, float | int]) -> np.ndarray:
        """The free parameters' vector of a set of values."""
        return np.asarray([float(values[n]) for n in self.free], dtype=np.float64)

    @property
    def start(self) -> np.ndarray:
        return self.vector(self.base_values())

    @property
    def lower(self) -> np.ndarray:
        return self.space.lower[self.index]

    @property
    def upper(self) -> np.ndarray:
        return self.space.upper[self.index]

    @property
    def integer_indices(self) -> list[int]:
        ints = set(self.space.integer_indices)
        return [k for k, i in enumerate(self.index) if i in ints]

    def values(self, x: np.ndarray) -> dict[str, float | int]:
        """All of the space's parameters for a vector of the free ones (rounded, clipped)."""
        base = self.base_values()
        full = np.asarray([base[n] for n in self.space.names], dtype=np.float64)
        full[self.index] = x
        return self.space.to_values(full)


@dataclass
class ContextObjective(FreeVector):
    steps: Sequence[ReplayStep]
    space: ParameterSpace  #: with the configured boxes and starts
    free: tuple[str, ...]  #: the names CMA-ES moves, in vector order
    fixed: dict[str, Any]  #: the planner's non-tuned parameters
    cost_scaling_factor: float
    weight_v: float
    weight_w: float

    def __post_init__(self) -> None:
        self.demo = np.asarray([s.command for s in self.steps], dtype=np.float64).reshape(-1, 2)

    @property
    def start_values(self) -> dict[str, float]:
        """Every parameter of the space at its start (the free ones' vector is `start`)."""
        return {n: float(self.space.start[n]) for n in self.space.names}

    def sample_set_bound(self) -> SampleSetBound | None:
        """The loss's lower bound over sample sets (`vagn.tune.sample_sets`), when it applies."""
        return bound_for(self.steps, self.space.planner, self.fixed, self.weight_v,
                         self.weight_w)

    def commands(self, population: np.ndarray) -> np.ndarray:
        """The replayed commands, P×N×3 (vx, vy, ω)."""
        sets = [self.values(np.asarray(x)) for x in population]
        params = [{**self.fixed, **self.space.planner_params(v)} for v in sets]
        radii = [float(self.space.inflation_params(v).get("inflation_radius", 0.0)) for v in sets]
        return replay_population(self.steps, self.space.planner, params, radii,
                                 self.cost_scaling_factor)

    def losses(self, population: np.ndarray) -> np.ndarray:
        """Eq. 1 per candidate (P), with non-finite losses replaced by `PENALTY`."""
        population = np.atleast_2d(np.asarray(population, dtype=np.float64))
        cmds = self.commands(population)
        per_step = self.step_errors(cmds)
        loss = per_step.mean(axis=1) if per_step.shape[1] else np.zeros(len(population))
        return np.where(np.isfinite(loss), loss, PENALTY)

    def step_errors(self, cmds: np.ndarray) -> np.ndarray:
        """||a − f||_H per candidate and step (P×N)."""
        dv = cmds[..., 0] - self.demo[None, :, 0]
        dw = cmds[..., 2] - self.demo[None, :, 1]
        return np.asarray(np.sqrt(self.weight_v * dv * dv + self.weight_w * dw * dw))
