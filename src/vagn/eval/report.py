"""The evaluation report (`report/`): metrics.json, metrics.csv, tables.md laid out like the
paper's Tables I–III, and the figures: trajectories over the course (like Fig. 3), close-ups
around a hostile and a nonhostile bin (like Fig. 4), and speed along the course.

The contexts are the evaluated course's own (`ContextClasses`): Table III has a column for
every context, Table II one for every context that holds a bin, and the hostile − nonhostile
gap compares the contexts whose bins are all hostile with those whose bins are all nonhostile
(by the bins' classes in the course file, not by the contexts' names); on a course without
both kinds the gap is not applicable.
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from vagn.atomic import write_text, write_with
from vagn.config import Config
from vagn.eval import metrics as metric_defs
from vagn.eval.closed_loop import Trial
from vagn.eval.metrics import (
    arc_length_m,
    bin_contexts,
    clearance_by_context,
    obstacle_contexts,
    path_progress_m,
)
from vagn.eval.result import EvaluationResult
from vagn.sim.course import Course
from vagn.sim.plot import draw_course

#: the paper's own figures, as the issue quotes them (for reference beside ours)
PAPER = {
    "hausdorff_m": {"VAGN-VG": "0.3", "DWA": "0.9"},
    "vel_diff_mps": {"VAGN-VG": "0.09–0.28", "DWA": "0.14–1.06"},
    "success_rate": {"E2E-G": "0%", "E2E-V": "0%", "E2E-VG": "0%"},
}
COLOURS = {"DWA": "#7f7f7f", "E2E-G": "#bcbd22", "E2E-V": "#17becf", "E2E-VG": "#9467bd",
           "VAGN-V": "#2ca02c", "VAGN-VG": "#d62728", "single-theta": "#8c564b",
           "VAGN-oracle": "#ff7f0e", "VAGN-V-eq1": "#98df8a", "VAGN-VG-eq1": "#ff9896",
           "VAGN-oracle-eq1": "#ffbb78", "VAGN-V-single": "#c5b0d5", "VAGN-VG-single": "#c49c94"}


@dataclass(frozen=True)
class ContextClasses:
    """A course's contexts as the report groups them."""

    names: tuple[str, ...]  #: every context, in the course's order (Table III)
    obstacle: tuple[str, ...]  #: the contexts holding at least one bin (Table II)
    hostile: tuple[str, ...]  #: obstacle contexts whose bins are all hostile
    nonhostile: tuple[str, ...]  #: obstacle contexts whose bins are all nonhostile
    mixed: tuple[str, ...]  #: obstacle contexts holding bins of both classes (not in the gap)

    @property
    def gap_applicable(self) -> bool:
        """Whether the course has both kinds of context the hostile − nonhostile gap needs."""
        return bool(self.hostile) and bool(self.nonhostile)

    @classmethod
    def of(cls, course: Course) -> ContextClasses:
        """From the course: a bin's context is the ground truth at its centre (as the
        clearance metric assigns it), its class the course file's."""
        ctx = bin_contexts(course)
        hostile = np.asarray(course.hostile, dtype=bool)
        obstacle = obstacle_contexts(course)
        kinds: dict[str, set[bool]] = {
            c: set(hostile[ctx == course.context_names.index(c)].tolist()) for c in obstacle}
        return cls(
            names=tuple(course.context_names),
            obstacle=obstacle,
            hostile=tuple(c for c in obstacle if kinds[c] == {True}),
            nonhostile=tuple(c for c in obstacle if kinds[c] == {False}),
            mixed=tuple(c for c in obstacle if kinds[c] == {True, False}),
        )

    def to_dict(self) -> dict[str, Any]:
        return {"names": list(self.names), "obstacle": list(self.obstacle),
                "hostile": list(self.hostile), "nonhostile": list(self.nonhostile),
                "mixed": list(self.mixed), "gap_applicable": self.gap_applicable}


