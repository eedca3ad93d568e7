"""`vagn export` and `vagn bundle-check`: the bundle's files, clamping, hashes, tampering."""

from __future__ import annotations

import dataclasses
import glob
import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml

from tests.conftest import run_vagn
from tests.runtime.conftest import make_library
from vagn.config import Config
from vagn.errors import VagnError
from vagn.planners.params import INFLATION, space_for
from vagn.runtime import bundle as bundle_mod
from vagn.runtime.bundle import check_bundle, export_bundle, load_bundle
from vagn.runtime.library_file import load_library
from vagn.runtime.ros_params import inflation_table, planner_table
from vagn.tune.library import Library

CONTEXTS = ["GO", "CO", "GH", "CN"]  # the small demo's, as the V model knows them


@pytest.fixture
def tp_library(tmp_path: Path) -> Path:
    make_library(tmp_path / "library.yaml", "trajectory_planner", CONTEXTS)
    return tmp_path / "library.yaml"


@pytest.fixture
def dwa_library(tmp_path: Path) -> Path:
    make_library(tmp_path / "library_dwa.yaml", "dwa_local_planner", CONTEXTS)
    return tmp_path / "library_dwa.yaml"


def _yaml(path: Path) -> dict:
    data = yaml.safe_load(path.read_text())
    assert isinstance(data, dict), path
    return data


def test_a_trajectory_planner_bundle(tp_library: Path, v_model: Path, tmp_path: Path) -> None:
    config = Config().with_overrides(local_costmap={"inflation_layer": "inflation_layer"})
    result = export_bundle(tp_library, v_model, tmp_path / "bundle", config)
    out = result.out
    assert result.contexts == CONTEXTS and not result.clamped and not result.nav2
    for rel in ("manifest.json", "README.md", "runtime.yaml", "library.yaml", "model.onnx",
                "model.pt", "ros1/base.yaml", "ros1/default.yaml",
                "python/vagn/runtime/ros1_node.py", "python/vagn/errors.py"):
        assert (out / rel).is_file(), rel
    assert not (out / "nav2").exists()
    lib = Library.load(tp_library)
    for ctx in [None, *CONTEXTS]:
        rel = "ros1/default.yaml" if ctx is None else f"ros1/contexts/{ctx}.yaml"
        doc = _yaml(out / rel)
        assert set(doc) == {"TrajectoryPlannerROS", "local_costmap"}
        assert set(doc["local_costmap"]) == {"inflation_layer"}  # the config's name
        values = lib.values(ctx)
        planner = doc["TrajectoryPlannerROS"]
        assert planner == lib.space.planner_params(values)
        assert planner["min_vel_theta"] == -planner["max_vel_theta"]
        assert isinstance(planner["vx_samples"], int)
        assert set(planner) <= set(planner_table("trajectory_planner"))
        assert doc["local_costmap"]["inflation_layer"] == {
            "inflation_radius": values["inflation_radius"]}
    base = _yaml(out / "ros1/base.yaml")
    assert base["controller_frequency"] == 20.0 and base["TrajectoryPlannerROS"]["dwa"] is True
    assert base["local_costmap"]["inflation_layer"]["cost_scaling_factor"] == 10.0
    runtime = _yaml(out / "runtime.yaml")
    assert runtime["servers"] == {"planner": "/move_base/TrajectoryPlannerROS",
                                  "inflation": "/move_base/local_costmap/inflation_layer"}
    assert runtime["policy"]["rate_hz"] == 5.0 and runtime["modality"] == "v"
    readme = (out / "README.md").read_text()
    assert "no faithful counterpart" in readme and "Nothing: every value" in readme
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["contexts"] == CONTEXTS and manifest["namespace"] == "TrajectoryPlannerROS"
    assert set(manifest["files"]) == {
        str(p.relative_to(out)) for p in out.rglob("*") if p.is_file()} - {"manifest.json"}
    report = check_bundle(out)
    assert report.models == ["model.onnx", "model.pt"] and report.contexts == CONTEXTS
    loaded = load_bundle(out)
    assert loaded.sets["GO"].planner == _yaml(out / "ros1/contexts/GO.yaml")[
        "TrajectoryPlannerROS"]


