"""The dynamic_reconfigure descriptions of the servers the robot node talks to.

move_base runs one dynamic_reconfigure server per plugin: the local planner's
(`/move_base/TrajectoryPlannerROS` from `base_local_planner/cfg/BaseLocalPlanner.cfg`,
`/move_base/DWAPlannerROS` from `dwa_local_planner/cfg/DWAPlanner.cfg`) and the local costmap's
inflation layer (`/move_base/local_costmap/<plugin name>` from `costmap_2d/cfg/InflationPlugin.cfg`).
Each server clamps every value it receives to its description's range and refuses unknown names.

These tables give those descriptions — the real names, types, defaults and ranges of ROS Noetic
(see docs/trajectory_planner.md §1 and docs/dwa_local_planner.md §1.1) — so that `vagn export`
clamps as the robot would, `vagn bundle-check` refuses names the robot does not know, and tests
can stand up servers that behave like move_base's (`reconfigure_type` builds the object that
`dynamic_reconfigure.server.Server` reads in place of a catkin-generated config module).
"""

from __future__ import annotations

import math
from typing import Any, Dict, List, NamedTuple, Tuple

INF = float("inf")
INT_MIN, INT_MAX = -2147483648, 2147483647  #: dynamic_reconfigure's int_t range when none is given


class CfgParam(NamedTuple):
    name: str
    type: str  #: "double", "int", "bool" or "str" (dynamic_reconfigure's type names)
    default: Any
    min: Any
    max: Any


def _d(name: str, default: float, lo: float = -INF, hi: float = INF) -> CfgParam:
    return CfgParam(name, "double", float(default), float(lo), float(hi))


def _i(name: str, default: int, lo: int = INT_MIN, hi: int = INT_MAX) -> CfgParam:
    return CfgParam(name, "int", int(default), int(lo), int(hi))


def _b(name: str, default: bool) -> CfgParam:
    return CfgParam(name, "bool", bool(default), False, True)


def _s(name: str, default: str) -> CfgParam:
    return CfgParam(name, "str", default, "", "")


#: base_local_planner/cfg/BaseLocalPlanner.cfg (TrajectoryPlannerROS), Noetic
BASE_LOCAL_PLANNER = (
    _d("acc_lim_x", 2.5, 0, 20), _d("acc_lim_y", 2.5, 0, 20), _d("acc_lim_theta", 3.2, 0, 20),
    _d("max_vel_x", 0.55, 0, 20), _d("min_vel_x", 0.0, 0, 20),
    _d("max_vel_theta", 1.0, 0, 20), _d("min_vel_theta", -1.0, -20, 0),
    _d("min_in_place_vel_theta", 0.4, 0, 20),
    _d("sim_time", 1.7, 0, 10), _d("sim_granularity", 0.025, 0, 5),
    _d("angular_sim_granularity", 0.025, 0, math.pi / 2),
    _d("path_distance_bias", 0.6, 0, 5), _d("goal_distance_bias", 0.8, 0, 5),
    _d("occdist_scale", 0.01, 0, 5),
    _d("oscillation_reset_dist", 0.05, 0, 5), _d("escape_reset_dist", 0.10, 0, 5),
    _d("escape_reset_theta", math.pi / 2, 0, 5),
    _i("vx_samples", 20, 1, 300), _i("vtheta_samples", 20, 1, 300),
    _d("heading_lookahead", 0.325, 0, 5),
    _b("holonomic_robot", True),
    _d("escape_vel", -0.1, -2, 2),
    _b("dwa", False),
    _b("heading_scoring", False), _d("heading_scoring_timestep", 0.1, 0, 1),
    _b("simple_attractor", False),
    _s("y_vels", "-0.3,-0.1,0.1,-0.3"),
    _b("restore_defaults", False),
)

