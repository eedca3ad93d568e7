from __future__ import annotations

import dataclasses
import pickle
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from tests.conftest import run_vagn
from tests.tune.conftest import small_config
from vagn.config import Config
from vagn.errors import VagnError
from vagn.ingest import Demo
from vagn.planners.params import space_for
from vagn.planners.replay import build_steps
from vagn.segment.segments import Segmentation
from vagn.tune.cmaes import run_cmaes
from vagn.tune.core import tune
from vagn.tune.library import Library
from vagn.tune.objective import ContextObjective


def _objective(demo_dir: Path, context: str, config: Config) -> ContextObjective:
    demo = Demo.load(demo_dir)
    seg = Segmentation.load(demo_dir / "segments.yaml")
    labels = seg.labels(demo.stamp_ns)
    steps = build_steps(demo, config)
    chosen = [steps[i] for i in np.flatnonzero(labels == seg.contexts.index(context))]
    return ContextObjective(chosen, space_for("trajectory_planner"),
                            config.tune.free_names("trajectory_planner"),
                            dict(config.planner.fixed(config.robot)), 10.0, 1.0, 0.25)


def _as_demonstration(obj: ContextObjective, x: np.ndarray) -> ContextObjective:
    """The same steps, with the planner's own commands under parameters x as the demo."""
    cmds = obj.commands(x[None, :])[0]
    steps = [dataclasses.replace(s, command=(float(c[0]), float(c[2])))
             for s, c in zip(obj.steps, cmds)]
    return dataclasses.replace(obj, steps=steps)


def test_the_planner_reproduces_its_own_commands(small_demo: Path) -> None:
    obj = _objective(small_demo, "GO", small_config())
    own = _as_demonstration(obj, obj.start)
    assert own.losses(own.start[None, :])[0] == 0.0
    assert obj.losses(obj.start[None, :])[0] > 0.0  # the human is not the planner


@pytest.mark.slow
def test_true_parameters_are_tuned_back(small_demo: Path) -> None:
    """Identifiability: demonstrations made by the planner itself with random parameters.

    The issue's criteria, for every draw: mean |Δv| ≤ 0.02 m/s, mean |Δω| ≤ 0.05 rad/s and a
    loss ≤ 10% of the defaults'. With the default settings all 12 draws meet them (and all 36
    draws from seeds 300, 500 and 700 on). Without the sample-set screen of vagn.tune.cmaes 9
    of these 12 did (the sample set is a needle in two parameters at once: the sweeps alone
    left draw 4 at 24% of the defaults' loss with the wrong vtheta_samples); plain
    mixed-integer CMA-ES, without the sweeps either, 6 of 12."""
    config = Config()
    obj = _objective(small_demo, "GO", small_config())
    for draw in range(12):
        rng = np.random.default_rng(100 + draw)
        truth = rng.uniform(obj.lower, obj.upper)
        truth[obj.integer_indices] = np.round(truth[obj.integer_indices])
        demo = _as_demonstration(obj, truth)
        fit = run_cmaes(demo, budget=config.tune.budget, popsize=config.tune.popsize,
                        sigma0=config.tune.sigma0, seed=draw + 1)
        x = np.asarray([fit.values[n] for n in demo.free], dtype=np.float64)
        cmds = demo.commands(x[None, :])[0]
        dv = np.abs(cmds[:, 0] - demo.demo[:, 0]).mean()
        dw = np.abs(cmds[:, 2] - demo.demo[:, 1]).mean()
        ratio = fit.loss_tuned / fit.loss_default
        assert dv <= 0.02 and dw <= 0.05 and ratio <= 0.1, (draw, dv, dw, ratio)


def _library_bytes(path: Path) -> bytes:
    return path.read_bytes()