def test_a_dwa_bundle_has_nav2_files_mapped_as_the_spec_says(dwa_library: Path, v_model: Path,
                                                             tmp_path: Path) -> None:
    result = export_bundle(dwa_library, v_model, tmp_path / "bundle", Config())
    out = result.out
    assert result.nav2
    lib = Library.load(dwa_library)
    base = _yaml(out / "ros1/base.yaml")["DWAPlannerROS"]
    for ctx in [None, *CONTEXTS]:
        values = lib.values(ctx)
        sub = "default.yaml" if ctx is None else f"contexts/{ctx}.yaml"
        ros1 = _yaml(out / "ros1" / sub)
        assert ros1["DWAPlannerROS"]["vth_samples"] == values["vth_samples"]
        assert ros1["DWAPlannerROS"]["max_vel_trans"] == values["max_vel_x"]
        assert ros1["local_costmap"]["inflater_layer"]["inflation_radius"] == values[
            "inflation_radius"]
        nav2 = _yaml(out / "nav2" / sub)
        follow = nav2["controller_server"]["ros__parameters"]["FollowPath"]
        assert follow["plugin"] == "dwb_core::DWBLocalPlanner"
        assert follow["max_vel_x"] == values["max_vel_x"]
        assert follow["max_speed_xy"] == values["max_vel_x"]
        assert follow["vtheta_samples"] == values["vth_samples"] and "vth_samples" not in follow
        assert follow["PathDist.scale"] == follow["PathAlign.scale"] == pytest.approx(
            2 * values["path_distance_bias"])
        assert follow["GoalDist.scale"] == follow["GoalAlign.scale"] == pytest.approx(
            2 * values["goal_distance_bias"])
        assert follow["BaseObstacle.scale"] == pytest.approx(values["occdist_scale"])
        assert follow["acc_lim_x"] == base["acc_lim_x"] == 10.0
        assert follow["decel_lim_x"] == -10.0 and follow["decel_lim_theta"] == -20.0
        assert follow["linear_granularity"] == base["sim_granularity"]
        assert follow["angular_granularity"] == base["angular_sim_granularity"]
        assert follow["min_speed_theta"] == 0.4  # DWAPlanner's default: the library fixes none
        assert follow["trajectory_generator_name"] == "dwb_plugins::LimitedAccelGenerator"
        params = nav2["controller_server"]["ros__parameters"]
        assert params["controller_frequency"] == 20.0
        layers = nav2["local_costmap"]["local_costmap"]["ros__parameters"]
        assert layers == {"inflation_layer": {"cost_scaling_factor": 10.0,
                                              "inflation_radius": values["inflation_radius"]}}
    assert "nav2/*.yaml" in (out / "README.md").read_text()
    check_bundle(out)


