"""`vagn plan-case`: golden lines in, ROS's answers out; bad cases are exit 2 naming the key."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import pytest

from tests.conftest import run_vagn
from tests.planners.golden import golden_cases


def write(path: Path, cases: list[Any]) -> Path:
    path.write_text("\n".join(json.dumps(c) for c in cases) + "\n")
    return path


def test_golden_lines_reproduce_ros(tmp_path: Path) -> None:
    golden = golden_cases("trajectory_planner")[:3]
    r = run_vagn("plan-case", write(tmp_path / "c.jsonl", [g["case"] for g in golden]))
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    assert len(lines) == 3
    for line, g in zip(lines, golden):
        out = json.loads(line)
        assert out["ok"] == g["expected"]["ok"]
        assert out["cmd"] == pytest.approx(g["expected"]["cmd"], abs=1e-12)
        assert out["best"]["cost"] == pytest.approx(g["expected"]["best"]["cost"])
        costs = [t["cost"] for t in out["trajectories"]]
        assert costs == pytest.approx([t[3] for t in g["expected"]["trajectories"]])
        best = out["trajectories"][out["best"]["index"]]
        assert set(best["critics"]) == {"path_dist", "goal_dist", "occ"}
    r = run_vagn("plan-case", write(tmp_path / "g.jsonl", golden[:1]), "--no-trajectories")
    assert r.returncode == 0 and "trajectories" not in json.loads(r.stdout)


def broken(edit: Any) -> dict[str, Any]:
    case = copy.deepcopy(golden_cases("trajectory_planner")[0]["case"])
    edit(case)
    return case


@pytest.mark.parametrize(
    ("edit", "fragment"),
    [
        (lambda c: c.pop("costmap"), "missing key 'costmap'"),
        (lambda c: c["costmap"].pop("resolution"), "'costmap.resolution'"),
        (lambda c: c.update(pose=[0, "x", 0]), "'pose[1]' must be a number"),
        (lambda c: c["costmap"].update(lethal_cells=[[500, 1]]), "'costmap.lethal_cells[0]'"),
        (lambda c: c.update(planner="teb_local_planner"), "unknown planner"),
        (
            lambda c: c["params"].update(max_vel_xx=1),
            "unknown TrajectoryPlannerROS parameter 'max_vel_xx'",
        ),
    ],
)
def test_bad_cases(tmp_path: Path, edit: Any, fragment: str) -> None:
    path = write(
        tmp_path / "bad.jsonl", [golden_cases("trajectory_planner")[1]["case"], broken(edit)]
    )
    r = run_vagn("plan-case", path)
    assert r.returncode == 2, r.stderr
    err = r.stderr.strip()
    assert "Traceback" not in err and "\n" not in err and fragment in err, err
    assert "bad.jsonl:2" in err
    assert r.stdout == ""  # every case is checked before the first answer


def test_not_json(tmp_path: Path) -> None:
    (tmp_path / "x.jsonl").write_text("{not json\n")
    r = run_vagn("plan-case", tmp_path / "x.jsonl")
    assert r.returncode == 2 and "x.jsonl:1: not valid JSON" in r.stderr
    assert run_vagn("plan-case", tmp_path / "missing.jsonl").returncode == 2
