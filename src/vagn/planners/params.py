"""The tunable parameter space of each planner, under ROS's own names.

Each parameter records its ROS default, the search box (APPLD's by default), whether it is an
integer, where it lives on the robot (the planner's dynamic_reconfigure namespace or the local
costmap's inflation layer), and ROS's own clamping range, which the box must stay inside (a robot
clamps anything beyond it). Robot limits (accelerations, footprint, minimum velocities) are not
tuned: they come from the robot config.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from vagn.errors import VagnError

PLANNER = "planner"  #: /move_base/TrajectoryPlannerROS or /move_base/DWAPlannerROS
INFLATION = "inflation"  #: /move_base/local_costmap/<inflation plugin>


@dataclass(frozen=True)
class Parameter:
    name: str  #: ROS name
    ros_default: float
    lower: float
    upper: float
    start: float  #: the configured default (the Jackal/BARN set): CMA-ES starts here
    integer: bool
    location: str
    ros_range: tuple[float, float]

    def validate(self) -> None:
        lo, hi = self.ros_range
        if not (lo <= self.lower <= self.upper <= hi):
            raise VagnError(
                f"parameter {self.name}: bounds [{self.lower}, {self.upper}] must lie inside ROS's "
                f"range [{lo}, {hi}] (the robot clamps values beyond it)"
            )
        if not (self.lower <= self.start <= self.upper):
            raise VagnError(
                f"parameter {self.name}: start {self.start} is outside [{self.lower}, {self.upper}]"
            )


@dataclass(frozen=True)
class ParameterSpace:
    planner: str  #: "trajectory_planner" or "dwa_local_planner"
    parameters: tuple[Parameter, ...]

    @property
    def names(self) -> list[str]:
        return [p.name for p in self.parameters]

    @property
    def lower(self) -> np.ndarray:
        return np.array([p.lower for p in self.parameters])

    @property
    def upper(self) -> np.ndarray:
        return np.array([p.upper for p in self.parameters])

    @property
    def start(self) -> dict[str, float]:
        return {p.name: p.start for p in self.parameters}

    @property
    def integer_indices(self) -> list[int]:
        return [i for i, p in enumerate(self.parameters) if p.integer]

    def to_values(self, vector: np.ndarray) -> dict[str, float | int]:
        """A point of the box (in ROS units) as named values; integers rounded, all clipped."""
        out: dict[str, float | int] = {}
        for p, v in zip(self.parameters, np.clip(vector, self.lower, self.upper)):
            out[p.name] = int(round(float(v))) if p.integer else float(v)
        return out

    def with_bounds(
        self, bounds: dict[str, tuple[float, float]], start: dict[str, float] | None = None
    ) -> ParameterSpace:
        """A copy with some boxes (and starts) changed; unknown names are errors."""
        known = set(self.names)
        for name in list(bounds) + list(start or {}):
            if name not in known:
                raise VagnError(
                    f"unknown {self.planner} parameter '{name}' (tunable: {', '.join(self.names)})"
                )
        params = []
        for p in self.parameters:
            lo, hi = bounds.get(p.name, (p.lower, p.upper))
            q = replace(
                p, lower=float(lo), upper=float(hi), start=float((start or {}).get(p.name, p.start))
            )
            q.validate()
            params.append(q)
        return replace(self, parameters=tuple(params))

    def planner_params(self, values: dict[str, float | int]) -> dict[str, float | int]:
        """The values that go to the planner's namespace, with the couplings ROS needs:
        TrajectoryPlanner's min_vel_theta mirrors max_vel_theta; dwa_local_planner's
        max_vel_trans is raised to max_vel_x (its samples above max_vel_trans are dropped)."""
        out = {
            p.name: values[p.name]
            for p in self.parameters
            if p.location == PLANNER and p.name in values
        }
        if self.planner == "trajectory_planner" and "max_vel_theta" in out:
            out["min_vel_theta"] = -float(out["max_vel_theta"])
        if self.planner == "dwa_local_planner" and "max_vel_x" in out:
            out["max_vel_trans"] = float(out["max_vel_x"])
        return out

    def inflation_params(self, values: dict[str, float | int]) -> dict[str, float | int]:
        return {
            p.name: values[p.name]
            for p in self.parameters
            if p.location == INFLATION and p.name in values
        }


def _p(
    name: str,
    default: float,
    lo: float,
    hi: float,
    start: float,
    integer: bool = False,
    location: str = PLANNER,
    ros_range: tuple[float, float] = (0.0, 20.0),
) -> Parameter:
    p = Parameter(name, default, lo, hi, start, integer, location, ros_range)
    p.validate()
    return p


# APPLD's box and defaults (0.5, 1.57, 6, 20, 0.1, 0.75, 1.0, 0.3); ranges from BaseLocalPlanner.cfg.
# occdist_scale starts at ROS's default 0.01 rather than 0: at 0 the trajectory score ignores the
# inflated costs, so inflation_radius no longer shapes the command and tuning would report an
# arbitrary radius; from 0.01 up, a context that wants no berth gets a radius of 0 instead.
# TrajectoryPlanner's vtheta_samples starts at 4: its phase F samples th_min + i·dth for
# i < vtheta_samples − 1 (never th_max), so with 3 a robot driving straight is offered only
# ω = th_min and the window's middle, 0: it cannot turn toward +ω without stopping to rotate
# in place. Eq. 1 may pick 3 on a straight context (it did for GO on the default demo) and the
# set then fails at the first left corner (VAGN-oracle on l_course, 7 of 10 stuck there).
# dwa_local_planner samples both ends of its window and keeps 3.
TRAJECTORY_PLANNER = ParameterSpace(
    "trajectory_planner",
    (
        _p("max_vel_x", 0.55, 0.2, 2.0, 0.5),
        _p("max_vel_theta", 1.0, 0.7, 2.2, 1.57),
        _p("vx_samples", 20, 3, 20, 6, integer=True, ros_range=(1, 300)),
        _p("vtheta_samples", 20, 4, 60, 20, integer=True, ros_range=(1, 300)),
        _p("occdist_scale", 0.01, 0.01, 1.0, 0.1, ros_range=(0.0, 5.0)),
        _p("path_distance_bias", 0.6, 0.0, 1.0, 0.75, ros_range=(0.0, 5.0)),
        _p("goal_distance_bias", 0.8, 0.0, 1.0, 1.0, ros_range=(0.0, 5.0)),
        _p("inflation_radius", 0.55, 0.0, 0.5, 0.3, location=INFLATION, ros_range=(0.0, 50.0)),
    ),
)

# the same box under DWAPlannerROS's names (vth_samples; DWAPlanner.cfg has no upper limits)
DWA_LOCAL_PLANNER = ParameterSpace(
    "dwa_local_planner",
    (
        _p("max_vel_x", 0.55, 0.2, 2.0, 0.5, ros_range=(-1e9, 1e9)),
        _p("max_vel_theta", 1.0, 0.7, 2.2, 1.57, ros_range=(0.0, 1e9)),
        _p("vx_samples", 3, 3, 20, 6, integer=True, ros_range=(1, 1e9)),
        _p("vth_samples", 20, 3, 60, 20, integer=True, ros_range=(1, 1e9)),
        _p("occdist_scale", 0.01, 0.01, 1.0, 0.1, ros_range=(0.0, 1e9)),
        _p("path_distance_bias", 0.6, 0.0, 1.0, 0.75, ros_range=(0.0, 1e9)),
        _p("goal_distance_bias", 0.8, 0.0, 1.0, 1.0, ros_range=(0.0, 1e9)),
        _p("inflation_radius", 0.55, 0.0, 0.5, 0.3, location=INFLATION, ros_range=(0.0, 50.0)),
    ),
)

SPACES = {s.planner: s for s in (TRAJECTORY_PLANNER, DWA_LOCAL_PLANNER)}


def space_for(planner: str) -> ParameterSpace:
    if planner not in SPACES:
        raise VagnError(f"unknown planner '{planner}' (one of {', '.join(SPACES)})")
    return SPACES[planner]