def test_values_beyond_the_robot_limits_are_clamped_and_listed(tp_library: Path, v_model: Path,
                                                               tmp_path: Path) -> None:
    data = _yaml(tp_library)
    data["contexts"]["GH"]["parameters"]["occdist_scale"] = 7.5  # beyond BaseLocalPlanner's 5
    (tmp_path / "edited.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
    config = Config().with_overrides(robot={"max_vel_x_mps": 0.9, "max_vel_theta_radps": 1.5})
    result = export_bundle(tmp_path / "edited.yaml", v_model, tmp_path / "bundle", config)
    lib = load_library(tmp_path / "edited.yaml")
    expected = {(c, "max_vel_x") for c in [*CONTEXTS, "default set"]
                if lib.values(None if c == "default set" else c)["max_vel_x"] > 0.9}
    expected |= {(c, "max_vel_theta") for c in [*CONTEXTS, "default set"]
                 if lib.values(None if c == "default set" else c)["max_vel_theta"] > 1.5}
    expected |= {("GH", "occdist_scale")}
    assert {(c.set, c.parameter) for c in result.clamped} == expected
    assert len(expected) >= 4
    for c in result.clamped:
        doc = _yaml(result.out / ("ros1/default.yaml" if c.set == "default set"
                                  else f"ros1/contexts/{c.set}.yaml"))["TrajectoryPlannerROS"]
        assert doc[c.parameter] == c.clamped_to
        if c.parameter == "max_vel_theta":
            assert doc["min_vel_theta"] == -c.clamped_to
    gh = next(c for c in result.clamped if c.parameter == "occdist_scale")
    assert gh.clamped_to == 5.0 and "TrajectoryPlannerROS range" in gh.limit
    manifest = json.loads((result.out / "manifest.json").read_text())
    assert len(manifest["clamped"]) == len(expected)
    readme = (result.out / "README.md").read_text()
    assert all(c.describe() in readme for c in result.clamped)
    assert "clamped" in result.summary()


def _edit_yaml(path: Path) -> None:
    doc = _yaml(path)
    doc["TrajectoryPlannerROS"]["max_vel_x"] = 1.9
    path.write_text(yaml.safe_dump(doc))


@pytest.mark.parametrize(
    ("tamper", "message"),
    [
        (lambda b: _edit_yaml(b / "ros1/contexts/GO.yaml"), "GO.yaml: sha256 differs"),
        (lambda b: (b / "model.onnx").write_bytes((b / "model.onnx").read_bytes()[:-7]),
         "model.onnx: sha256 differs"),
        (lambda b: (b / "ros1/contexts/CN.yaml").unlink(), "CN.yaml: listed in the manifest"),
        (lambda b: (b / "ros1/contexts/XX.yaml").write_text("{}\n"), "XX.yaml: not listed"),
        (lambda b: (b / "manifest.json").write_text("{"), "not valid JSON"),
    ],
)
def test_a_tampered_bundle_fails_the_check(tp_library: Path, v_model: Path, tmp_path: Path,
                                           tamper, message: str) -> None:
    out = export_bundle(tp_library, v_model, tmp_path / "bundle", Config()).out
    (out / "python/vagn/__pycache__").mkdir()  # left by a run of the node: not a change
    (out / "python/vagn/__pycache__/errors.cpython-38.pyc").write_bytes(b"x")
    check_bundle(out)
    tamper(out)
    with pytest.raises(VagnError, match=message):
        check_bundle(out)
    with pytest.raises(VagnError, match=message):
        load_bundle(out)  # the node refuses it too


def _rehash(out: Path) -> None:
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["files"] = bundle_mod._hash_tree(out)
    (out / "manifest.json").write_text(json.dumps(manifest))


def test_the_check_reads_every_format_even_with_good_hashes(tp_library: Path, v_model: Path,
                                                            vg_terrain_model: Path,
                                                            tmp_path: Path) -> None:
    out = export_bundle(tp_library, v_model, tmp_path / "bundle", Config()).out
    saved = out.with_name("saved")
    shutil.copytree(out, saved)

    def fresh() -> Path:
        shutil.rmtree(out)
        shutil.copytree(saved, out)
        return out

    def other_model(b: Path) -> None:
        for suffix in (".pt", ".onnx"):
            shutil.copyfile(vg_terrain_model.with_suffix(suffix), b / f"model{suffix}")

    cases = [
        # the model's contexts are not the library's
        (other_model, r"model.onnx: the model's contexts \(grass, cement\) are not the"),
        (lambda b: (b / "library.yaml").write_text((b / "library.yaml").read_text().replace(
            "GO:", "GX:")), "are not the library's contexts"),
        # a name the planner's server does not know
        (lambda b: (b / "ros1/contexts/GO.yaml").write_text((b / "ros1/contexts/GO.yaml")
         .read_text().replace("vx_samples", "vx_sampels")), "unknown parameter 'vx_sampels'"),
        # outside the server's range: the robot would clamp it, the bundle must not hold it
        (lambda b: _edit_yaml_value(b / "ros1/default.yaml", "occdist_scale", 9.0), "outside"),
        (lambda b: (b / "runtime.yaml").write_text("format_version: 1\n"), "runtime.yaml"),
        (lambda b: (b / "ros1/base.yaml").write_text("a: [\n"), "not valid YAML"),
    ]
    for edit, message in cases:
        b = fresh()
        edit(b)
        _rehash(b)
        with pytest.raises(VagnError, match=message):
            check_bundle(b)


def _edit_yaml_value(path: Path, name: str, value: float) -> None:
    doc = _yaml(path)
    doc["TrajectoryPlannerROS"][name] = value
    path.write_text(yaml.safe_dump(doc))


def test_export_refuses_a_model_of_other_contexts(v_model: Path, tmp_path: Path) -> None:
    make_library(tmp_path / "lib.yaml", "trajectory_planner", ["grass", "cement"])
    with pytest.raises(VagnError, match="not the library's"):
        export_bundle(tmp_path / "lib.yaml", v_model, tmp_path / "bundle", Config())
    assert not (tmp_path / "bundle").exists()
    make_library(tmp_path / "lib2.yaml", "trajectory_planner", CONTEXTS)
    (tmp_path / "model.pt").write_bytes(v_model.read_bytes())  # no model.onnx beside it
    with pytest.raises(VagnError, match="model.onnx not found"):
        export_bundle(tmp_path / "lib2.yaml", tmp_path / "model.pt", tmp_path / "bundle",
                      Config())
    export_bundle(tmp_path / "lib2.yaml", v_model, tmp_path / "bundle", Config())
    with pytest.raises(VagnError, match="--force"):
        export_bundle(tmp_path / "lib2.yaml", v_model, tmp_path / "bundle", Config())
    export_bundle(tmp_path / "lib2.yaml", v_model, tmp_path / "bundle", Config(), force=True)


@pytest.mark.parametrize("planner", ["trajectory_planner", "dwa_local_planner"])
def test_the_runtime_reader_agrees_with_vagn_tune(tmp_path: Path, planner: str) -> None:
    written = make_library(tmp_path / "lib.yaml", planner, CONTEXTS, layer="inflater")
    data = _yaml(tmp_path / "lib.yaml")
    data["contexts"]["CN"]["fallback"] = True
    (tmp_path / "lib.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
    ours, theirs = load_library(tmp_path / "lib.yaml"), Library.load(tmp_path / "lib.yaml")
    assert ours.planner == theirs.planner and tuple(ours.names) == theirs.names
    assert ours.inflation_layer == theirs.inflation_layer == "inflater"
    assert list(ours.contexts) == list(theirs.contexts) == CONTEXTS
    assert ours.fallback == {c: e.fallback for c, e in theirs.contexts.items()}
    assert ours.fixed == theirs.fixed == written.fixed
    space = theirs.space
    for ctx in [None, *CONTEXTS]:
        values = ours.values(ctx)
        assert values == theirs.values(ctx)
        assert {k: type(v) for k, v in values.items()} == {
            k: type(v) for k, v in theirs.values(ctx).items()}
        assert ours.planner_values(values) == space.planner_params(values)
        assert ours.inflation_values(values) == space.inflation_params(values)
    for edit, message in [(lambda d: d["default"].update(vx_samples=4.5), "integer"),
                          (lambda d: d["default"].pop("occdist_scale"), "exactly"),
                          (lambda d: d.update(planner="teb"), "unknown planner"),
                          (lambda d: d.update(format_version=2), "format_version"),
                          (lambda d: d["parameters"].append("speed"), "unknown")]:
        bad = _yaml(tmp_path / "lib.yaml")
        edit(bad)
        (tmp_path / "bad.yaml").write_text(yaml.safe_dump(bad))
        with pytest.raises(VagnError, match=message):
            load_library(tmp_path / "bad.yaml")
        with pytest.raises(VagnError, match=message):
            Library.load(tmp_path / "bad.yaml")


@pytest.mark.parametrize("planner", ["trajectory_planner", "dwa_local_planner"])
def test_the_server_descriptions_cover_the_tuning_spaces(planner: str) -> None:
    """Every tuned parameter is a dynamic_reconfigure parameter of the server it goes to, of
    the same kind, and the tuning's idea of ROS's range is the server's."""
    cfg, inflation = planner_table(planner), inflation_table()
    for p in space_for(planner).parameters:
        desc = inflation[p.name] if p.location == INFLATION else cfg[p.name]
        assert desc.type == ("int" if p.integer else "double"), p.name
        assert desc.default == p.ros_default, p.name
        lo, hi = p.ros_range
        assert desc.min <= lo and hi <= desc.max, p.name  # the box stays inside the server's
        if planner == "trajectory_planner":
            assert (desc.min, desc.max) == (lo, hi), p.name


def test_the_cli_exports_and_checks(tp_library: Path, v_model: Path, tmp_path: Path) -> None:
    out = tmp_path / "bundle"
    done = run_vagn("export", "--library", tp_library, "--model", v_model, "--out", out,
                    "--inflation-layer", "inflater")
    assert done.returncode == 0, done.stderr
    assert (out / "ros1/default.yaml").is_file()
    assert "inflater" in _yaml(out / "ros1/default.yaml")["local_costmap"]
    assert run_vagn("bundle-check", out).returncode == 0
    _edit_yaml(out / "ros1/default.yaml")
    bad = run_vagn("bundle-check", out)
    assert bad.returncode == 2 and "default.yaml" in bad.stderr
    assert "Traceback" not in bad.stderr and len(bad.stderr.strip().splitlines()) <= 2
    again = run_vagn("export", "--library", tp_library, "--model", v_model, "--out", out)
    assert again.returncode == 2 and "--force" in again.stderr


def _python38() -> str | None:
    found = shutil.which("python3.8")
    candidates = ([found] if found else []) + sorted(
        glob.glob(os.path.expanduser("~/.pyenv/versions/3.8*/bin/python3.8")))
    for c in candidates:
        try:
            if subprocess.run([c, "-c", "import sys; assert sys.version_info[:2] == (3, 8)"],
                              capture_output=True, timeout=30).returncode == 0:
                return c
        except (OSError, subprocess.TimeoutExpired):
            continue
    return None


def test_the_bundled_code_compiles_under_python_3_8(tp_library: Path, v_model: Path,
                                                    tmp_path: Path) -> None:
    """The code the robot runs (the bundle's python/) is Python 3.8 (vermin checks the
    library calls in make lint; this compiles it with a real 3.8 where one is installed)."""
    python = _python38()
    if python is None:
        pytest.skip("no Python 3.8 interpreter here (vermin in `make lint` checks 3.8)")
    out = export_bundle(tp_library, v_model, tmp_path / "bundle", Config()).out
    files = sorted(str(p) for p in (out / "python").rglob("*.py"))
    assert len(files) >= 9
    done = subprocess.run([python, "-m", "py_compile", *files], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0, done.stderr


# ------------------------------------------------------------------------------ the policy
class _PolicyBeforeFastConfidence:
    """The reference: the switching policy as it was before `fast_confidence` (a new context
    wins after M consecutive confident predictions, whatever their confidence), kept here
    slow and obvious to hold a bundle of that time to it."""

    def __init__(self, m: int, threshold: float, hold_s: float) -> None:
        self.m, self.threshold, self.hold_s = m, threshold, hold_s
        self.active: str | None = None
        self.candidate: str | None = None
        self.wins = 0
        self.unsure_since: float | None = None

    def observe(self, predicted: str, confidence: float, t: float) -> str | None:
        if confidence < self.threshold:
            self.candidate, self.wins = None, 0
            if self.unsure_since is None:
                self.unsure_since = t
            if self.active is not None and t - self.unsure_since > self.hold_s:
                self.active = None
            return self.active
        self.unsure_since = None
        if predicted == self.active:
            self.candidate, self.wins = None, 0
            return self.active
        self.wins = self.wins + 1 if predicted == self.candidate else 1
        self.candidate = predicted
        if self.wins >= self.m:
            self.active, self.candidate, self.wins = predicted, None, 0
        return self.active


def _without_fast_confidence(out: Path) -> None:
    """Rewrite the bundle's runtime.yaml as an export before `fast_confidence` wrote it."""
    runtime = _yaml(out / "runtime.yaml")
    del runtime["policy"]["fast_confidence"]
    (out / "runtime.yaml").write_text(yaml.safe_dump(runtime, sort_keys=False))
    _rehash(out)


def test_a_bundle_written_before_fast_confidence_loads_and_switches_as_it_did(
        tp_library: Path, v_model: Path, tmp_path: Path) -> None:
    from vagn.runtime.policy import ContextPolicy, PolicySettings

    config = Config().with_overrides(context={"hysteresis_frames": 3, "unsure_hold_s": 1.0})
    out = export_bundle(tp_library, v_model, tmp_path / "bundle", config).out
    assert _yaml(out / "runtime.yaml")["policy"]["fast_confidence"] == 0.85
    _without_fast_confidence(out)
    check_bundle(out)
    policy = load_bundle(out).settings.policy
    assert policy == PolicySettings(rate_hz=5.0, hysteresis_frames=3, confidence_threshold=0.6,
                                    unsure_hold_s=1.0, fast_confidence=None)
    rng = np.random.default_rng(3)
    for trial in range(20):
        new, old = ContextPolicy(policy), _PolicyBeforeFastConfidence(3, 0.6, 1.0)
        # runs of a context with random confidence, noise and unsure stretches between
        t = 0.0
        for _ in range(300):
            name = str(rng.choice(["GO", "CO", "GH"], p=[0.6, 0.3, 0.1]) if trial % 2
                       else ["GO", "CO"][int(t / 3.0) % 2])
            confidence = float(rng.uniform(0.3, 1.0))
            assert new.observe(name, confidence, t).context == old.observe(name, confidence, t)
            t += 0.2


def test_node_predict_and_evaluation_switch_with_the_same_settings(
        tp_library: Path, v_model: Path, small_demo: Path, tmp_path: Path) -> None:
    from vagn.context.core import active_at_rate, predict
    from vagn.eval.methods import PredictorChoice, vagn_controller
    from vagn.runtime.model_file import ContextModel
    from vagn.runtime.policy import ContextPolicy, PolicySettings
    from vagn.runtime.ros1_node import node_predictor

    config = Config().with_overrides(context={"fast_confidence": 0.7, "hysteresis_frames": 4,
                                              "unsure_hold_s": 1.5})
    expected = PolicySettings(rate_hz=5.0, hysteresis_frames=4, confidence_threshold=0.6,
                              unsure_hold_s=1.5, fast_confidence=0.7)
    assert PolicySettings.from_context(config.context) == expected
    out = export_bundle(tp_library, v_model, tmp_path / "bundle", config).out
    bundle = load_bundle(out)
    assert bundle.settings.policy == expected  # written and read back
    readme = (out / "README.md").read_text()
    assert "after one prediction with confidence ≥ 0.7" in readme and "up to 4" in readme
    model = ContextModel(bundle.model_file("torch"))
    # the node: the bundle's policy, at the rate it is told to predict at
    assert node_predictor(model, bundle.settings, 5.0).policy.settings == expected
    assert node_predictor(model, bundle.settings, 2.0).policy.settings == expected._replace(
        rate_hz=2.0)
    # the evaluation: the bundle's policy, asked at its rate
    controller = vagn_controller(config, bundle, out / "model.pt", "VAGN-V")
    chooser = controller.choose
    assert isinstance(chooser, PredictorChoice) and chooser.policy == expected
    assert controller.choose_period_s == pytest.approx(1.0 / expected.rate_hz)
    # vagn predict: the config's, and the active set is that policy's on the predictions
    result = predict(v_model, small_demo, config, tmp_path / "p.csv")
    from vagn.ingest import Demo

    time_s = np.asarray(Demo.load(small_demo).time_s)
    names = [result.contexts[k] for k in result.predicted]
    assert result.active == active_at_rate(ContextPolicy(expected), time_s, names,
                                           result.confidence, expected.rate_hz)
    fixed = dataclasses.replace(config, context=dataclasses.replace(
        config.context, fast_confidence=None))
    again = predict(v_model, small_demo, fixed, tmp_path / "p2.csv")
    assert again.active == active_at_rate(ContextPolicy(expected._replace(
        fast_confidence=None)), time_s, names, result.confidence, expected.rate_hz)


def test_the_bundles_readme_says_which_hysteresis_it_runs() -> None:
    from vagn.runtime.bundle_readme import _policy_lines

    fixed = {"rate_hz": 5.0, "hysteresis_frames": 3, "confidence_threshold": 0.6,
             "unsure_hold_s": 2.0}
    assert "only after it wins 3 consecutive predictions" in _policy_lines(fixed)[0]
    fast = _policy_lines({**fixed, "fast_confidence": 0.85})[0]
    assert "after one prediction with confidence ≥ 0.85" in fast and "up to 3" in fast


# ------------------------------------------------------------------------------ the memory
def test_the_bundle_carries_the_odometry_topic_and_an_older_one_loads_with_the_default(
        tp_library: Path, v_model: Path, tmp_path: Path) -> None:
    config = Config().with_overrides(runtime={"odom_topic": "/jackal/odom",
                                              "odom_timeout_s": 0.3})
    out = export_bundle(tp_library, v_model, tmp_path / "bundle", config).out
    runtime = _yaml(out / "runtime.yaml")
    assert runtime["topics"]["odom"] == "/jackal/odom" and runtime["odom_timeout_s"] == 0.3
    st = load_bundle(out).settings
    assert (st.odom_topic, st.odom_timeout_s) == ("/jackal/odom", 0.3)
    readme = (out / "README.md").read_text()
    assert "`/jackal/odom` (nav_msgs/Odometry, for the memory)" in readme
    assert "single-frame mode" in readme and '"used_past": true' in readme
    assert "~odom_topic" in readme
    # a bundle exported before memory models: no odometry keys
    del runtime["topics"]["odom"], runtime["odom_timeout_s"]
    (out / "runtime.yaml").write_text(yaml.safe_dump(runtime, sort_keys=False))
    _rehash(out)
    st = load_bundle(out).settings
    assert (st.odom_topic, st.odom_timeout_s) == ("/odometry/filtered", 0.5)
    check_bundle(out)
    runtime["topics"]["odom"] = ""
    (out / "runtime.yaml").write_text(yaml.safe_dump(runtime, sort_keys=False))
    _rehash(out)
    with pytest.raises(VagnError, match="topics.odom must be"):
        check_bundle(out)


def _export_at(tp_library: Path, v_model: Path, out: Path, rate_hz: float) -> Path:
    config = Config().with_overrides(context={"rate_hz": rate_hz})
    return export_bundle(tp_library, v_model, out, config, force=True).out


def test_bundle_check_checks_the_memory_against_the_rate_and_the_sets_speeds(
        tp_library: Path, v_model: Path, tmp_path: Path) -> None:
    """v_model: 0.95 m back in [0.8, 1.1] m, ≤ 3 s old. Frames remembered 1/rate apart find
    their past frame at every frame from 0.8 / (3 − 1/rate) up to 0.3·rate m/s."""
    speeds = {c: s.planner["max_vel_x"] for c, s in load_bundle(
        _export_at(tp_library, v_model, tmp_path / "b", 5.0)).sets.items()}
    assert sorted(speeds.values()) == pytest.approx([0.5, 0.56, 0.92, 1.28, 1.64])
    notes = check_bundle(tmp_path / "b").notes
    assert ("memory: every frame finds its past frame between 0.29 and 1.5 m/s (odometry on "
            "/odometry/filtered; older than 0.5 s: single-frame)") in notes
    warning = [n for n in notes if n.startswith("warning")]
    assert len(warning) == 1 and "CN 1.64" in warning[0] and "GH" not in warning[0]
    assert "policy.rate_hz ≥ 5.47" in warning[0]  # 1.64 / 0.3
    # 2 Hz: up to 0.6 m/s: only the default set and GO keep it
    notes = check_bundle(_export_at(tp_library, v_model, tmp_path / "b", 2.0)).notes
    assert any("between 0.32 and 0.6 m/s" in n for n in notes)
    assert any("CO 0.92, GH 1.28, CN 1.64" in n for n in notes if n.startswith("warning"))
    # 1.5 Hz: up to 0.45 m/s, slower than every set: refused
    with pytest.raises(VagnError, match=r"only up to 0.45 m/s, and every set drives faster "
                                        r"\(max_vel_x ≥ 0.5 m/s\): raise policy.rate_hz to "
                                        r"≥ 1.67 \(≥ 5.47 for every set\)"):
        check_bundle(_export_at(tp_library, v_model, tmp_path / "b", 1.5))
    # 1 Hz: no speed at all (0.3 m/s at most, 0.4 m/s at least)
    out = _export_at(tp_library, v_model, tmp_path / "b", 1.0)
    with pytest.raises(VagnError, match=r"runtime.yaml: .* at no speed does every frame find "
                                        r"its past frame 0.8–1.1 m back within 3 s: raise "
                                        r"policy.rate_hz above 1 \(5 is the paper.s\)"):
        check_bundle(out)
    bad = run_vagn("bundle-check", out)
    assert bad.returncode == 2 and "at no speed" in bad.stderr
    assert "Traceback" not in bad.stderr and len(bad.stderr.strip().splitlines()) == 1


def _as_version_1(src: Path, dst: Path) -> Path:
    """A single-frame ONNX file rewritten as vagn wrote it before memory networks."""
    import onnx

    model = onnx.load(str(src))
    for prop in model.metadata_props:
        if prop.key == "vagn":
            meta = json.loads(prop.value)
            assert meta["memory_m"] == 0.0
            for key in ("memory_m", "memory_range_m", "memory_max_age_s", "embedding_size"):
                meta.pop(key, None)
            prop.value = json.dumps({**meta, "format_version": 1})
    dst.parent.mkdir(parents=True, exist_ok=True)
    onnx.save(model, str(dst))
    return dst


def test_a_single_frame_model_passes_the_check_without_odometry(
        vg_terrain_model: Path, tmp_path: Path) -> None:
    from vagn.runtime.model_file import ContextModel

    make_library(tmp_path / "lib.yaml", "trajectory_planner", ["grass", "cement"])
    config = Config().with_overrides(context={"rate_hz": 1.0})  # no memory: no rate to check
    old = _as_version_1(vg_terrain_model.with_suffix(".onnx"), tmp_path / "v1" / "model.onnx")
    assert ContextModel(old).metadata.format_version == 1
    for model in (vg_terrain_model, old):
        out = export_bundle(tmp_path / "lib.yaml", model, tmp_path / "bundle", config,
                            force=True).out
        report = check_bundle(out)
        assert "single-frame model: odometry is not used" in report.notes
        assert not any(n.startswith("warning") for n in report.notes)
        readme = (out / "README.md").read_text()
        assert "a single-frame model" in readme and "nav_msgs/Odometry" not in readme