#: dwa_local_planner/cfg/DWAPlanner.cfg with base_local_planner's generic limits, Noetic
DWA_PLANNER = (
    _d("max_vel_trans", 0.55, 0), _d("min_vel_trans", 0.1, 0),
    _d("max_vel_x", 0.55), _d("min_vel_x", 0.0),
    _d("max_vel_y", 0.1), _d("min_vel_y", -0.1),
    _d("max_vel_theta", 1.0, 0), _d("min_vel_theta", 0.4, 0),
    _d("acc_lim_x", 2.5, 0, 20), _d("acc_lim_y", 2.5, 0, 20), _d("acc_lim_theta", 3.2, 0, 20),
    _d("acc_lim_trans", 0.1, 0),
    _b("prune_plan", False),
    _d("xy_goal_tolerance", 0.1), _d("yaw_goal_tolerance", 0.1),
    _d("trans_stopped_vel", 0.1), _d("theta_stopped_vel", 0.1),
    _d("sim_time", 1.7, 0), _d("sim_granularity", 0.025, 0), _d("angular_sim_granularity", 0.1, 0),
    _d("path_distance_bias", 0.6, 0), _d("goal_distance_bias", 0.8, 0),
    _d("occdist_scale", 0.01, 0), _d("twirling_scale", 0.0, 0),
    _d("stop_time_buffer", 0.2, 0),
    _d("oscillation_reset_dist", 0.05, 0), _d("oscillation_reset_angle", 0.2, 0),
    _d("forward_point_distance", 0.325),
    _d("scaling_speed", 0.25, 0), _d("max_scaling_factor", 0.2, 0),
    _i("vx_samples", 3, 1), _i("vy_samples", 10, 1), _i("vth_samples", 20, 1),
    _b("use_dwa", True),
    _b("restore_defaults", False),
)

#: costmap_2d/cfg/InflationPlugin.cfg, Noetic
INFLATION_PLUGIN = (
    _b("enabled", True),
    _d("cost_scaling_factor", 10.0, 0, 100),
    _d("inflation_radius", 0.55, 0, 50),
    _b("inflate_unknown", False),
)

#: the planner's dynamic_reconfigure namespace under move_base, per vagn planner name
PLANNER_NAMESPACES = {"trajectory_planner": "TrajectoryPlannerROS",
                      "dwa_local_planner": "DWAPlannerROS"}
PLANNER_TABLES = {"trajectory_planner": BASE_LOCAL_PLANNER, "dwa_local_planner": DWA_PLANNER}


def table(params: Tuple[CfgParam, ...]) -> Dict[str, CfgParam]:
    return {p.name: p for p in params}


def planner_table(planner: str) -> Dict[str, CfgParam]:
    return table(PLANNER_TABLES[planner])


def inflation_table() -> Dict[str, CfgParam]:
    return table(INFLATION_PLUGIN)


def clamp(param: CfgParam, value: Any) -> Any:
    """The value as the server holds it: cast to the parameter's type, clamped to its range."""
    if param.type == "double":
        return min(max(float(value), param.min), param.max)
    if param.type == "int":
        return int(min(max(int(value), param.min), param.max))
    if param.type == "bool":
        return bool(value)
    return str(value)


def type_matches(param: CfgParam, value: Any) -> bool:
    """Whether a YAML value fits the parameter's type (ints are accepted for doubles)."""
    if param.type == "bool":
        return isinstance(value, bool)
    if param.type == "str":
        return isinstance(value, str)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    return param.type == "double" or float(value) == int(value)


class ReconfigureType:
    """What `dynamic_reconfigure.server.Server` reads from a generated `<Name>Config` module:
    `config_description`, `defaults`, `min`, `max`, `level`, `type` and `all_level`."""

    def __init__(self, name: str, params: Tuple[CfgParam, ...]) -> None:
        described: List[Dict[str, Any]] = []
        for p in params:
            described.append({"name": p.name, "type": p.type, "default": p.default,
                              "level": 0, "description": p.name, "min": p.min, "max": p.max,
                              "edit_method": ""})
        self.name = name
        self.config_description = {"name": "Default", "type": "", "state": True,
                                   "cstate": "true", "id": 0, "parent": 0,
                                   "parameters": described, "groups": []}
        self.defaults = {p.name: p.default for p in params}
        self.min = {p.name: p.min for p in params}
        self.max = {p.name: p.max for p in params}
        self.level = {p.name: 0 for p in params}
        self.type = {p.name: p.type for p in params}
        self.all_level = 0


def reconfigure_type(kind: str) -> ReconfigureType:
    """`kind`: "trajectory_planner", "dwa_local_planner" or "inflation"."""
    if kind == "inflation":
        return ReconfigureType("InflationPlugin", INFLATION_PLUGIN)
    names = {"trajectory_planner": "BaseLocalPlanner", "dwa_local_planner": "DWAPlanner"}
    return ReconfigureType(names[kind], PLANNER_TABLES[kind])
