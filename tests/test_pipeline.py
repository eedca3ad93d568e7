"""The whole pipeline end to end on a short course with small budgets (slow: ~3 minutes)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import yaml

from tests.conftest import run_vagn
from tests.sim.courses import straight_course_dict
from vagn.config import Config
from vagn.errors import VagnError
from vagn.pipeline import PipelineConfig, run_pipeline
from vagn.tune.library import Library

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[1]


def _setup(tmp: Path, seed: int = 0) -> Path:
    course = tmp / "straight.yaml"
    course.write_text(yaml.safe_dump(straight_course_dict(length_m=10.0)))
    config = yaml.safe_load((ROOT / "configs" / "jackal.yaml").read_text())
    config["tune"].update({"popsize": 6, "min_steps": 10})
    config["tune"]["closed_loop"].update({"budget": 12, "popsize": 6, "finalists": 2})
    config["context"].update({"guard_steps": 2, "patience": 3})
    # the odometry drifts as by default, but the localiser's map→odom is exact: the report's
    # demonstration row is then the demonstrator's own clearance, which the test checks to
    # 5 cm (with the localiser's noise, 5 cm a axis, the reference carries that error too)
    config["sim"]["localiser"].update({"noise_xy_std_m": 0.0, "noise_yaw_std_rad": 0.0})
    (tmp / "config.yaml").write_text(yaml.safe_dump(config))
    pipeline = tmp / "pipeline.yaml"
    # 48 evaluations per context: with 24, CMA-ES's first draws can leave a context with a set
    # that replays a little better than the default and crawls in the closed loop (seed 2: CN's
    # max_vel_x 0.23 m/s, and both VAGN-oracle trials ran out of time there)
    pipeline.write_text(yaml.safe_dump({
        "out": "run", "config": "config.yaml", "course": "straight.yaml", "seed": seed,
        "workers": 2, "budget": 48, "epochs": 3, "trials": 2, "full": True,
        "generalisation": {"course": "straight.yaml", "trials": 1},
    }))
    return pipeline


def test_the_pipeline_runs_every_stage_and_reports(tmp_path: Path) -> None:
    pipeline = _setup(tmp_path)
    result = run_pipeline(pipeline, log=lambda _: None)
    assert result.ran == ["simulate", "ingest", "segment", "tune", "train", "export",
                          "evaluate"]
    assert list(result.wall_s) == result.ran  # each stage's wall time, logged at the end
    assert all(v is not None and v > 0 for v in result.wall_s.values())
    report = result.report
    for name in ("metrics.json", "metrics.csv", "tables.md", "trajectories.png",
                 "closeups.png", "speed.png"):
        assert (report / name).is_file(), name
    doc = json.loads((report / "metrics.json").read_text())
    assert doc["course"] == "straight" and doc["trials"] == 2
    methods = doc["methods"]
    # the full pipeline: every row, the Eq. 1 library's and the single-frame predictors' too
    assert set(methods) == {"DWA", "E2E-G", "E2E-V", "E2E-VG", "VAGN-V", "VAGN-VG",
                            "single-theta", "VAGN-oracle", "VAGN-VG-eq1", "VAGN-oracle-eq1",
                            "VAGN-V-eq1", "VAGN-V-single", "VAGN-VG-single"}
    from vagn.runtime.model_file import ContextModel

    assert ContextModel(result.out / "model_vg.onnx").memory.enabled
    assert not ContextModel(result.out / "model_vg_single.onnx").memory.enabled
    for name, m in methods.items():
        assert 0.0 <= m["success_rate"] <= 1.0, name
        if m["n_success"]:
            # two paths from the same start to the same goal inside the 3 m wide corridor
            assert 0.0 <= m["hausdorff_m"] < 3.0, name
            where = m["hausdorff_where"]  # the contexts that set it, one count per success
            assert set(where) <= {"GO", "CO", "GH", "CN"} and sum(where.values()) == m["n_success"]
            # a success touches no bin; each bin stands 0.15 m off the middle of the corridor,
            # so no footprint passes it farther than 1.3 m from its surface
            assert all(v is None or 0.0 < v < 1.3 for v in m["min_dist_m"].values()), name
            assert all(v is None or 0.0 <= v < 2.5 for v in m["vel_diff_mps"].values()), name
    assert all(v is None or math.isfinite(v) for v in doc["demonstration"]["min_dist_m"].values())

    # What the straight course must show (tests/sim/courses.py: grass, then cement; a hostile
    # bin on the grass, GH, and a nonhostile one on the cement, CN).
    demonstrator = Config.from_yaml(tmp_path / "config.yaml").sim.demonstrator
    # The demonstrator passes each bin at its class's clearance (footprint to bin surface).
    shown = doc["demonstration"]["min_dist_m"]
    assert shown["GH"] == pytest.approx(demonstrator.clearance_m["hostile"], abs=0.05)
    assert shown["CN"] == pytest.approx(demonstrator.clearance_m["nonhostile"], abs=0.05)
    # move_base with the default set gets through this easy course, and so does every VAGN row.
    for name in ("DWA", "VAGN-V", "VAGN-VG", "VAGN-oracle", "VAGN-VG-eq1", "VAGN-oracle-eq1",
                 "VAGN-V-single", "VAGN-VG-single"):
        assert methods[name]["success_rate"] == 1.0, name
    # The demonstrator drives open grass at 0.6 m/s and open cement at 1.4 m/s, above the
    # default set's max_vel_x (0.5); on open ground the planner drives at max_vel_x, so tuning
    # raises it there, more on the cement.
    refined = Library.load(result.out / "library.yaml")  # the refinement records both fits
    assert all("closed_loop" in e.fit for e in refined.contexts.values())
    library = Library.load(result.out / "library_eq1.yaml")
    default_v = library.default["max_vel_x"]
    tuned_v = {c: library.contexts[c].parameters["max_vel_x"] for c in ("GO", "CO")}
    assert default_v < tuned_v["GO"] < tuned_v["CO"], (default_v, tuned_v)
    # VAGN-oracle switches to those sets on the open ground, so it drives nearer the
    # demonstrated speed there than DWA (with the default set throughout); on the cement by
    # far (there DWA is 0.8 m/s slower than the demonstration), on the grass by less (0.1).
    oracle, dwa = methods["VAGN-oracle"]["vel_diff_mps"], methods["DWA"]["vel_diff_mps"]
    assert oracle["CO"] < dwa["CO"] - 0.1, (oracle, dwa)
    assert oracle["GO"] < dwa["GO"], (oracle, dwa)

    assert "Table I" in (report / "tables.md").read_text()
    assert (report / "generalisation-straight" / "metrics.json").is_file()
    assert run_vagn("bundle-check", result.bundle).returncode == 0
    # nothing changed: every stage is skipped
    lines: list[str] = []
    again = run_pipeline(pipeline, log=lines.append)
    assert again.ran == [] and len(again.skipped) == 7
    # a skipped stage reports the wall time of the run that made its outputs
    assert again.wall_s == pytest.approx(result.wall_s, abs=1e-3)
    assert lines[-9] == "stage wall times:" and "(skipped: up to date" in lines[-2]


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
