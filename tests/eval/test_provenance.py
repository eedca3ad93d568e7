"""Which course the evaluation drives, and when the demo itself may be its reference."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest
import yaml

from tests.sim.courses import straight_course_dict
from vagn.errors import VagnError
from vagn.eval.provenance import (
    RECORDED_BY,
    RecordedCourse,
    builtin_course,
    course_sha256,
    evaluation_course,
    recorded_course,
)
from vagn.sim.course import COURSES_DIR, DEFAULT_COURSE, Course

JACKAL = Course.from_yaml(DEFAULT_COURSE)
L_COURSE = COURSES_DIR / "l_course.yaml"


def _demo(record: Any = None, *, key: bool = True) -> SimpleNamespace:
    """A stand-in for `vagn.ingest.Demo`: only its path and manifest are read."""
    manifest: dict[str, Any] = {"format_version": 1}
    if key:
        manifest[RECORDED_BY] = record
    return SimpleNamespace(path=Path("/runs/demo"), manifest=manifest)


def _record(course: Course, seed: int = 0) -> dict[str, Any]:
    return {"course": course.name, "course_sha256": course_sha256(course), "seed": seed}


def _write(tmp_path: Path, data: dict[str, Any], name: str = "course.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


# ---------------------------------------------------------------------------------- identity
def test_a_course_is_identified_by_what_makes_the_world(tmp_path: Path) -> None:
    data = yaml.safe_load(DEFAULT_COURSE.read_text())
    # the same course elsewhere, without its comments and description: the same identity
    data.pop("description")
    same = Course.from_yaml(_write(tmp_path, data, "copy.yaml"))
    assert course_sha256(same) == course_sha256(JACKAL)
    # one bin 10 cm over, or one bin of the other class: the same name, another course
    moved = yaml.safe_load(DEFAULT_COURSE.read_text())
    moved["obstacles"][0]["x"] += 0.1
    recoloured = yaml.safe_load(DEFAULT_COURSE.read_text())
    recoloured["obstacles"][0]["class"] = "nonhostile"
    renamed = yaml.safe_load(DEFAULT_COURSE.read_text())
    renamed["name"] = "my_course"
    digests = {course_sha256(Course.from_dict(d)) for d in (moved, recoloured, renamed)}
    assert len(digests) == 3 and course_sha256(JACKAL) not in digests
    assert course_sha256(JACKAL) != course_sha256(Course.from_yaml(L_COURSE))


def test_the_record_is_read_from_the_manifest() -> None:
    assert recorded_course(_demo(None)) is None  # a real robot's bag
    assert recorded_course(_demo(key=False)) is None  # ingested before courses were recorded
    got = recorded_course(_demo(_record(JACKAL, seed=7)))
    assert got == RecordedCourse("jackal_course", course_sha256(JACKAL), 7)
    assert builtin_course(got) == DEFAULT_COURSE


@pytest.mark.parametrize(("record", "fragment"), [
    ("jackal_course", "must be a mapping"),
    ({"course": "jackal_course", "seed": 0}, "lacks 'course_sha256'"),
    ({"course": "", "course_sha256": "0" * 64, "seed": 0}, "'course' must be"),
    ({"course": "x", "course_sha256": "abc", "seed": 0}, "64 hex digits"),
    ({"course": "x", "course_sha256": "0" * 64, "seed": -1}, "'seed' must be"),
    ({"course": "x", "course_sha256": "0" * 64, "seed": True}, "'seed' must be"),
])
def test_a_malformed_record_is_refused(record: Any, fragment: str) -> None:
    with pytest.raises(VagnError, match="manifest.json: 'recorded_by'") as err:
        recorded_course(_demo(record))
    assert fragment in str(err.value)


# ---------------------------------------------------------------------------------- the course
def test_the_demo_is_the_reference_on_its_own_course(tmp_path: Path) -> None:
    demo = _demo(_record(JACKAL))
    # without --course: the recorded course, found among the built-in ones
    assert course_sha256(evaluation_course(demo, None, None)) == course_sha256(JACKAL)
    assert evaluation_course(demo, DEFAULT_COURSE, None).name == "jackal_course"
    # a copy of that course elsewhere is that course
    copy = _write(tmp_path, yaml.safe_load(DEFAULT_COURSE.read_text()))
    assert course_sha256(evaluation_course(demo, copy, None)) == course_sha256(JACKAL)


def test_another_course_needs_the_demonstrator(tmp_path: Path) -> None:
    demo = _demo(_record(JACKAL))
    with pytest.raises(VagnError) as err:
        evaluation_course(demo, L_COURSE, None)
    msg = str(err.value)
    assert "recorded on course 'jackal_course'" in msg and "l_course" in msg
    assert "--demonstrator-seed" in msg
    assert evaluation_course(demo, L_COURSE, 0).name == "l_course"
    # the same name, one bin moved: another course
    moved = yaml.safe_load(DEFAULT_COURSE.read_text())
    moved["obstacles"][3]["y"] -= 0.2
    path = _write(tmp_path, moved)
    with pytest.raises(VagnError, match="recorded on course 'jackal_course'.*--demonstrator-seed"):
        evaluation_course(demo, path, None)
    assert course_sha256(evaluation_course(demo, path, 3)) == course_sha256(Course.from_dict(moved))


def test_a_course_that_is_not_built_in_must_be_given(tmp_path: Path) -> None:
    straight = Course.from_dict(straight_course_dict())
    demo = _demo(_record(straight))
    for seed in (None, 0):
        with pytest.raises(VagnError, match="course 'straight'.*not a built-in course.*--course"):
            evaluation_course(demo, None, seed)
    path = _write(tmp_path, straight_course_dict())
    assert evaluation_course(demo, path, None).name == "straight"


def test_a_real_bags_demo_needs_the_course_and_the_demonstrator() -> None:
    for demo in (_demo(None), _demo(key=False)):
        for course, seed in ((None, None), (DEFAULT_COURSE, None), (None, 0)):
            with pytest.raises(VagnError, match="records no simulator course") as err:
                evaluation_course(demo, course, seed)
            assert "--course" in str(err.value) and "--demonstrator-seed" in str(err.value)
        assert evaluation_course(demo, L_COURSE, 0).name == "l_course"
