"""The closed-loop objective (`vagn.tune.closed_loop`) and the refinement (`vagn.tune.refine`,
`tune(..., closed_loop=True)`): starts, clearances against a brute-force reference, a rollout's
terms on known paths, collisions never winning, and the library both fits give — the same
whatever the workers, resumable, and exactly Eq. 1's with the refinement off."""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import run_vagn
from tests.tune.conftest import small_config
from vagn.config import ClosedLoopTuneConfig, Config
from vagn.sim import occupancy as oc
from vagn.sim.rebuilt import Rollout
from vagn.tune.closed_loop import (
    CandidateScore,
    ClosedLoopProblem,
    RolloutScore,
    Start,
    closest_approaches,
    context_segments,
    context_starts,
    score_candidate,
)
from vagn.tune.core import tune
from vagn.tune.library import Library


# ---------------------------------------------------------------------------------- starts
def test_segments_are_the_runs_of_a_label() -> None:
    labels = np.array([0, 0, 1, 1, 1, 0, 1, 2, 1, 1])
    assert context_segments(labels, 1) == [(2, 5), (6, 7), (8, 10)]
    assert context_segments(labels, 0) == [(0, 2), (5, 6)]
    assert context_segments(labels, 3) == []


def test_starts_every_few_seconds_with_a_stretch_and_every_third_held_out() -> None:
    """20 Hz, a 10 s segment of context 1 and a 0.5 s one: starts at 0, 2, 4, 6, 8 s of the
    long one (the last with 2 s ahead ≥ min_start_s), none in the short one; stretches of
    horizon_s; the 2nd and 5th held out."""
    cfg = ClosedLoopTuneConfig()
    labels = np.array([0] * 20 + [1] * 200 + [0] * 20 + [1] * 10 + [0] * 40)
    starts = context_starts(labels, 1, 20.0, np.zeros(0, dtype=np.int64), cfg, seed=0)
    assert [s.step for s in starts] == [20, 60, 100, 140, 180]
    assert [s.end_step for s in starts] == [80, 120, 160, 200, 219]
    assert [s.held_out for s in starts] == [False, True, False, False, True]
    assert [s.weight for s in starts] == [61, 61, 61, 61, 40]
    assert len({s.seed for s in starts}) == 5  # each start its own noise


def test_a_stretch_runs_past_the_closest_approach_it_holds() -> None:
    cfg = ClosedLoopTuneConfig()
    labels = np.ones(300, dtype=np.int64)
    # an approach 1 s before the stretch's end, and one 0.3 s after it (within past_obstacle_s)
    starts = context_starts(labels, 1, 20.0, np.array([40, 66]), cfg, seed=0)
    assert starts[0].step == 0 and starts[0].end_step == 66 + 10
    far = context_starts(labels, 1, 20.0, np.array([200]), cfg, seed=0)
    assert far[0].end_step == 60  # an approach later than that does not extend it


def test_a_context_shorter_than_a_start_has_none() -> None:
    labels = np.array([0] * 50 + [1] * 15 + [0] * 50)
    assert context_starts(labels, 1, 20.0, np.zeros(0, dtype=np.int64),
                          ClosedLoopTuneConfig(), seed=0) == []


def test_closest_approaches_are_local_minima_below_the_threshold() -> None:
    c = np.array([1.0, 0.9, 0.5, 0.9, 1.0, 1.0, 0.95, 1.0, 0.3, 0.3, 0.6])
    np.testing.assert_array_equal(closest_approaches(c, 2, 0.8), [2, 8, 9])


