"""The evaluated methods as closed-loop controllers (Section IV-A of the paper, plus two
diagnostic rows):

| method       | what drives the planner / the robot                                          |
|--------------|------------------------------------------------------------------------------|
| DWA          | the planner with the configured default set (the Jackal/BARN set), fixed      |
| E2E-G/V/VG   | behaviour-cloned networks (`vagn.eval.baselines`) → (v, ω) directly          |
| VAGN-V/VG    | the planner with the bundle's sets, switched by the bundle's V / VG predictor |
| single-theta | the planner with one set tuned on the whole demonstration (APPLD's baseline) |
| VAGN-oracle  | the planner with the bundle's sets, switched by the ground-truth context      |
| …-eq1        | VAGN-V, VAGN-VG, VAGN-oracle with the Eq. 1 library's bundle (before the      |
|              | closed-loop refinement, `vagn.tune.refine`): the same predictor, other sets   |
| …-single     | VAGN-V, VAGN-VG with the paper's single-frame predictors (`memory_m: 0`): the |
|              | same sets, a predictor without the frame from a metre back                    |

The VAGN methods are driven from the exported bundle (`vagn.runtime.bundle`) through the same
runtime predictor and policy the robot's node runs (`vagn.runtime.predictor`), at the
predictor's rate (`context.rate_hz`, the paper's 5 Hz).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from vagn.config import Config
from vagn.eval.baselines import EndToEndPolicy
from vagn.eval.closed_loop import (
    DEFAULT_SET,
    PlannerController,
    PlanTracker,
    dwa_controller,
    fixed_controller,
    oracle_controller,
)
from vagn.runtime.bundle import Bundle
from vagn.runtime.predictor import ContextPredictor, PolicySettings
from vagn.sim.course import Course
from vagn.sim.world import Observation

METHODS = ("DWA", "E2E-G", "E2E-V", "E2E-VG", "VAGN-V", "VAGN-VG", "single-theta",
           "VAGN-oracle")
#: the VAGN rows with the Eq. 1 library, beside the refined one's (`--bundle-vg-eq1`, ...)
EQ1_METHODS = ("VAGN-V-eq1", "VAGN-VG-eq1", "VAGN-oracle-eq1")
#: the VAGN rows with the paper's single-frame predictors (`context.memory_m: 0`), beside the
#: memory predictors' (`--bundle-vg-single`, ...)
SINGLE_FRAME_METHODS = ("VAGN-V-single", "VAGN-VG-single")
ALL_METHODS = METHODS + EQ1_METHODS + SINGLE_FRAME_METHODS


class PredictorChoice:
    """choose(): the runtime context predictor on the camera frame (and scan), as on the
    robot. Built lazily from the model file, so the controller pickles to worker processes."""

    def __init__(self, model_file: Path, policy: PolicySettings) -> None:
        self.model_file = Path(model_file)
        self.policy = policy
        self._predictor: ContextPredictor | None = None
        self._active: str | None = None
        self._travelled_m = 0.0
        self._last_xy: tuple[float, float] | None = None

    def __getstate__(self) -> dict[str, Any]:
        return {"model_file": self.model_file, "policy": self.policy}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(state["model_file"], state["policy"])  # type: ignore[misc]

    def reset(self, seed: int) -> None:
        if self._predictor is not None:
            self._predictor.reset()
        self._active = None
        self._travelled_m, self._last_xy = 0.0, None

    def track(self, observation: Observation) -> None:
        """Every planning step: the distance travelled, as the robot's odometry integrates it
        (a memory model's past frame is found by it). The simulator's pose is its odometry
        when drift is off (the default); with drift on its distance scale errs by ~2 %."""
        xy = (float(observation.state.x_m), float(observation.state.y_m))
        if self._last_xy is not None:
            self._travelled_m += float(np.hypot(xy[0] - self._last_xy[0],
                                                xy[1] - self._last_xy[1]))
        self._last_xy = xy

    def __call__(self, observation: Observation, sim_time_s: float) -> str | None:
        if self._predictor is None:
            self._predictor = ContextPredictor(str(self.model_file), self.policy)
        if observation.image is None:  # no camera frame on this step: nothing new to judge
            return self._active
        scan = observation.scan_ranges_m if self._predictor.needs_scan else None
        decision = self._predictor.update(observation.image, "rgb8", sim_time_s, scan,
                                          travelled_m=self._travelled_m)
        self._active = decision.context
        return self._active


class EndToEndController:
    """An end-to-end baseline driving the robot directly; the local goal is taken from the
    global plan as `vagn ingest` computes it for training."""

    def __init__(self, policy: EndToEndPolicy, config: Config) -> None:
        self.policy = policy
        self.name = policy.method
        self.needs_images = policy.network.uses_image
        self.active_set = policy.method
        self._lookahead_m = config.ingest.local_goal_lookahead_m
        self._tracker = PlanTracker(config.local_costmap.plan_clip_radius_m)
        self._image: np.ndarray | None = None

    def reset(self, trial_seed: int) -> None:
        self._tracker.reset()
        self._image = None

    def command(self, observation: Observation, sim_time_s: float,
                plan: np.ndarray) -> tuple[float, float]:
        pose = observation.pose
        self._tracker.update(plan, float(pose[0]), float(pose[1]))
        goal = self._tracker.local_goal(pose, self._lookahead_m)
        if observation.image is not None:
            self._image = observation.image
        return self.policy.command(self._image, observation.scan_ranges_m, goal)


def bundle_sets(bundle: Bundle, controller_space_names: tuple[str, ...]) -> dict[str, dict[str,
                                                                                         Any]]:
    """The bundle's parameter sets as {set name: {ROS name: value}} for a PlannerController
    (the default set under DEFAULT_SET)."""
    out = {}
    for name, pset in bundle.sets.items():
        values = {**pset.planner, **pset.inflation}
        out[DEFAULT_SET if name is None else name] = {
            k: v for k, v in values.items()
            if k in controller_space_names or k == "cost_scaling_factor"}
    return out


def vagn_controller(config: Config, bundle: Bundle, model_file: Path, name: str) -> PlannerController:
    """VAGN-V / VAGN-VG: the bundle's sets switched by its predictor, at the policy's rate."""
    policy = bundle.settings.policy  # the bundle's, as the robot's node reads it
    probe = PlannerController(config)
    sets = bundle_sets(bundle, tuple(probe.space.names))
    return PlannerController(config, sets, PredictorChoice(model_file, policy),
                             choose_rate_hz=policy.rate_hz, needs_images=True, name=name)


def oracle(config: Config, bundle: Bundle, course: Course,
           name: str = "VAGN-oracle") -> PlannerController:
    probe = PlannerController(config)
    return oracle_controller(config, bundle_sets(bundle, tuple(probe.space.names)), course,
                             name=name)


def dwa(config: Config) -> PlannerController:
    return dwa_controller(config, name="DWA")


def single_theta(config: Config, parameters: Mapping[str, Any]) -> PlannerController:
    return fixed_controller(config, parameters, name="single-theta")
