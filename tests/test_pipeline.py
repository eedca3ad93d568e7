"""The whole pipeline end to end on a short course with small budgets (slow: ~3 minutes)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import yaml

from tests.conftest import run_vagn
from tests.sim.courses import straight_course_dict
from vagn.errors import VagnError
from vagn.pipeline import PipelineConfig, run_pipeline

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[1]


def _setup(tmp: Path) -> Path:
    course = tmp / "straight.yaml"
    course.write_text(yaml.safe_dump(straight_course_dict(length_m=10.0)))
    config = yaml.safe_load((ROOT / "configs" / "jackal.yaml").read_text())
    config["tune"].update({"popsize": 6, "min_steps": 10})
    config["context"].update({"guard_steps": 2, "patience": 3})
    (tmp / "config.yaml").write_text(yaml.safe_dump(config))
    pipeline = tmp / "pipeline.yaml"
    pipeline.write_text(yaml.safe_dump({
        "out": "run", "config": "config.yaml", "course": "straight.yaml", "seed": 0,
        "workers": 2, "budget": 24, "epochs": 3, "trials": 2,
        "generalisation": {"course": "straight.yaml", "trials": 1},
    }))
    return pipeline


def test_the_pipeline_runs_every_stage_and_reports(tmp_path: Path) -> None:
    pipeline = _setup(tmp_path)
    result = run_pipeline(pipeline, log=lambda _: None)
    assert result.ran == ["simulate", "ingest", "segment", "tune", "train", "export",
                          "evaluate"]
    report = result.report
    for name in ("metrics.json", "metrics.csv", "tables.md", "trajectories.png",
                 "closeups.png", "speed.png"):
        assert (report / name).is_file(), name
    doc = json.loads((report / "metrics.json").read_text())
    assert doc["course"] == "straight" and doc["trials"] == 2
    assert set(doc["methods"]) == {"DWA", "E2E-G", "E2E-V", "E2E-VG", "VAGN-V", "VAGN-VG",
                                   "single-theta", "VAGN-oracle"}
    for name, m in doc["methods"].items():
        assert 0.0 <= m["success_rate"] <= 1.0, name
        if m["n_success"]:
            assert 0.0 <= m["hausdorff_m"] < 10.0, name
            where = m["hausdorff_where"]  # the contexts that set it, one count per success
            assert set(where) <= {"GO", "CO", "GH", "CN"} and sum(where.values()) == m["n_success"]
            assert all(v is None or -0.5 < v < 3.0 for v in m["min_dist_m"].values()), name
            assert all(v is None or 0.0 <= v < 2.5 for v in m["vel_diff_mps"].values()), name
    assert doc["methods"]["DWA"]["success_rate"] == 1.0  # an easy straight course
    assert all(v is None or math.isfinite(v) for v in doc["demonstration"]["min_dist_m"].values())
    assert "Table I" in (report / "tables.md").read_text()
    assert (report / "generalisation-straight" / "metrics.json").is_file()
    assert run_vagn("bundle-check", result.bundle).returncode == 0
    # nothing changed: every stage is skipped
    again = run_pipeline(pipeline, log=lambda _: None)
    assert again.ran == [] and len(again.skipped) == 7


def test_a_stage_runs_again_when_its_key_or_vagns_code_changes(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from vagn import pipeline

    out = tmp_path / "x.txt"
    calls: list[str] = []

    def work() -> None:
        calls.append("run")
        out.write_text("x")

    pipeline._Stages(tmp_path, lambda _: None).run("stage", "k", [out], work)
    pipeline._Stages(tmp_path, lambda _: None).run("stage", "k", [out], work)
    assert calls == ["run"]
    pipeline._Stages(tmp_path, lambda _: None).run("stage", "other", [out], work)
    assert calls == ["run", "run"]
    monkeypatch.setattr(pipeline, "_code_digest", lambda: "edited")
    pipeline._Stages(tmp_path, lambda _: None).run("stage", "other", [out], work)
    assert calls == ["run", "run", "run"]


def test_a_bad_pipeline_file_is_a_clear_error(tmp_path: Path) -> None:
    bad = tmp_path / "p.yaml"
    bad.write_text("out: x\ntrails: 3\n")
    with pytest.raises(VagnError, match="trails"):
        PipelineConfig.from_yaml(bad)
    proc = run_vagn("pipeline", bad)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