def metrics_document(result: EvaluationResult, course: Course, config: Config,
                     trials: int) -> dict[str, Any]:
    footprint = np.asarray(config.robot.footprint)
    classes = ContextClasses.of(course)
    methods: dict[str, Any] = {}
    for name, summary in result.summaries.items():
        mean, std = summary.mean, summary.std
        min_dist = {c: _num(mean.get(f"clearance_m.{c}")) for c in classes.obstacle}
        # the gap per successful trial, for its confidence interval (the mean of these is the
        # gap of the means only when every trial reached every context: the report keeps the
        # gap of the means, as the paper's Table II does)
        gaps = np.asarray([g for t in result.metrics if t.method == name and t.success
                           if (g := hostile_gap({c: _num(t.clearance_m.get(c))
                                                 for c in classes.obstacle}, classes))
                           is not None], dtype=np.float64)
        methods[name] = {
            "success_rate": summary.success_rate,
            "success_ci95": [_num(v) for v in summary.success_ci95],
            "n_success": summary.n_success,
            "hausdorff_m": _num(mean.get("hausdorff_m")),
            "hausdorff_where": summary.hausdorff_contexts,
            "min_dist_m": min_dist,
            "hostile_minus_nonhostile_m": _num(hostile_gap(min_dist, classes)),
            "hostile_minus_nonhostile_ci95_m": _num(metric_defs.mean_ci95(gaps)),
            "vel_diff_mps": {c: _num(mean.get(f"speed_diff_mps.{c}")) for c in classes.names},
            "spread": {k: _num(v) for k, v in std.items()},
            "ci95": {k: _num(v) for k, v in summary.ci95.items()},
            "duration_s": _num(mean.get("duration_s")),
        }
    demo_clearance = clearance_by_context(result.demonstration.poses, footprint, course)
    demo_min_dist = {c: _num(demo_clearance.get(c)) for c in classes.obstacle}
    return {
        "course": course.name, "course_sha256": result.course_sha256,
        "reference": result.reference, "demonstrator_seed": result.demonstrator_seed,
        "contexts": classes.to_dict(), "trials": trials, "trial_seeds": result.trial_seeds,
        "methods": methods,
        "demonstration": {"min_dist_m": demo_min_dist,
                          "hostile_minus_nonhostile_m": _num(hostile_gap(demo_min_dist,
                                                                         classes)),
                          "duration_s": result.demonstration.duration_s},
        "evaluation_wall_s": round(result.wall_s, 1),
    }


