"""Course pictures: a valid PNG lands atomically at the requested path."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from vagn.sim.course import Course
from vagn.sim.plot import plot_course


@pytest.fixture(scope="module")
def course() -> Course:
    return Course.from_yaml()


def route(n: int = 60) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n)
    return np.column_stack([1.5 + 15.0 * s, 1.5 + 3.0 * s**2])


def read_png(path: Path) -> np.ndarray:
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert img is not None
    h, w = img.shape[:2]
    assert 600 <= w <= 2000 and 200 <= h <= 1500
    assert img.reshape(-1, 3).std(axis=0).min() > 5  # not a blank canvas
    return img


def leftovers(directory: Path, keep: Path) -> list[Path]:
    return [p for p in directory.iterdir() if p != keep]


def test_plain_course(tmp_path: Path, course: Course) -> None:
    out = plot_course(course, tmp_path / "course.png")
    assert out == tmp_path / "course.png"
    read_png(out)
    assert leftovers(tmp_path, out) == []


def test_with_trajectory_speeds_and_plan(tmp_path: Path, course: Course) -> None:
    traj = route()
    out = plot_course(course, str(tmp_path / "run.png"), trajectory_xy=traj,
                      speeds_mps=np.linspace(0.2, 1.5, len(traj)), plan_xy=traj[::5] + 0.2,
                      title="a run")
    assert isinstance(out, Path)
    plain = plot_course(course, tmp_path / "plain.png", trajectory_xy=traj)
    with_bar, without = read_png(out), read_png(plain)
    # the speed colorbar takes room, so the two pictures differ
    assert with_bar.shape != without.shape or not np.array_equal(with_bar, without)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plain.png", "run.png"]


def test_creates_missing_parents_and_replaces_existing(tmp_path: Path, course: Course) -> None:
    out = tmp_path / "a" / "b" / "course.png"
    plot_course(course, out)
    first = out.read_bytes()
    plot_course(course, out, trajectory_xy=route())
    assert out.read_bytes() != first
    read_png(out)
    assert leftovers(out.parent, out) == []


def test_small_dict_course(tmp_path: Path) -> None:
    tiny = Course.from_dict({
        "format_version": 1, "name": "tiny", "bounds": [0.0, 0.0, 4.0, 4.0],
        "walls": [[[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0], [0.0, 0.0]]],
        "terrain": {"default": "cement"}, "obstacles": [],
        "contexts": {"names": ["CO"], "open": {"cement": "CO"}},
        "start": [1.0, 1.0, 1.0], "goal": [3.0, 3.0],
    })
    read_png(plot_course(tiny, tmp_path / "tiny.png", trajectory_xy=np.array([[1.0, 1.0]]),
                         speeds_mps=np.array([0.5])))


def test_bad_inputs_raise_and_leave_nothing(tmp_path: Path, course: Course) -> None:
    traj = route()
    with pytest.raises(ValueError, match="speeds_mps"):
        plot_course(course, tmp_path / "x.png", trajectory_xy=traj, speeds_mps=np.ones(3))
    with pytest.raises(ValueError, match="speeds_mps needs"):
        plot_course(course, tmp_path / "x.png", speeds_mps=np.ones(3))
    with pytest.raises(ValueError, match="N×2"):
        plot_course(course, tmp_path / "x.png", plan_xy=np.ones(4))
    assert list(tmp_path.iterdir()) == []


def test_a_failed_write_leaves_no_temp_file(tmp_path: Path, course: Course) -> None:
    target = tmp_path / "dir.png"
    target.mkdir()  # os.replace cannot put a file over a directory
    with pytest.raises(OSError):
        plot_course(course, target)
    assert list(tmp_path.iterdir()) == [target]
    assert list(target.iterdir()) == []
