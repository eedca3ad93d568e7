from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
import yaml

from tests.sim.courses import straight_course, straight_course_dict
from vagn.config import Config
from vagn.errors import VagnError
from vagn.sim.course import COURSES_DIR, DEFAULT_COURSE, TERRAIN_TYPES, Course
from vagn.sim.global_planner import plan_global_path


@pytest.mark.parametrize("path", sorted(COURSES_DIR.glob("*.yaml")), ids=lambda p: p.stem)
def test_shipped_courses_have_all_six_contexts_along_the_route(path: Path) -> None:
    course = Course.from_yaml(path)
    assert set(course.context_names) == {"GO", "CO", "GH", "GN", "CH", "CN"}
    # every context is somewhere on the course, bins come in both classes
    x0, y0, x1, y1 = course.bounds
    gx, gy = np.meshgrid(np.linspace(x0, x1, 200), np.linspace(y0, y1, 100))
    found = set(course.context_at(np.stack([gx.ravel(), gy.ravel()], 1)))
    assert found == set(range(6))
    assert course.hostile.any() and (~course.hostile).any()
    # hostile and nonhostile bins are geometrically identical
    assert len({(o.radius_m, o.height_m) for o in course.obstacles}) == 1


#: each shipped course's contexts along its global plan, as its header comment and the README
#: list them
DOCUMENTED_ROUTES = {
    "jackal_course": ("GO", "GH", "CO", "CH", "CO", "CN", "GN", "GO", "CO"),
    "l_course": ("CO", "CN", "GO", "GH", "GO", "CO", "CH", "GN", "GO"),
    "s_course": ("GO", "GN", "GO", "CO", "CH", "CO", "CN", "GO", "GH"),
}
SHORTEST_STRETCH_M = 0.6  # the slivers were 0.2–0.5 m; l_course's shortest stretches are 0.7 m


@pytest.mark.parametrize("path", sorted(COURSES_DIR.glob("*.yaml")), ids=lambda p: p.stem)
def test_shipped_courses_run_their_documented_route_without_slivers(path: Path) -> None:
    """A context region that stops short of a terrain change leaves a sliver of another context
    (0.5 m: 12–17 frames, under a second of the demonstration) that a person segmenting the
    video would not mark, and that no camera can tell from its neighbour: the camera's nearest
    ground is 0.67 m ahead. Every stretch of the route is a context a person would name."""
    course = Course.from_yaml(path)
    cfg = Config()
    plan = plan_global_path(course, cfg.robot, cfg.sim.global_planner)
    along_m = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(plan[:, :2], axis=0).T))])
    contexts = course.context_at(plan[:, :2])
    change = np.flatnonzero(np.diff(contexts)) + 1
    starts, ends = np.concatenate([[0], change]), np.concatenate([change, [len(plan) - 1]])
    route = tuple(course.context_names[contexts[s]] for s in starts)
    assert route == DOCUMENTED_ROUTES[course.name]
    lengths = {f"{i}:{name}": round(float(along_m[e] - along_m[s]), 2)
               for i, (name, s, e) in enumerate(zip(route, starts, ends))}
    assert min(lengths.values()) >= SHORTEST_STRETCH_M, lengths


def test_default_course_is_the_paper_layout() -> None:
    course = Course.from_yaml()
    assert course.source == str(DEFAULT_COURSE)
    assert course.bounds[2] - course.bounds[0] == pytest.approx(20.0)
    cement = TERRAIN_TYPES.index("cement")
    # two grass and two cement stretches along the route (start → goal)
    xs = np.linspace(1.5, 19.0, 200)
    route = np.concatenate([np.stack([xs, np.full_like(xs, 1.5)], 1),
                            np.stack([xs[::-1], np.full_like(xs, 4.5)], 1)])
    terrain = course.terrain_at(route)
    assert int((np.diff(terrain) != 0).sum()) == 3
    assert terrain[0] != cement and terrain[-1] == cement


def test_lookups_follow_the_regions() -> None:
    course = straight_course()
    names = course.context_names
    pts = np.array([[0.5, 1.5], [2.0, 1.5], [4.5, 1.5], [6.5, 1.5]])
    assert [names[i] for i in course.context_at(pts)] == ["GO", "GH", "CO", "CN"]
    assert [TERRAIN_TYPES[i] for i in course.terrain_at(pts)] == [
        "grass", "grass", "cement", "cement"]
    assert course.wall_segments.shape == (4, 4)
    assert course.circles.shape == (2, 3)
    grid, origin = course.terrain_raster(0.5)
    assert grid.shape == (6, 16) and origin == (0.0, 0.0)
    assert grid[0, 0] == TERRAIN_TYPES.index("grass") and grid[0, -1] == TERRAIN_TYPES.index(
        "cement")


def _break(edit: object) -> dict:
    data = copy.deepcopy(straight_course_dict())
    edit(data)  # type: ignore[operator]
    return data


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d.update(wals=[]), "unknown key 'wals'"),
        (lambda d: d.pop("goal"), "missing key 'goal'"),
        (lambda d: d.update(format_version=7), "format_version 7"),
        (lambda d: d["terrain"].update(default="sand"), "unknown value 'sand'"),
        (lambda d: d["obstacles"][0].update({"class": "friendly"}), "unknown value 'friendly'"),
        (lambda d: d["obstacles"][0].update(radius_m=-1), "must be positive"),
        (lambda d: d["obstacles"][0].update(radius_m=float("nan")), "finite number"),
        (lambda d: d["contexts"]["regions"][0].update(context="XX"), "unknown value 'XX'"),
        (lambda d: d["contexts"].update(open={"grass": "GO"}), "no context for terrain 'cement'"),
        (lambda d: d["contexts"].update(names=["GO", "GO"]), "distinct"),
        (lambda d: d.update(start=[100.0, 1.0, 0.0]), "outside the course bounds"),
        (lambda d: d.update(walls=[[[0.0, 0.0]]]), "at least 2 points"),
        (lambda d: d.update(bounds=[0, 0, -1, 3]), "x_min, y_min, x_max, y_max"),
    ],
)
def test_bad_courses_name_the_key(tmp_path: Path, edit: object, message: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(_break(edit)))
    with pytest.raises(VagnError, match=message) as err:
        Course.from_yaml(path)
    assert "bad.yaml" in str(err.value)


def test_missing_or_invalid_course_file(tmp_path: Path) -> None:
    with pytest.raises(VagnError, match="course not found"):
        Course.from_yaml(tmp_path / "none.yaml")
    (tmp_path / "x.yaml").write_text("a: [\n")
    with pytest.raises(VagnError, match="not valid YAML"):
        Course.from_yaml(tmp_path / "x.yaml")
    (tmp_path / "y.yaml").write_text("- 1\n")
    with pytest.raises(VagnError, match="must be a mapping"):
        Course.from_yaml(tmp_path / "y.yaml")