def write_report(out: Path, result: EvaluationResult, trials: list[Trial], course: Course,
                 config: Config, n_trials: int) -> None:
    out.mkdir(parents=True, exist_ok=True)
    doc = metrics_document(result, course, config, n_trials)
    write_text(out / "metrics.json", json.dumps(doc, indent=2) + "\n")
    buf = io.StringIO()
    rows = [t.row() for t in result.metrics]
    keys: list[str] = []
    for r in rows:
        keys.extend(k for k in r if k not in keys)
    writer = csv.DictWriter(buf, fieldnames=keys, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    write_text(out / "metrics.csv", buf.getvalue())
    write_text(out / "tables.md", tables_markdown(doc))
    plot_trajectories(out / "trajectories.png", course, result.demonstration, trials)
    plot_closeups(out / "closeups.png", course, result.demonstration, trials)
    plot_speed(out / "speed.png", result.demonstration, trials)


def _num(value: Any) -> float | None:
    if value is None or not math.isfinite(float(value)):
        return None
    return round(float(value), 4)


def _fmt(value: float | None, spread: float | None = None, pct: bool = False) -> str:
    if value is None:
        return "–"
    text = f"{value:.0%}" if pct else f"{value:.2f}"
    return text + (f" ± {spread:.2f}" if spread is not None else "")


def tables_markdown(doc: dict[str, Any]) -> str:
    contexts = doc["contexts"]
    names, obstacle = contexts["names"], contexts["obstacle"]
    reference = ("the demo itself (recorded on this course)" if doc["reference"] == "demo" else
                 f"the simulator's demonstrator on this course (seed {doc['demonstrator_seed']})")
    lines = [f"# Closed-loop evaluation on `{doc['course']}` ({doc['trials']} trials per method)",
             "", f"Course sha256 `{doc['course_sha256']}`; compared against {reference}.", "",
             "Metrics (from `vagn.eval.metrics`):", ""]
    lines += ["> " + line for line in (metric_defs.__doc__ or "").strip().splitlines()]
    lines += ["", "Averages over successful trials, ± the standard deviation; – where no trial "
              "succeeded (or a context was not reached). Table I also gives the 95 % "
              "confidence intervals: Wilson's for the success rate, Student's t for the mean "
              "Hausdorff distance (`metrics.json` has them for every metric, `ci95`). The "
              "paper's column quotes the figures the issue cites, for reference.", ""]
    methods = doc["methods"]
    lines += ["## Table I: success rate and Hausdorff distance to the demonstration", "",
              "| method | success | success 95 % CI | Hausdorff (m) | Hausdorff 95 % CI (m) "
              "| set in (trials) | paper: Hausdorff (m) | paper: success |",
              "|---|---|---|---|---|---|---|---|"]
    for name, m in methods.items():
        where = ", ".join(f"{c} {n}" for c, n in m["hausdorff_where"].items()) or "–"
        lo, hi = m["success_ci95"]
        interval = "–" if lo is None or hi is None else f"{lo:.0%}–{hi:.0%}"
        half = m["ci95"].get("hausdorff_m")
        lines.append(f"| {name} | {_fmt(m['success_rate'], pct=True)} ({m['n_success']}) | "
                     f"{interval} | "
                     f"{_fmt(m['hausdorff_m'], m['spread'].get('hausdorff_m'))} | "
                     f"{'–' if half is None else f'± {half:.2f}'} | {where} | "
                     f"{PAPER['hausdorff_m'].get(name, '')} | "
                     f"{PAPER['success_rate'].get(name, '')} |")
    lines += ["", "## Table II: minimum distance to the bins per obstacle context (m)", ""]
    if not obstacle:
        lines += ["No bins on this course: no obstacle context to report."]
    else:
        lines += [_gap_note(contexts), "",
                  "| method | " + " | ".join(obstacle) + " | hostile − nonhostile |",
                  "|---" * (len(obstacle) + 2) + "|"]
        gap_na = not contexts["gap_applicable"]
        for name, d in [("demonstration", doc["demonstration"]),
                        *((n, m) for n, m in methods.items())]:
            gap = "n/a" if gap_na else _fmt(d["hostile_minus_nonhostile_m"])
            lines.append(f"| {name} | " + " | ".join(_fmt(d["min_dist_m"][c]) for c in obstacle)
                         + f" | {gap} |")
    lines += ["", "## Table III: speed difference to the demonstration per context (m/s)", "",
              "| method | " + " | ".join(names) + " | paper |",
              "|---" * (len(names) + 2) + "|"]
    for name, m in methods.items():
        v = m["vel_diff_mps"]
        lines.append(f"| {name} | " + " | ".join(_fmt(v[c]) for c in names)
                     + f" | {PAPER['vel_diff_mps'].get(name, '')} |")
    lines += ["", f"Evaluation wall time: {doc['evaluation_wall_s']} s.", ""]
    return "\n".join(lines)


def _gap_note(contexts: dict[str, Any]) -> str:
    def listed(key: str) -> str:
        return ", ".join(contexts[key]) or "none"

    text = (f"Contexts by the class of their bins: hostile {listed('hostile')}; nonhostile "
            f"{listed('nonhostile')}")
    if contexts["mixed"]:
        text += f"; both (left out of the gap) {listed('mixed')}"
    text += (". The gap is the mean over the hostile contexts minus the mean over the "
             "nonhostile ones" if contexts["gap_applicable"] else
             ". The hostile − nonhostile gap is not applicable (n/a): this course lacks "
             "contexts of one kind")
    return text + "."


def hostile_gap(min_dist: dict[str, float | None], classes: ContextClasses) -> float | None:
    """Mean clearance over the hostile contexts minus mean over the nonhostile ones (those of
    `classes`); None when either side has no value (not reached, or not applicable)."""
    hostile = [v for c in classes.hostile if (v := min_dist.get(c)) is not None]
    non = [v for c in classes.nonhostile if (v := min_dist.get(c)) is not None]
    if not hostile or not non:
        return None
    return float(np.mean(hostile) - np.mean(non))


# ---------------------------------------------------------------------------------- figures
def _figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, out: Path) -> None:
    write_with(out, lambda tmp: fig.savefig(tmp, format="png"))