# ---------------------------------------------------------------------------------- scores
def wall_world(points: np.ndarray, res: float = 0.05) -> object:
    """What ClosedLoopProblem reads of a world: a grid whose cells holding points are
    occupied, and the points."""
    lo, hi = points.min(axis=0) - 3.0, points.max(axis=0) + 3.0
    frame = oc.GridFrame.covering(lo[0], lo[1], hi[0], hi[1], res)
    occupancy = np.zeros(frame.shape, dtype=np.int8)
    row, col = frame.cell_of(points)
    occupancy[row, col] = oc.OCCUPIED

    class _World:
        ticks_per_step = 5

    w = _World()
    w.frame, w.occupancy, w.cells = frame, occupancy, oc.CellPoints.of(points, frame)
    return w


class _Problem(ClosedLoopProblem):
    """The scoring of ClosedLoopProblem on a straight demo past a wall of points."""

    def __init__(self) -> None:
        self.config = Config()
        self.cfg = self.config.tune.closed_loop
        x = np.arange(0.0, 4.0001, 0.05)  # 0.5 m/s at 10 Hz
        self.poses = np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])
        self.velocity = np.tile([0.5, 0.0], (len(x), 1))
        self.stamp_s = x / 0.5
        self.footprint = np.asarray(self.config.robot.footprint, dtype=np.float64)
        wall = np.arange(-1.0, 5.0, 0.01)
        self.world = wall_world(np.column_stack([wall, np.full_like(wall, 1.0)]))  # type: ignore[assignment]
        self.clearance = self.clearances_m(self.poses)


def _rollout(poses: np.ndarray, v: float, outcome: str = "until") -> Rollout:
    n = len(poses)
    return Rollout(outcome, np.arange(n) * 0.1, poses, np.tile([v, 0.0], (n, 1)),
                   np.tile([v, 0.0], (n, 1)), False, 0)


