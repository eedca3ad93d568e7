"""The report's figures: drawn from trials, laid out without matplotlib falling back."""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest

from vagn.config import Config
from vagn.eval import report
from vagn.eval.closed_loop import demonstration_trial
from vagn.sim.course import COURSES_DIR, Course


@pytest.mark.parametrize("name", ["jackal_course", "l_course"])
def test_the_figures_lay_out_on_the_built_in_courses(name: str, tmp_path: Path) -> None:
    course = Course.from_yaml(COURSES_DIR / f"{name}.yaml")
    demo = demonstration_trial(course, Config(), seed=0)
    with warnings.catch_warnings():
        # e.g. "constrained_layout not applied": the close-ups once stretched to nothing
        warnings.simplefilter("error")
        report.plot_trajectories(tmp_path / "t.png", course, demo, [demo])
        report.plot_closeups(tmp_path / "c.png", course, demo, [demo])
        report.plot_speed(tmp_path / "s.png", demo, [demo])
    for f in ("t.png", "c.png", "s.png"):
        assert (tmp_path / f).stat().st_size > 10_000
