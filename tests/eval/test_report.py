"""The report: its tables on any course's contexts, and its figures (drawn from trials, laid
out without matplotlib falling back)."""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.sim.courses import straight_course_dict
from vagn.config import Config
from vagn.eval import report
from vagn.eval.closed_loop import Trial, demonstration_trial
from vagn.eval.metrics import summarize_all, trial_metrics
from vagn.eval.result import EvaluationResult
from vagn.sim.course import COURSES_DIR, Course


@pytest.mark.parametrize("name", ["jackal_course", "l_course", "s_course"])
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


# ---------------------------------------------------------------------------------- tables
JACKAL = Config().robot.footprint
SHA = "5" * 64  #: the course digest the report is handed (it only echoes it)


def _renamed_course(classes: tuple[str, str] = ("hostile", "nonhostile"),
                    bins: bool = True) -> Course:
    """The straight course (tests.sim.courses) with four contexts of other names: grass is a
    lawn, cement a hall; one bin near the lawn's cones, one near the hall's boxes."""
    data = straight_course_dict(length_m=8.0, bins=bins)
    for ob, cls in zip(data["obstacles"], classes):
        ob["class"] = cls
    data["contexts"] = {
        "names": ["lawn_open", "lawn_near_cones", "hall_open", "hall_near_boxes"],
        "open": {"grass": "lawn_open", "cement": "hall_open"},
        "regions": [
            {"context": "lawn_near_cones", "polygon": [[1.5, 0], [3.5, 0], [3.5, 3], [1.5, 3]]},
            {"context": "hall_near_boxes", "polygon": [[5.2, 0], [7.2, 0], [7.2, 3], [5.2, 3]]},
        ],
    }
    return Course.from_dict(data)


def _along(y: float, x0: float, x1: float) -> np.ndarray:
    xs = np.arange(x0, x1 + 1e-9, 0.05)
    return np.column_stack([xs, np.full_like(xs, y), np.zeros_like(xs)])


def _trial(poses: np.ndarray, speed: float, course: Course, method: str, seed: int) -> Trial:
    n = len(poses)
    return Trial(
        method=method, seed=seed, outcome="goal", context_names=course.context_names,
        times_s=np.arange(n) * 0.05, poses=poses,
        velocities=np.column_stack([np.full(n, speed), np.zeros(n)]),
        commands=np.column_stack([np.full(n, speed), np.zeros(n)]),
        contexts=course.context_at(poses[:, :2]), active_sets=("default",) * n,
    )


def _report(course: Course, out: Path) -> tuple[dict[str, Any], str]:
    """Two methods, two trials each, along straight lines past the bins, reported on `course`:
    the demonstration along y = 2.305, the trials along y = 0.775 at 0.4 m/s (0.1 slower)."""
    demo = _trial(_along(2.305, 0.8, 7.4), 0.5, course, "demonstration", -1)
    trials = [_trial(_along(0.775, 0.8, 7.4), 0.4, course, name, seed)
              for name in ("DWA", "VAGN-VG") for seed in (11, 12)]
    metrics = [trial_metrics(t, demo, course, JACKAL) for t in trials]
    result = EvaluationResult(out, course.name, summarize_all(metrics), metrics, demo, 1.0,
                              course_sha256=SHA, trial_seeds=[11, 12])
    report.write_report(out, result, trials, course, Config(), 2)
    return json.loads((out / "metrics.json").read_text()), (out / "tables.md").read_text()


def _table(text: str, title: str) -> list[list[str]]:
    """The rows (header first, the |---| line left out) of the Markdown table under `title`."""
    lines = text.splitlines()
    i = next(k for k, line in enumerate(lines) if line.startswith(f"## {title}"))
    rows = []
    for line in lines[i + 1:]:
        if line.startswith("## "):
            break
        if line.startswith("|") and not line.startswith("|---"):
            rows.append([c.strip() for c in line.strip("|").split("|")])
    return rows


def test_the_contexts_of_the_built_in_courses() -> None:
    for name in ("jackal_course", "l_course", "s_course"):
        classes = report.ContextClasses.of(Course.from_yaml(COURSES_DIR / f"{name}.yaml"))
        assert classes.names == ("GO", "CO", "GH", "GN", "CH", "CN")
        assert classes.obstacle == ("GH", "GN", "CH", "CN")
        assert (classes.hostile, classes.nonhostile, classes.mixed) == (("GH", "CH"),
                                                                         ("GN", "CN"), ())
        assert classes.gap_applicable


