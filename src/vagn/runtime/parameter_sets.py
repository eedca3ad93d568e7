"""The records the bundle, its README and the robot node's switcher share: a parameter set as
the robot's dynamic_reconfigure servers receive it, and a value `vagn export` had to clamp.

They live here, below `vagn.runtime.bundle` and `vagn.runtime.bundle_readme`, so that the bundle
can render its README and the switcher can hold sets without any module importing back up.
"""

from __future__ import annotations

from typing import Any, Dict, NamedTuple

from vagn.runtime.library_file import Number


class Clamp(NamedTuple):
    set: str  #: "default", a context name or "base"
    parameter: str
    value: Any
    clamped_to: Any
    limit: str  #: which limit: robot.max_vel_x_mps, or the server's range

    def describe(self) -> str:
        return (f"{self.set}: {self.parameter} {self.value:g} → {self.clamped_to:g} "
                f"({self.limit})")


class ParameterSet(NamedTuple):
    """One set as the robot's servers receive it."""

    planner: Dict[str, Number]
    inflation: Dict[str, Number]
