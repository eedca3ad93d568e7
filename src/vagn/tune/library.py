"""`library.yaml`: the parameter library (θ*_k per context) that `vagn tune` writes.

The planner, the tuned parameters' names and where each lives on the robot (the planner's
namespace or the local costmap's inflation layer), the planner's fixed parameters, the default
set, and one set per context with its fit statistics — all under the real ROS names. Loading
validates names and values against the planner's parameter space.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from vagn.atomic import write_text
from vagn.config import read_yaml
from vagn.errors import VagnError
from vagn.planners.params import INFLATION, ParameterSpace, space_for

FORMAT_VERSION = 1
NAMESPACES = {"trajectory_planner": "TrajectoryPlannerROS", "dwa_local_planner": "DWAPlannerROS"}


@dataclass(frozen=True)
class ContextEntry:
    parameters: dict[str, float | int]
    fit: dict[str, Any] = field(default_factory=dict)
    fallback: bool = False  #: True: too few steps, the default set is used


@dataclass(frozen=True)
class Library:
    planner: str
    names: tuple[str, ...]
    default: dict[str, float | int]
    contexts: dict[str, ContextEntry]
    fixed: dict[str, Any] = field(default_factory=dict)
    bounds: dict[str, tuple[float, float]] = field(default_factory=dict)
    inflation_layer: str = "inflater_layer"
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def space(self) -> ParameterSpace:
        return space_for(self.planner)

    def values(self, context: str | None) -> dict[str, float | int]:
        """The set for a context (None: the default set)."""
        if context is None:
            return dict(self.default)
        if context not in self.contexts:
            raise VagnError(f"library has no context '{context}' "
                            f"(it has: {', '.join(self.contexts)})")
        return dict(self.contexts[context].parameters)

    def to_dict(self) -> dict[str, Any]:
        space = self.space
        where = {p.name: (f"local_costmap/{self.inflation_layer}" if p.location == INFLATION
                          else NAMESPACES[self.planner]) for p in space.parameters}
        return {
            "format_version": FORMAT_VERSION,
            "planner": self.planner,
            "parameters": list(self.names),
            "namespaces": {n: where[n] for n in self.names},
            "bounds": {n: list(self.bounds[n]) for n in self.names if n in self.bounds},
            "fixed": dict(self.fixed),
            "default": _plain(self.default),
            "contexts": {
                name: {"parameters": _plain(e.parameters), "fallback": e.fallback,
                       "fit": _plain(e.fit)}
                for name, e in self.contexts.items()
            },
            **({"meta": _plain(self.meta)} if self.meta else {}),
        }

    def write(self, path: Path) -> None:
        write_text(path, yaml.safe_dump(self.to_dict(), sort_keys=False))

    @classmethod
    def load(cls, path: str | Path) -> Library:
        path = Path(path)
        data = read_yaml(path, "library")
        return cls.from_dict(data, where=str(path))

    @classmethod
    def from_dict(cls, data: Any, where: str = "<library>") -> Library:
        def fail(msg: str) -> VagnError:
            return VagnError(f"{where}: {msg}")

        if not isinstance(data, dict):
            raise fail("the top level must be a mapping")
        for key in ("format_version", "planner", "parameters", "default", "contexts"):
            if key not in data:
                raise fail(f"missing key '{key}'")
        if data["format_version"] != FORMAT_VERSION:
            raise fail(f"format_version {data['format_version']!r} is not supported")
        try:
            space = space_for(str(data["planner"]))
        except VagnError as err:
            raise fail(err.message) from None
        names = data["parameters"]
        if not isinstance(names, list) or not names:
            raise fail("'parameters' must be a non-empty list")
        unknown = sorted(set(names) - set(space.names))
        if unknown:
            raise fail(f"unknown {space.planner} parameter '{unknown[0]}'")
        bounds = {n: (float(b[0]), float(b[1])) for n, b in (data.get("bounds") or {}).items()}
        box = space.with_bounds({n: b for n, b in bounds.items() if n in space.names})

        def check(values: Any, label: str) -> dict[str, float | int]:
            if not isinstance(values, dict) or set(values) != set(names):
                raise fail(f"'{label}' must give exactly the parameters {names}")
            out: dict[str, float | int] = {}
            for p in box.parameters:
                if p.name not in values:
                    continue
                v = values[p.name]
                if isinstance(v, bool) or not isinstance(v, (int, float)):
                    raise fail(f"'{label}.{p.name}' must be a number, got {v!r}")
                if p.integer and float(v) != int(v):
                    raise fail(f"'{label}.{p.name}' must be an integer, got {v!r}")
                if not (p.lower - 1e-9 <= v <= p.upper + 1e-9):
                    raise fail(f"'{label}.{p.name}' = {v} lies outside [{p.lower}, {p.upper}]")
                out[p.name] = int(v) if p.integer else float(v)
            return out

        contexts = data["contexts"]
        if not isinstance(contexts, dict) or not contexts:
            raise fail("'contexts' must be a non-empty mapping")
        entries = {}
        for name, entry in contexts.items():
            if not isinstance(entry, dict) or "parameters" not in entry:
                raise fail(f"'contexts.{name}' needs 'parameters'")
            entries[str(name)] = ContextEntry(check(entry["parameters"], f"contexts.{name}"),
                                              dict(entry.get("fit") or {}),
                                              bool(entry.get("fallback", False)))
        namespaces = data.get("namespaces") or {}
        layer = next((v.split("/", 1)[1] for v in namespaces.values()
                      if isinstance(v, str) and v.startswith("local_costmap/")), "inflater_layer")
        return cls(space.planner, tuple(names), check(data["default"], "default"), entries,
                   dict(data.get("fixed") or {}), bounds, layer, dict(data.get("meta") or {}))


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if hasattr(value, "item"):  # numpy scalars
        return value.item()
    return value