def test_same_seed_same_library_whatever_the_workers(small_demo: Path, tmp_path: Path) -> None:
    config = small_config(budget=30)
    a = tune(small_demo, tmp_path / "a.yaml", config, seed=3)
    b = tune(small_demo, tmp_path / "b.yaml", config, seed=3, workers=2)
    c = tune(small_demo, tmp_path / "c.yaml", config, seed=4)
    assert _library_bytes(a.path) == _library_bytes(b.path)
    assert _library_bytes(a.path) != _library_bytes(c.path)
    lib = Library.load(a.path)
    assert set(lib.contexts) == {"GO", "CO", "GH", "CN"}
    for name, entry in lib.contexts.items():
        assert entry.fit["loss_tuned"] <= entry.fit["loss_default"], name
        assert entry.fit["evaluations"] >= 30
    assert not (tmp_path / "a.yaml.checkpoint").exists()


def test_resume_after_a_kill_gives_the_identical_library(small_demo: Path,
                                                           tmp_path: Path) -> None:
    cfg_path = tmp_path / "c.yaml"
    cfg_path.write_text(yaml.safe_dump({"tune": {"min_steps": 10, "popsize": 6}}))
    args = ["tune", str(small_demo), "--config", str(cfg_path), "--budget", "90", "--seed", "5"]
    whole = run_vagn(*args, "--out", str(tmp_path / "whole.yaml"))
    assert whole.returncode == 0, whole.stderr
    out = tmp_path / "killed.yaml"
    proc = subprocess.Popen([sys.executable, "-m", "vagn", *args, "--out", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    checkpoints = Path(str(out) + ".checkpoint")
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None:
        if checkpoints.is_dir() and len(list(checkpoints.glob("*.pkl"))) >= 2:
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the run finished before it could be killed"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not out.exists()
    resumed = run_vagn(*args, "--out", str(out), "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert out.read_bytes() == (tmp_path / "whole.yaml").read_bytes()


def test_a_checkpoint_from_an_older_vagn_is_not_resumed_from(tmp_path: Path) -> None:
    from vagn.tune.cmaes import CHECKPOINT_VERSION, _load, _save

    path = tmp_path / "GO.pkl"
    _save(path, {"fingerprint": "f", "done": False})
    assert _load(path, "f") is not None
    path.write_bytes(pickle.dumps({"fingerprint": "f", "done": False,
                                   "version": CHECKPOINT_VERSION - 1}))
    assert _load(path, "f") is None
    path.write_bytes(pickle.dumps(["not", "a", "checkpoint"]))
    assert _load(path, "f") is None


def test_too_few_steps_is_an_error_or_a_flagged_fallback(small_demo: Path,
                                                          tmp_path: Path) -> None:
    with pytest.raises(VagnError, match="context '.*' has only .* steps"):
        tune(small_demo, tmp_path / "x.yaml", small_config(min_steps=100, budget=12))
    result = tune(small_demo, tmp_path / "y.yaml",
                  small_config(min_steps=50, budget=12, too_few_steps="default"))
    lib = Library.load(result.path)
    flagged = {n for n, e in lib.contexts.items() if e.fallback}
    assert flagged and all(lib.values(n) == lib.default for n in flagged)


def test_cli_tune_and_replay(small_demo: Path, tmp_path: Path) -> None:
    cfg = tmp_path / "c.yaml"
    cfg.write_text(yaml.safe_dump({"tune": {"min_steps": 10, "popsize": 6}}))
    lib = tmp_path / "lib.yaml"
    r = run_vagn("tune", str(small_demo), "--out", str(lib), "--config", str(cfg),
                 "--budget", "12")
    assert r.returncode == 0, r.stderr
    assert "loss (tuned)" in r.stdout
    r = run_vagn("replay", str(small_demo), "--library", str(lib), "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    rows = (tmp_path / "replay.csv").read_text().splitlines()
    assert len(rows) == Demo.load(small_demo).num_steps + 1
    assert (tmp_path / "replay.png").is_file()
    for args in (["replay", str(small_demo), "--library", str(lib), "--context", "XX"],
                 ["replay", str(small_demo), "--library", str(tmp_path / "none.yaml")],
                 ["tune", str(small_demo), "--out", str(lib), "--segments",
                  str(tmp_path / "none.yaml")],
                 ["tune", str(small_demo), "--out", str(lib), "--budget", "0"],
                 ["tune", str(small_demo), "--out", str(lib), "--planner", "teb"]):
        r = run_vagn(*args)
        assert r.returncode == 2 and "Traceback" not in r.stderr, (args, r.stderr)