def test_the_demonstration_itself_scores_zero_and_an_offset_scores_its_terms() -> None:
    p = _Problem()
    start = Start(0, len(p.poses) - 1, 0, float(len(p.poses)), False, 0)
    same = p.score(_rollout(p.poses, 0.5), start)
    assert same.loss == pytest.approx(0.0, abs=1e-9) and same.progress_share == 1.0
    shifted = p.poses + [0.0, 0.2, 0.0]  # 0.2 m nearer the wall, 0.1 m/s too fast
    r = p.score(_rollout(shifted, 0.6), start)
    assert r.path_m == pytest.approx(0.2, abs=1e-9)
    assert r.speed == pytest.approx(0.1, abs=1e-9)  # sqrt(weight_v · 0.1²), weight_v = 1
    assert r.clearance_m == pytest.approx(0.2, abs=1e-6)
    w = p.cfg.weights
    assert r.loss == pytest.approx(w.path * 0.2 + w.speed * 0.1 + w.clearance * r.clearance_m)
    half = p.score(_rollout(p.poses[: len(p.poses) // 2 + 1], 0.5, "stalled"), start)
    assert half.progress_share == pytest.approx(0.5, abs=1e-9)
    assert half.loss > w.not_arrived * 0.5 - 1e-9  # half the stretch not driven


def test_a_candidate_that_collides_never_wins(monkeypatch: pytest.MonkeyPatch) -> None:
    """The worst collision-free candidate's loss stays below one collision's penalty."""
    p = _Problem()
    starts = [Start(0, 40, 0, 41.0, False, 0), Start(40, 80, 0, 41.0, False, 1)]

    def rollout(controller: object, start: Start) -> Rollout:
        return _rollout(p.poses[start.step:start.end_step + 1], 0.5)

    def score(rollout: Rollout, start: Start, collide: bool) -> RolloutScore:
        worst = p.cfg.weights.not_arrived + 3 * p.cfg.clearance_cap_m + 5.0
        return RolloutScore(start.step, "collision" if collide else "timeout", 10, 1.0, 1.0,
                            1.0, 1.0, 0.0, collide, 0.1 if collide else worst)

    monkeypatch.setattr(p, "controller", lambda values: None)
    monkeypatch.setattr(p, "rollout", rollout)
    monkeypatch.setattr(p, "score", lambda r, s: score(r, s, s.step == 40))
    colliding = score_candidate(p, {}, starts)
    monkeypatch.setattr(p, "score", lambda r, s: score(r, s, False))
    bad = score_candidate(p, {}, starts)
    assert isinstance(colliding, CandidateScore) and colliding.collisions == 1
    assert bad.collisions == 0 and bad.loss < colliding.loss


# ---------------------------------------------------------------------------------- tune
def _closed_loop_config(**closed_loop: object) -> Config:
    return small_config(budget=24, closed_loop={"budget": 12, "popsize": 6,
                                                "finalists": 2, **closed_loop})


@pytest.fixture(scope="module")
def demo_copy(small_demo: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The small demo copied (the refinement writes the demo's world into it)."""
    out = tmp_path_factory.mktemp("closed-loop") / "demo"
    shutil.copytree(small_demo, out)
    return out


def test_the_refined_library_records_both_fits_and_eq1_stays_exact(demo_copy: Path,
                                                                  tmp_path: Path) -> None:
    config = _closed_loop_config()
    off = tune(demo_copy, tmp_path / "eq1.yaml", config, seed=3, workers=1)
    on = tune(demo_copy, tmp_path / "cl.yaml", config, seed=3, workers=2, closed_loop=True,
              eq1_out=tmp_path / "cl_eq1.yaml")
    # Eq. 1 alone is reproducible: the refinement's Eq. 1 library is the one off writes
    assert (tmp_path / "cl_eq1.yaml").read_bytes() == (tmp_path / "eq1.yaml").read_bytes()
    assert not any("closed_loop" in e.fit for e in off.library.contexts.values())
    assert (demo_copy / "world" / "manifest.json").is_file()  # the demo's world, written once
    lib = Library.load(tmp_path / "cl.yaml")
    refined = 0
    for name, entry in lib.contexts.items():
        record = entry.fit["closed_loop"]
        assert record["eq1_parameters"] == off.library.contexts[name].parameters
        if record["fallback"]:  # fewer than two starts: nothing to select on, Eq. 1 kept
            assert record["starts"] < 2 and "start" in record["why"]
            assert entry.parameters == off.library.contexts[name].parameters
            continue
        refined += 1
        assert record["evaluations"] >= 12 and record["starts"] >= 2
        # selected on the held-out starts: never worse there than Eq. 1's set
        assert record["held_out"] >= 1
        assert record["holdout_refined"]["loss"] <= record["holdout_eq1"]["loss"]
        if record["chosen"] == "eq1":
            assert entry.parameters == off.library.contexts[name].parameters
    assert refined >= 1
    assert lib.meta["closed_loop"]["weights"] == config.to_dict()["tune"]["closed_loop"][
        "weights"]
    # the same seed, one worker: the same library
    again = tune(demo_copy, tmp_path / "cl1.yaml", config, seed=3, workers=1, closed_loop=True)
    assert again.path.read_bytes() == (tmp_path / "cl.yaml").read_bytes()
    assert on.closed_loop_table() and not off.closed_loop_table()


def test_resume_continues_the_refinement_to_the_same_library(demo_copy: Path, tmp_path: Path,
                                                             monkeypatch: pytest.MonkeyPatch
                                                             ) -> None:
    """A run killed after its first closed-loop generation resumes from the checkpoint."""
    import vagn.tune.refine as refine_mod

    config = _closed_loop_config()
    whole = tune(demo_copy, tmp_path / "a.yaml", config, seed=5, closed_loop=True)
    calls = {"n": 0}
    real = refine_mod.ClosedLoopObjective.scores

    def dying(self: object, population: np.ndarray) -> list[object]:
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        return real(self, population)  # type: ignore[arg-type]

    monkeypatch.setattr(refine_mod.ClosedLoopObjective, "scores", dying)
    with pytest.raises(KeyboardInterrupt):
        tune(demo_copy, tmp_path / "b.yaml", config, seed=5, closed_loop=True)
    assert list((tmp_path / "b.yaml.checkpoint").glob("*.closed_loop.pkl"))
    monkeypatch.setattr(refine_mod.ClosedLoopObjective, "scores", real)
    resumed = tune(demo_copy, tmp_path / "b.yaml", config, seed=5, closed_loop=True,
                   resume=True)
    assert resumed.path.read_bytes().replace(b"b.yaml", b"a.yaml") == \
        whole.path.read_bytes()


def test_cli_tune_closed_loop(demo_copy: Path, tmp_path: Path) -> None:
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text("tune:\n  min_steps: 10\n  popsize: 6\n  budget: 12\n  closed_loop:\n"
                   "    budget: 6\n    popsize: 6\n    finalists: 1\n")
    r = run_vagn("tune", str(demo_copy), "--out", str(tmp_path / "lib.yaml"), "--config",
                 str(cfg), "--closed-loop", "--eq1-out", str(tmp_path / "eq1.yaml"))
    assert r.returncode == 0, r.stderr
    assert "closed loop" in r.stdout and (tmp_path / "eq1.yaml").is_file()
    assert "closed_loop" in (tmp_path / "lib.yaml").read_text()


def test_perturbed_starts_are_the_same_for_every_candidate_and_share_the_weight(
        monkeypatch: pytest.MonkeyPatch) -> None:
    p = _Problem()
    p.cfg = dataclasses.replace(p.cfg, perturbations=3, perturb_xy_m=0.05,
                                perturb_yaw_rad=0.05)
    start = Start(0, 40, 0, 41.0, False, seed=7)
    poses = p.start_poses(start)
    assert poses[0] is None and len(poses) == 3 and poses == p.start_poses(start)
    for x, y, yaw in poses[1:]:  # type: ignore[misc]
        assert abs(x - p.poses[0, 0]) <= 0.05 and abs(y - p.poses[0, 1]) <= 0.05
        assert abs(yaw - p.poses[0, 2]) <= 0.05
    assert p.start_poses(dataclasses.replace(start, seed=8))[1] != poses[1]
    driven: list[object] = []

    def rollout(controller: object, s: Start, pose: object = None) -> Rollout:
        driven.append(pose)
        return _rollout(p.poses[s.step:s.end_step + 1], 0.5)

    monkeypatch.setattr(p, "controller", lambda values: None)
    monkeypatch.setattr(p, "rollout", rollout)
    score = score_candidate(p, {}, [start])
    assert driven == poses and len(score.rollouts) == 3
    assert score.loss == pytest.approx(np.mean([r.loss for r in score.rollouts]))


def test_a_demo_whose_world_cannot_be_rebuilt_is_refused_with_nothing_written(
        small_demo: Path, tmp_path: Path) -> None:
    """Too few scans: `vagn tune --closed-loop` says so in one line, exit 2, before the Eq. 1
    search writes anything (no library, no checkpoints, no world, no Eq. 1 library)."""
    from tests.sim.test_rebuilt import write_variant
    from vagn.ingest import Demo

    ranges = np.asarray(Demo.load(small_demo).scan_ranges).copy()
    ranges[Config().world.min_scans - 1:] = np.inf
    few = write_variant(small_demo, tmp_path / "few", scan_ranges=ranges)
    shutil.copy(small_demo / "segments.yaml", few / "segments.yaml")
    before = sorted(p.name for p in few.iterdir())
    r = run_vagn("tune", str(few), "--out", str(tmp_path / "lib.yaml"), "--closed-loop",
                 "--eq1-out", str(tmp_path / "eq1.yaml"))
    assert r.returncode == 2, r.stderr
    err = r.stderr.strip()
    assert err.startswith("error: ") and "\n" not in err and "too few scans" in err
    assert sorted(p.name for p in few.iterdir()) == before
    assert not any(tmp_path.glob("lib.yaml*")) and not (tmp_path / "eq1.yaml").exists()
