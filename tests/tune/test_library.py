from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from vagn.errors import VagnError
from vagn.planners.params import TRAJECTORY_PLANNER
from vagn.tune.library import ContextEntry, Library


def _library() -> Library:
    start = dict(TRAJECTORY_PLANNER.start)
    tuned = {**start, "max_vel_x": 1.3, "inflation_radius": 0.45, "vx_samples": 9}
    return Library(
        planner="trajectory_planner", names=tuple(TRAJECTORY_PLANNER.names), default=start,
        contexts={"GO": ContextEntry(tuned, {"loss_default": 0.3, "loss_tuned": 0.1}),
                  "CN": ContextEntry(start, {"steps": 4}, fallback=True)},
        fixed={"sim_time": 1.7}, bounds={"max_vel_x": (0.2, 2.0)},
    )


def test_round_trip_under_ros_names(tmp_path: Path) -> None:
    lib = _library()
    lib.write(tmp_path / "lib.yaml")
    data = yaml.safe_load((tmp_path / "lib.yaml").read_text())
    assert data["namespaces"]["max_vel_x"] == "TrajectoryPlannerROS"
    assert data["namespaces"]["inflation_radius"] == "local_costmap/inflater_layer"
    again = Library.load(tmp_path / "lib.yaml")
    assert again.values("GO") == lib.values("GO") and again.values(None) == lib.default
    assert isinstance(again.values("GO")["vx_samples"], int)
    assert again.contexts["CN"].fallback
    with pytest.raises(VagnError, match="no context 'XX'"):
        again.values("XX")


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d["contexts"]["GO"]["parameters"].update(max_vel_x=9.0), "outside"),
        (lambda d: d["contexts"]["GO"]["parameters"].update(vx_samples=4.5), "integer"),
        (lambda d: d["contexts"]["GO"]["parameters"].pop("occdist_scale"), "exactly"),
        (lambda d: d.update(planner="teb"), "unknown planner"),
        (lambda d: d.update(parameters=["max_vel_x", "speed"]), "unknown trajectory_planner"),
        (lambda d: d.pop("default"), "missing key 'default'"),
        (lambda d: d.update(format_version=3), "format_version"),
    ],
)
def test_bad_libraries(tmp_path: Path, edit: object, message: str) -> None:
    _library().write(tmp_path / "lib.yaml")
    data = yaml.safe_load((tmp_path / "lib.yaml").read_text())
    edit(data)  # type: ignore[operator]
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump(data))
    with pytest.raises(VagnError, match=message):
        Library.load(tmp_path / "bad.yaml")
