"""The robot's reader of `library.yaml` (the parameter library `vagn tune` writes).

`vagn.tune.library` owns the format and validates it against the tuning parameter space, but it
imports the planner models (numba, training code) and needs Python 3.10+. This is the small
validating reader the runtime uses instead: the same keys and checks of names and types against
the dynamic_reconfigure descriptions of the robot (`ros_params`), no tuning boxes. The tests check
that both readers agree on libraries that `vagn tune` writes.

It also applies the couplings ROS needs when a set is sent (`planner_values`), exactly as
`vagn.planners.params.ParameterSpace.planner_params` does for the replay: TrajectoryPlanner's
min_vel_theta mirrors max_vel_theta, dwa_local_planner's max_vel_trans follows max_vel_x.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, List, Optional, Union

import yaml

from vagn.errors import VagnError
from vagn.runtime.ros_params import (
    PLANNER_NAMESPACES,
    CfgParam,
    inflation_table,
    planner_table,
    type_matches,
)

FORMAT_VERSION = 1  #: the library format this reader knows (vagn.tune.library.FORMAT_VERSION)
INFLATION_PREFIX = "local_costmap/"

Number = Union[int, float]


class RuntimeLibrary:
    """A validated library: the planner, the tuned names and where each lives, the sets."""

    def __init__(self, planner: str, names: List[str], locations: Dict[str, str],
                 inflation_layer: str, default: Dict[str, Number],
                 contexts: Dict[str, Dict[str, Number]], fallback: Dict[str, bool],
                 fits: Dict[str, Dict[str, Any]], fixed: Dict[str, Any]) -> None:
        self.planner = planner
        self.namespace = PLANNER_NAMESPACES[planner]
        self.names = names
        self.locations = locations  #: name → "planner" or "inflation"
        self.inflation_layer = inflation_layer
        self.default = default
        self.contexts = contexts
        self.fallback = fallback  #: context → True when it keeps the default set (too few steps)
        self.fits = fits
        self.fixed = fixed

    @property
    def context_names(self) -> List[str]:
        return list(self.contexts)

    def values(self, context: Optional[str]) -> Dict[str, Number]:
        """The tuned values of a context's set (None: the default set)."""
        if context is None:
            return dict(self.default)
        if context not in self.contexts:
            raise VagnError(f"library has no context '{context}' "
                            f"(it has: {', '.join(self.contexts)})")
        return dict(self.contexts[context])

    def planner_values(self, values: Dict[str, Number]) -> Dict[str, Number]:
        """The values for the planner's namespace, with ROS's couplings added."""
        out = {n: v for n, v in values.items() if self.locations.get(n) == "planner"}
        if self.planner == "trajectory_planner" and "max_vel_theta" in out:
            out["min_vel_theta"] = -float(out["max_vel_theta"])
        if self.planner == "dwa_local_planner" and "max_vel_x" in out:
            out["max_vel_trans"] = float(out["max_vel_x"])
        return out

    def inflation_values(self, values: Dict[str, Number]) -> Dict[str, Number]:
        return {n: v for n, v in values.items() if self.locations.get(n) == "inflation"}

    def cfg(self, name: str) -> CfgParam:
        """The dynamic_reconfigure description of a tuned (or coupled) name."""
        if self.locations.get(name) == "inflation":
            return inflation_table()[name]
        return planner_table(self.planner)[name]


def load_library(path: Union[str, Path]) -> RuntimeLibrary:
    path = Path(path)
    if not path.is_file():
        raise VagnError(f"library not found: {path}")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        raise VagnError(f"{path}: not valid YAML ({str(err).splitlines()[0]})") from None
    return library_from_dict(data, str(path))


def library_from_dict(data: Any, where: str = "<library>") -> RuntimeLibrary:
    def fail(msg: str) -> VagnError:
        return VagnError(f"{where}: {msg}")

    if not isinstance(data, dict):
        raise fail("the top level must be a mapping")
    for key in ("format_version", "planner", "parameters", "default", "contexts"):
        if key not in data:
            raise fail(f"missing key '{key}'")
    if data["format_version"] != FORMAT_VERSION:
        raise fail(f"format_version {data['format_version']!r} is not supported")
    planner = data["planner"]
    if planner not in PLANNER_NAMESPACES:
        raise fail(f"unknown planner '{planner}' (one of {', '.join(PLANNER_NAMESPACES)})")
    names = data["parameters"]
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise fail("'parameters' must be a non-empty list of names")
    planner_cfg, inflation_cfg = planner_table(planner), inflation_table()
    namespaces = data.get("namespaces") or {}
    if not isinstance(namespaces, dict):
        raise fail("'namespaces' must be a mapping")
    layers = {v[len(INFLATION_PREFIX):] for v in namespaces.values()
              if isinstance(v, str) and v.startswith(INFLATION_PREFIX)}
    if len(layers) > 1:
        raise fail(f"more than one inflation layer in 'namespaces': {sorted(layers)}")
    layer = layers.pop() if layers else "inflater_layer"
    locations: Dict[str, str] = {}
    for name in names:
        given = namespaces.get(name)
        if name in inflation_cfg and (given is None or given == INFLATION_PREFIX + layer):
            locations[name] = "inflation"
        elif name in planner_cfg and (given is None or given == PLANNER_NAMESPACES[planner]):
            locations[name] = "planner"
        elif given is not None and (name in inflation_cfg or name in planner_cfg):
            raise fail(f"parameter '{name}' does not live in namespace '{given}'")
        else:
            raise fail(f"unknown {planner} parameter '{name}'")

    def check(values: Any, label: str) -> Dict[str, Number]:
        if not isinstance(values, dict) or set(values) != set(names):
            raise fail(f"'{label}' must give exactly the parameters {names}")
        out: Dict[str, Number] = {}
        for name in names:
            v = values[name]
            param = inflation_cfg[name] if locations[name] == "inflation" else planner_cfg[name]
            if not type_matches(param, v) or param.type not in ("int", "double"):
                raise fail(f"'{label}.{name}' must be {'an integer' if param.type == 'int' else 'a number'}, got {v!r}")
            out[name] = int(v) if param.type == "int" else float(v)
        return out

    contexts = data["contexts"]
    if not isinstance(contexts, dict) or not contexts:
        raise fail("'contexts' must be a non-empty mapping")
    sets: Dict[str, Dict[str, Number]] = {}
    fallback: Dict[str, bool] = {}
    fits: Dict[str, Dict[str, Any]] = {}
    for name, entry in contexts.items():
        if not isinstance(entry, dict) or "parameters" not in entry:
            raise fail(f"'contexts.{name}' needs 'parameters'")
        sets[str(name)] = check(entry["parameters"], f"contexts.{name}")
        fallback[str(name)] = bool(entry.get("fallback", False))
        fit = entry.get("fit") or {}
        fits[str(name)] = dict(fit) if isinstance(fit, dict) else {}
    fixed = data.get("fixed") or {}
    if not isinstance(fixed, dict):
        raise fail("'fixed' must be a mapping")
    return RuntimeLibrary(planner, list(names), locations, layer, check(data["default"], "default"),
                          sets, fallback, fits, dict(fixed))
