"""What a planner model answers for one planning situation (the `vagn plan-case` result)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


@dataclass
class ScoredSample:
    """One sampled trajectory in ROS's evaluation order: the sample (vx, vy, vth) and its cost
    (negative: invalid, with the planner's code), plus each critic's raw value and scale."""

    vx: float
    vy: float
    vth: float
    cost: float
    critics: dict[str, tuple[float, float]] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {
            "vx": self.vx,
            "vy": self.vy,
            "vth": self.vth,
            "cost": self.cost,
            "critics": {
                k: {"raw": raw, "scale": scale} for k, (raw, scale) in self.critics.items()
            },
        }


@dataclass
class PlanResult:
    ok: bool
    cmd: tuple[float, float, float]  #: exactly what ROS would publish (zeros when none is valid)
    best_cost: float
    best_index: int  #: index into `trajectories` (−1 when none)
    trajectories: list[ScoredSample] = field(default_factory=list)

    def to_json(self, with_trajectories: bool = True) -> dict[str, Any]:
        out: dict[str, Any] = {
            "ok": self.ok,
            "cmd": {"vx": self.cmd[0], "vy": self.cmd[1], "vth": self.cmd[2]},
            "best": {"cost": self.best_cost, "index": self.best_index},
        }
        if with_trajectories:
            out["trajectories"] = [t.to_json() for t in self.trajectories]
        return out