def _draw_trials(ax: Any, demonstration: Trial, trials: list[Trial]) -> None:
    ax.plot(demonstration.poses[:, 0], demonstration.poses[:, 1], color="black", linewidth=2.5,
            label="demonstration", zorder=11)
    seen: set[str] = set()
    for t in trials:
        label = t.method if t.method not in seen else None
        seen.add(t.method)
        ax.plot(t.poses[:, 0], t.poses[:, 1], color=COLOURS.get(t.method, "#333333"),
                linewidth=1.0, alpha=0.7, label=label, zorder=12,
                linestyle="-" if t.success else ":")


def plot_trajectories(out: Path, course: Course, demonstration: Trial,
                      trials: list[Trial]) -> None:
    x0, y0, x1, y1 = course.bounds
    fig = _figure(11.0, max(3.0, 11.0 * (y1 - y0) / (x1 - x0)) + 1.5)
    ax = fig.add_subplot()
    draw_course(ax, course)
    _draw_trials(ax, demonstration, trials)
    ax.set_aspect("equal")
    ax.set_xlim(x0 - 0.2, x1 + 0.2)
    ax.set_ylim(y0 - 0.2, y1 + 0.2)
    ax.set_title(f"{course.name}: every trial (dotted: failed) and the demonstration")
    fig.legend(loc="outside lower center", ncols=5, fontsize=8, frameon=False)
    _save(fig, out)


def plot_closeups(out: Path, course: Course, demonstration: Trial, trials: list[Trial]) -> None:
    hostile = np.flatnonzero(course.hostile)
    non = np.flatnonzero(~np.asarray(course.hostile, dtype=bool))
    picks = [(i, "hostile") for i in hostile[:1]] + [(i, "nonhostile") for i in non[:1]]
    fig = _figure(10.0, 5.0)
    for k, (i, kind) in enumerate(picks):
        ax = fig.add_subplot(1, len(picks), k + 1)
        draw_course(ax, course)
        _draw_trials(ax, demonstration, trials)
        bx, by, _ = course.circles[i]
        ax.set_xlim(bx - 1.5, bx + 1.5)
        ax.set_ylim(by - 1.5, by + 1.5)
        ax.set_aspect("equal")
        ax.set_title(f"around the first {kind} bin ({bx:.1f}, {by:.1f})")
        for label in ax.texts:  # the course's context labels, most of them outside this view:
            label.set_clip_on(True)  # unclipped they would stretch the layout to nothing
            label.set_in_layout(False)
        if k == 0:
            ax.legend(fontsize=7, loc="upper left")
    _save(fig, out)


def plot_speed(out: Path, demonstration: Trial, trials: list[Trial]) -> None:
    path = demonstration.poses[:, :2]
    s_demo = arc_length_m(path)
    fig = _figure(11.0, 4.5)
    ax = fig.add_subplot()
    ax.plot(s_demo, demonstration.speeds_mps, color="black", linewidth=2.5,
            label="demonstration")
    seen: set[str] = set()
    for t in trials:
        if not t.success or t.method in seen:
            continue  # one successful trial per method keeps the figure readable
        seen.add(t.method)
        ax.plot(path_progress_m(path, t.poses[:, :2]), t.speeds_mps,
                color=COLOURS.get(t.method, "#333333"), linewidth=1.2, label=t.method)
    ax.set_xlabel("progress along the demonstrated path (m)")
    ax.set_ylabel("speed (m/s)")
    ax.set_title("speed along the course (first successful trial of each method)")
    ax.legend(fontsize=8, ncols=5)
    _save(fig, out)
