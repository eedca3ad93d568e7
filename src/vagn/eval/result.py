"""The evaluation's result in memory: what `vagn.eval.core.evaluate` returns and
`vagn.eval.report` writes (here, below both, so neither imports the other's internals)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from vagn.eval.closed_loop import Trial
from vagn.eval.metrics import MethodSummary, TrialMetrics


@dataclass(frozen=True)
class EvaluationResult:
    out: Path
    course: str
    summaries: dict[str, MethodSummary]
    metrics: list[TrialMetrics]
    demonstration: Trial
    wall_s: float
    course_sha256: str = ""
    #: what the metrics compare against: "demo" (the demo itself, recorded on this course) or
    #: "demonstrator" (the simulator's demonstrator on this course, `demonstrator_seed`)
    reference: str = "demo"
    demonstrator_seed: int | None = None
    trial_seeds: list[int] = field(default_factory=list)