def test_a_context_holding_both_classes_stays_out_of_the_gap() -> None:
    data = straight_course_dict(length_m=8.0)
    data["obstacles"].append({"x": 3.0, "y": 1.35, "radius_m": 0.2, "class": "nonhostile"})
    classes = report.ContextClasses.of(Course.from_dict(data))
    assert (classes.hostile, classes.nonhostile, classes.mixed) == ((), ("CN",), ("GH",))
    assert not classes.gap_applicable
    assert report.hostile_gap({"GH": 0.4, "CN": 0.1}, classes) is None


def test_a_course_with_other_context_names_gets_full_tables(tmp_path: Path) -> None:
    course = _renamed_course()
    doc, text = _report(course, tmp_path / "report")
    assert doc["contexts"]["names"] == list(course.context_names)
    assert doc["contexts"]["hostile"] == ["lawn_near_cones"]
    assert doc["contexts"]["nonhostile"] == ["hall_near_boxes"]
    assert doc["course_sha256"] == SHA and doc["trial_seeds"] == [11, 12]
    for name in ("DWA", "VAGN-VG"):
        m = doc["methods"][name]
        # the footprint's left side at y = 0.94: 1.65 − 0.2 − 0.94 and 1.35 − 0.2 − 0.94
        assert m["min_dist_m"] == pytest.approx({"lawn_near_cones": 0.51,
                                                 "hall_near_boxes": 0.21})
        assert m["hostile_minus_nonhostile_m"] == pytest.approx(0.3)
        assert set(m["vel_diff_mps"]) == set(course.context_names)
        assert all(v == pytest.approx(0.1) for v in m["vel_diff_mps"].values())
    # the demonstration's right side at y = 2.14: 2.14 − 1.65 − 0.2 and 2.14 − 1.35 − 0.2
    assert doc["demonstration"]["min_dist_m"] == pytest.approx({"lawn_near_cones": 0.29,
                                                                "hall_near_boxes": 0.59})
    assert doc["demonstration"]["hostile_minus_nonhostile_m"] == pytest.approx(-0.3)
    # the two trials of a method are alike: the t interval of their mean has width 0, and
    # Wilson's interval of 2 successes in 2 trials is [2 / (2 + z²), 1]
    for m in doc["methods"].values():
        assert m["ci95"]["hausdorff_m"] == pytest.approx(0.0, abs=1e-9)
        assert m["hostile_minus_nonhostile_ci95_m"] == pytest.approx(0.0, abs=1e-9)
        assert m["success_ci95"] == pytest.approx([2 / (2 + 1.959964 ** 2), 1.0], abs=1e-4)
    table1 = _table(text, "Table I")
    assert table1[0][:5] == ["method", "success", "success 95 % CI", "Hausdorff (m)",
                             "Hausdorff 95 % CI (m)"]
    assert table1[1][:3] == ["DWA", "100% (2)", "34%–100%"] and table1[1][4] == "± 0.00"
    table2 = _table(text, "Table II")
    assert table2[0] == ["method", "lawn_near_cones", "hall_near_boxes", "hostile − nonhostile"]
    assert table2[1:] == [["demonstration", "0.29", "0.59", "-0.30"],
                          ["DWA", "0.51", "0.21", "0.30"],
                          ["VAGN-VG", "0.51", "0.21", "0.30"]]
    table3 = _table(text, "Table III")
    assert table3[0] == ["method", *course.context_names, "paper"]
    assert [row[1:5] for row in table3[1:]] == [["0.10"] * 4, ["0.10"] * 4]
    assert "hostile lawn_near_cones; nonhostile hall_near_boxes" in text


def test_a_course_without_hostile_bins_reports_the_gap_as_not_applicable(tmp_path: Path) -> None:
    course = _renamed_course(classes=("nonhostile", "nonhostile"))
    doc, text = _report(course, tmp_path / "report")
    assert doc["contexts"]["hostile"] == [] and not doc["contexts"]["gap_applicable"]
    assert doc["methods"]["DWA"]["hostile_minus_nonhostile_m"] is None
    table2 = _table(text, "Table II")
    assert table2[0][-1] == "hostile − nonhostile"
    assert [row[-1] for row in table2[1:]] == ["n/a"] * 3
    assert [row[1] for row in table2[1:]] == ["0.29", "0.51", "0.51"]  # the clearances stand
    assert "not applicable" in text


def test_a_course_without_bins_reports_no_obstacle_context(tmp_path: Path) -> None:
    course = _renamed_course(bins=False)
    doc, text = _report(course, tmp_path / "report")
    assert doc["contexts"]["obstacle"] == [] and doc["methods"]["DWA"]["min_dist_m"] == {}
    assert _table(text, "Table II") == []
    assert "No bins on this course" in text
    assert len(_table(text, "Table III")[0]) == 2 + len(course.context_names)
    assert (tmp_path / "report" / "closeups.png").is_file()
