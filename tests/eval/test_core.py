"""`vagn evaluate`'s trial seeds, and the evaluation end to end on a small simulated demo."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from tests.sim.courses import straight_course, straight_course_dict
from vagn.config import Config
from vagn.errors import VagnError
from vagn.eval.core import TRIAL_SEED_MIN, evaluate, trial_seeds
from vagn.eval.provenance import RECORDED_BY
from vagn.sim.course import course_sha256
from vagn.sim.world import Simulator


# ---------------------------------------------------------------------------------- seeds
def test_trial_seeds_never_meet_a_demonstration_seed() -> None:
    # every seed `vagn simulate --seed` or --demonstrator-seed could have been given up to
    # 10 000, against the trials of every evaluation seed up to 200
    demonstration_seeds = set(range(10_000))
    for seed in range(200):
        seeds = trial_seeds(seed, 20)
        assert len(set(seeds)) == 20
        assert all(TRIAL_SEED_MIN <= s < 2 * TRIAL_SEED_MIN for s in seeds)
        assert not demonstration_seeds & set(seeds)
        assert np.asarray(seeds, dtype=np.int64).tolist() == seeds  # an int64 holds them


def test_trial_seeds_are_a_pure_function_of_the_seed_and_grow_by_appending() -> None:
    assert trial_seeds(3, 10) == trial_seeds(3, 10)
    assert trial_seeds(3, 4) == trial_seeds(3, 10)[:4]  # more trials keep the first ones
    assert not set(trial_seeds(3, 10)) & set(trial_seeds(4, 10))
    with pytest.raises(VagnError, match="--seed"):
        trial_seeds(-1, 3)


def test_trial_0_does_not_replay_the_demonstration() -> None:
    """The bug this guards against: trial i used seed·1000 + i, so trial 0 of seed 0 drew the
    noise and lighting of the demo `vagn simulate --seed 0` recorded."""
    config = Config()
    sim = Simulator(straight_course(), config, render=True)
    demo = sim.reset(0)
    trial = sim.reset(trial_seeds(0, 1)[0])
    assert not np.array_equal(demo.scan_ranges_m, trial.scan_ranges_m)
    assert demo.image is not None and trial.image is not None
    assert not np.array_equal(demo.image, trial.image)


# ---------------------------------------------------------------------------------- evaluate
def _recorded_demo(small_demo: Path, root: Path, record: dict[str, Any] | None) -> Path:
    demo = root / "demo"
    shutil.copytree(small_demo, demo)
    manifest = json.loads((demo / "manifest.json").read_text())
    manifest[RECORDED_BY] = record
    (demo / "manifest.json").write_text(json.dumps(manifest))
    return demo


def _straight(root: Path) -> Path:
    path = root / "straight.yaml"
    path.write_text(yaml.safe_dump(straight_course_dict(length_m=8.0)))
    return path


@pytest.mark.parametrize(("demonstrator_seed", "recorded_seed"),
                         [(-1, 0), (TRIAL_SEED_MIN, 0), (None, TRIAL_SEED_MIN)])
def test_a_demonstration_seed_among_the_trials_is_refused(
        small_demo: Path, tmp_path: Path, demonstrator_seed: int | None,
        recorded_seed: int) -> None:
    course = straight_course()
    demo = _recorded_demo(small_demo, tmp_path, {
        "course": course.name, "course_sha256": course_sha256(course), "seed": recorded_seed})
    with pytest.raises(VagnError, match=r"in \[0, 2\^62\)"):
        evaluate(demo, tmp_path / "report", Config(), bundle_v=None, bundle_vg=None,
                 single_theta=None, course=_straight(tmp_path), trials=1, methods=("DWA",),
                 demonstrator_seed=demonstrator_seed)
    assert not (tmp_path / "report").exists()


@pytest.mark.slow
def test_the_evaluation_on_the_demos_own_course(small_demo: Path, tmp_path: Path) -> None:
    course = straight_course()
    demo = _recorded_demo(small_demo, tmp_path, {
        "course": course.name, "course_sha256": course_sha256(course), "seed": 0})
    docs = []
    for workers in (1, 2):
        out = tmp_path / f"report-{workers}"
        result = evaluate(demo, out, Config(), bundle_v=None, bundle_vg=None,
                          single_theta=None, course=_straight(tmp_path), trials=2, seed=5,
                          workers=workers, methods=("DWA",))
        assert result.reference == "demo" and result.trial_seeds == trial_seeds(5, 2)
        doc = json.loads((out / "metrics.json").read_text())
        doc.pop("evaluation_wall_s")
        docs.append(doc)
        rows = (out / "metrics.csv").read_text().splitlines()
        assert [int(r.split(",")[1]) for r in rows[1:]] == trial_seeds(5, 2)
    assert docs[0] == docs[1]  # the same report whatever the number of workers
    doc = docs[0]
    assert doc["reference"] == "demo" and doc["course_sha256"] == course_sha256(course)
    assert doc["contexts"]["names"] == list(course.context_names)
    assert doc["methods"]["DWA"]["success_rate"] == 1.0  # an easy straight course
    assert set(doc["methods"]["DWA"]["min_dist_m"]) == {"GH", "CN"}
    assert doc["methods"]["DWA"]["hostile_minus_nonhostile_m"] is not None


# ---------------------------------------------------------------------------------- methods
def test_the_eq1_rows_come_with_their_bundles(tmp_path: Path) -> None:
    from vagn.eval.core import default_methods
    from vagn.eval.methods import METHODS

    assert default_methods() == METHODS
    assert default_methods(bundle_vg_eq1=tmp_path) == METHODS + ("VAGN-VG-eq1",
                                                                 "VAGN-oracle-eq1")
    assert default_methods(tmp_path, tmp_path)[-3:] == ("VAGN-V-eq1", "VAGN-VG-eq1",
                                                        "VAGN-oracle-eq1")
    assert default_methods(bundle_vg_single=tmp_path) == METHODS + ("VAGN-VG-single",)
    assert default_methods(bundle_v_single=tmp_path, bundle_vg_single=tmp_path)[-2:] == (
        "VAGN-V-single", "VAGN-VG-single")


@pytest.mark.parametrize("method, flag", [("VAGN-VG-eq1", "--bundle-vg-eq1"),
                                          ("VAGN-oracle-eq1", "--bundle-vg-eq1"),
                                          ("VAGN-VG-single", "--bundle-vg-single"),
                                          ("VAGN-V-single", "--bundle-v-single")])
def test_an_eq1_row_without_its_bundle_is_refused(small_demo: Path, tmp_path: Path,
                                                  method: str, flag: str) -> None:
    with pytest.raises(VagnError, match=flag):
        evaluate(small_demo, tmp_path / "report", Config(), bundle_v=None, bundle_vg=None,
                 single_theta=None, course=_straight(tmp_path), trials=1, methods=(method,))
    assert not (tmp_path / "report").exists()
