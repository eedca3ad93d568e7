"""Loading ROS's own answers (tests/data/planner_golden, see its README) and comparing a
PlanResult to them."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from vagn.planners.result import PlanResult

#: ROS Noetic's answers, kept in the repository beside the tests (found from this file, not the
#: working directory)
GOLDEN = Path(__file__).resolve().parents[1] / "data" / "planner_golden"


def golden_cases(planner: str) -> list[dict[str, Any]]:
    path = GOLDEN / f"{planner}.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def mismatch(result: PlanResult, expected: dict[str, Any]) -> str | None:
    """None when the result is ROS's; otherwise what differs."""
    if result.ok != expected["ok"]:
        return f"ok {result.ok} != {expected['ok']}"
    for i, key in enumerate(("vx", "vy", "vth")):
        if abs(result.cmd[i] - expected["cmd"][key]) > 1e-9:
            return f"cmd.{key} {result.cmd[i]!r} != {expected['cmd'][key]!r}"
    want = expected["best"]["cost"]
    if abs(result.best_cost - want) > 1e-6 * max(1.0, abs(want)):
        return f"best cost {result.best_cost!r} != {want!r}"
    if "trajectories" in expected:
        rows = expected["trajectories"]
        if len(rows) != len(result.trajectories):
            return f"{len(result.trajectories)} trajectories != {len(rows)}"
        for i, (got, (vx, vy, vth, cost)) in enumerate(zip(result.trajectories, rows)):
            if max(abs(got.vx - vx), abs(got.vy - vy), abs(got.vth - vth)) > 1e-9:
                return f"trajectory {i}: sample {(got.vx, got.vy, got.vth)} != {(vx, vy, vth)}"
            if abs(got.cost - cost) > 1e-6 * max(1.0, abs(cost)):
                return f"trajectory {i}: cost {got.cost!r} != {cost!r}"
    return None
