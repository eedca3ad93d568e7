"""The robot node: its logic without ROS (switcher, applier, message decoding), then the node
itself against a real roscore with dynamic_reconfigure servers where move_base's would be.

The ROS test runs the node the way a robot does: Debian's own Python with Debian's rospy
(`.venv/ros1`, a `--system-site-packages` virtualenv that scripts/install-ros1.sh makes, holding
numpy, OpenCV and onnxruntime but no torch and no vagn), from the bundle's python/ folder. It
skips where ROS is not installed (a developer's machine without root), and fails in CI.
"""

from __future__ import annotations

import contextlib
import json
import os
import queue
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
import xmlrpc.client
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from tests.runtime.conftest import make_library
from vagn.config import Config
from vagn.errors import VagnError
from vagn.ingest import Demo
from vagn.runtime.bundle import ParameterSet, export_bundle, load_bundle
from vagn.runtime.model_file import ContextModel, ModelMetadata, softmax
from vagn.runtime.predictor import ContextPredictor, PolicySettings
from vagn.runtime.ros1_node import image_from_compressed, image_from_msg
from vagn.runtime.switcher import Applier, ContextSwitcher
from vagn.segment.segments import Segmentation

REPO = Path(__file__).resolve().parents[2]
ROS_PYTHON = Path(os.environ.get("VAGN_ROS1_PYTHON", REPO / ".venv" / "ros1" / "bin" / "python"))
CONTEXTS = ["GO", "CO", "GH", "CN"]
SPEED_MPS = 1.5  #: the latency is reported as the distance the robot travels at this speed
MAX_SWITCH_MS = 1000.0  #: a switch's bound: 15× the 65 ms measured on a 2-core machine
ROBOT_SPEED_MPS = 1.25  #: the fake robot's odometry: entries 0.25 m apart at 5 Hz


# ------------------------------------------------------------------------- without ROS
class Clock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


class ScriptedModel(ContextModel):
    """A model whose prediction is written in the frame: a grey level of 50·k means context k
    (confidently), 50·k + 25 means unsure."""

    def __init__(self, modality: str = "v") -> None:  # no file to load
        self.path = Path("scripted")
        self.backend = "scripted"
        self.fail: str | None = None
        self.metadata = ModelMetadata({
            "kind": "vagn-context-model", "format_version": 1, "contexts": CONTEXTS,
            "modality": modality, "input_size": [16, 20], "mean_rgb": [0.5] * 3,
            "std_rgb": [0.25] * 3, "scan_beams": 8, "scan_beams_in": 16, "scan_clip_m": 5.0},
            "scripted")

    def logits(self, images: np.ndarray, scans: np.ndarray | None = None) -> np.ndarray:
        if self.fail:
            raise RuntimeError(self.fail)
        level = float(np.asarray(images).mean()) * 255.0
        k, rest = divmod(int(round(level)), 50)
        out = np.zeros((1, len(CONTEXTS)), np.float32)
        if rest < 10:
            out[0, k] = 6.0
        return out


class ScriptedMemoryModel(ScriptedModel):
    """A memory model (format 2, 0.95 m back in [0.8, 1.1] m, ≤ 3 s) whose embedding is the
    frame's context, one-hot, and which predicts the past frame's context when it has one
    (a caricature of the memory's point: where the robot stands is what it saw ahead)."""

    def __init__(self) -> None:
        super().__init__()
        self.metadata = ModelMetadata({**self.metadata.data, "format_version": 2,
                                       "memory_m": 0.95, "memory_range_m": [0.8, 1.1],
                                       "memory_max_age_s": 3.0, "embedding_size": 4},
                                      "scripted-memory")

    def run(self, images: np.ndarray, scans: np.ndarray | None = None,
            past_embedding: np.ndarray | None = None,
            has_past: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None]:
        now = self.logits(images, scans)
        embedding = np.eye(4, dtype=np.float32)[[int(np.argmax(now[0]))]]
        if has_past is not None and float(np.asarray(has_past).ravel()[0]) == 1.0:
            assert past_embedding is not None
            out = np.zeros_like(now)
            out[0, int(np.argmax(past_embedding[0]))] = 6.0
            return out, embedding
        return now, embedding


def frame(k: int, unsure: bool = False) -> Callable[[], tuple[np.ndarray, str]]:
    image = np.full((32, 40, 3), 50 * k + (25 if unsure else 0), np.uint8)
    return lambda: (image, "rgb8")


def sets() -> dict[str | None, ParameterSet]:
    out: dict[str | None, ParameterSet] = {
        None: ParameterSet({"max_vel_x": 0.5, "vx_samples": 6, "occdist_scale": 0.1},
                           {"inflation_radius": 0.3})}
    for k, c in enumerate(CONTEXTS):
        out[c] = ParameterSet({"max_vel_x": 0.6 + 0.2 * k, "vx_samples": 6 + (k % 2),
                               "occdist_scale": 0.1}, {"inflation_radius": 0.3 + 0.05 * k})
    return out


class Rig:
    """A switcher with a scripted model and an applier that records what it sends."""

    def __init__(self, modality: str = "v", min_interval_s: float = 0.5,
                 fail_send: Callable[[str], bool] | None = None,
                 model: ContextModel | None = None) -> None:
        self.clock = Clock()
        self.model = ScriptedModel(modality) if model is None else model
        self.x_m = 0.0  #: the odometry's position (along x)
        self.logs: list[tuple[str, str]] = []
        self.sent: list[tuple[float, str, dict[str, Any]]] = []
        self.fail_send = fail_send

        def send(server: str, changes: dict[str, Any]) -> dict[str, Any]:
            if self.fail_send is not None and self.fail_send(server):
                raise ConnectionError("service call failed")
            self.sent.append((self.clock.t, server, dict(changes)))
            return dict(changes)

        def log(level: str, msg: str) -> None:
            self.logs.append((level, msg))

        self.applier = Applier({"planner": "/mb/planner", "inflation": "/mb/inflation"}, send,
                               min_interval_s, log, clock=self.clock)
        # the fixed 3-frame hysteresis (fast_confidence null): these tests time the switcher
        # and the applier, the policy's own timings are tests/runtime/test_predictor.py's
        predictor = ContextPredictor(self.model, PolicySettings(
            hysteresis_frames=3, confidence_threshold=0.6, unsure_hold_s=2.0,
            fast_confidence=None))
        # 4 Hz predictions, 16 Hz frames: every time is a sum of binary fractions, exact
        self.switcher = ContextSwitcher(predictor, sets(), self.applier, rate_hz=4.0,
                                        image_timeout_s=1.0, log=log, clock=self.clock)

    def run(self, seconds: float, k: int | None, unsure: bool = False, scan: bool = True,
            hz: float = 16.0, speed_mps: float | None = None) -> list:
        """Frames of context k (None: no frames) at `hz`, stepping the loop after each;
        odometry at `hz` too where `speed_mps` is given (the robot driving along x)."""
        out = []
        for _ in range(int(round(seconds * hz))):
            if speed_mps is not None:
                self.switcher.on_odom(self.x_m, 0.0)
                self.x_m += speed_mps / hz
            if k is not None:
                self.switcher.on_image(frame(k, unsure))
                if scan:
                    self.switcher.on_scan(np.full(16, 2.0))
            status = self.switcher.step()
            if status is not None:
                out.append(status)
            self.applier.step()
            self.clock.t += 1.0 / hz
        return out


def test_the_switcher_follows_contexts_with_hysteresis_and_sends_only_changes() -> None:
    rig = Rig(min_interval_s=0.75)
    t0 = rig.clock.t
    statuses = rig.run(0.75, 0)  # GO frames: predictions at 0, 0.25, 0.5 s → GO at the third
    assert [s.active for s in statuses] == [None, None, "GO"]
    assert [s.changed for s in statuses] == [False, False, True]
    assert all(s.image_wall is not None for s in statuses)
    # the default set at once (nothing is known about the servers: all of it) ...
    assert rig.sent == [(t0, "/mb/planner", sets()[None].planner),
                        (t0, "/mb/inflation", sets()[None].inflation)]
    rig.run(0.0625, 0)
    # ... GO once the interval is over, with only what GO changes (not its inflation radius)
    assert rig.sent[2:] == [(t0 + 0.75, "/mb/planner", {"max_vel_x": 0.6})]
    statuses = rig.run(1.0, 1)  # CO: wins at 1.0, 1.25, 1.5 s
    assert [s.active for s in statuses if s.changed] == ["CO"]
    assert rig.sent[3:] == [(t0 + 1.5, "/mb/planner", {"max_vel_x": 0.8, "vx_samples": 7}),
                            (t0 + 1.5, "/mb/inflation", {"inflation_radius": 0.35})]
    assert rig.applier.in_sync()


def test_rate_limit_coalesces_quick_flips() -> None:
    rig = Rig(min_interval_s=2.0)
    rig.run(0.25, 0)
    n = len(rig.sent)  # the default set, at once
    rig.run(1.0, 0)  # GO active at 0.5 s, but the servers got the defaults < 2 s ago
    rig.run(0.5625, 1)  # CO active at 1.75 s
    assert rig.switcher.active == "CO"
    assert len(rig.sent) == n  # nothing sent while the interval runs
    rig.run(0.5, 1)
    planner = [c for _, s, c in rig.sent if s == "/mb/planner"]
    assert len(planner) == 2 and planner[-1]["max_vel_x"] == pytest.approx(0.8)  # GO skipped


def test_images_that_stop_bring_the_default_set_back() -> None:
    rig = Rig(min_interval_s=0.0)
    rig.run(1.0, 2)
    assert rig.switcher.active == "GH"
    statuses = rig.run(1.5, None)  # no frames (the last one is still decided on, at 1.0 s)
    assert [s.active for s in statuses] == ["GH", None]
    assert "no image for 1 s" in statuses[1].reason
    assert statuses[1].image_wall is None and statuses[1].changed
    assert rig.sent[-1][2] == {"inflation_radius": 0.3}
    assert sum(lvl == "warn" and "no image" in m for lvl, m in rig.logs) == 1  # said once
    rig.run(0.7, 2)  # frames again: M wins needed again
    assert rig.switcher.active == "GH"


def test_a_failing_model_falls_back_and_recovers() -> None:
    rig = Rig(min_interval_s=0.0)
    rig.run(1.0, 3)
    assert rig.switcher.active == "CN"
    rig.model.fail = "onnxruntime: bad input"
    statuses = rig.run(1.0, 3)
    assert statuses[0].active is None and "model failed" in statuses[0].reason
    assert len(statuses) == 1  # one fallback, not one per frame
    assert sum(lvl == "warn" and "model failed" in m for lvl, m in rig.logs) == 1
    assert rig.applier.target == sets()[None]
    rig.model.fail = None
    rig.run(1.0, 3)
    assert rig.switcher.active == "CN"
    # a frame the preprocessing refuses (no colour) is a model failure too
    rig.clock.t += 0.25
    rig.switcher.on_image(lambda: (np.zeros((32, 40), np.uint8), "mono8"))
    status = rig.switcher.step()
    assert status is not None and status.active is None and "not supported" in status.reason


def test_unsure_predictions_keep_the_set_then_the_default() -> None:
    rig = Rig(min_interval_s=0.0)
    rig.run(1.0, 0)
    statuses = rig.run(3.0, 1, unsure=True)
    active = [s.active for s in statuses]
    assert active[0] == "GO" and active[-1] is None
    assert all(s.unsure for s in statuses)


def test_a_vg_model_needs_the_scan() -> None:
    rig = Rig(modality="vg", min_interval_s=0.0)
    statuses = rig.run(1.0, 0, scan=False)
    assert statuses and statuses[0].active is None and "no scan" in statuses[0].reason
    assert rig.switcher.active is None
    rig.run(1.0, 0, scan=True)
    assert rig.switcher.active == "GO"


def test_a_failing_server_is_retried_with_the_whole_set() -> None:
    broken = {"on": True}
    rig = Rig(min_interval_s=0.5, fail_send=lambda s: broken["on"] and s == "/mb/inflation")
    rig.run(1.0, 1)
    assert rig.switcher.active == "CO"
    assert [s for _, s, _ in rig.sent] == ["/mb/planner", "/mb/planner"]
    warns = [m for lvl, m in rig.logs if lvl == "warn"]
    assert len(warns) == 1 and "/mb/inflation" in warns[0]  # said once, retried quietly
    broken["on"] = False
    rig.run(0.6, 1)
    assert [c for _, s, c in rig.sent if s == "/mb/inflation"] == [{"inflation_radius": 0.35}]
    assert rig.applier.in_sync()


def test_a_server_that_lost_the_set_gets_it_again() -> None:
    """move_base restarted (or someone changed a value by hand): the server publishes values
    that are not the target, and the applier sends what differs."""
    rig = Rig(min_interval_s=0.0)
    rig.run(1.0, 1)
    assert rig.switcher.active == "CO" and rig.applier.in_sync()
    n = len(rig.sent)
    relaunched = {**sets()[None].planner}
    rig.applier.seed("planner", relaunched, published=True)  # < 1 s after our update: an echo
    assert rig.applier.in_sync()
    rig.clock.t += 2.0
    rig.applier.seed("planner", relaunched, published=True)
    assert not rig.applier.in_sync()
    rig.applier.step()
    assert rig.sent[n:] == [(rig.clock.t, "/mb/planner", {"max_vel_x": pytest.approx(0.8),
                                                          "vx_samples": 7})]


def _switched_at(statuses: list, ctx: str) -> float:
    """The wall time (the fake clock: Status.image_wall) of the switch to `ctx`."""
    return next(s.image_wall for s in statuses if s.changed and s.active == ctx)


def test_a_memory_model_switches_with_odometry_a_memory_later() -> None:
    """With odometry the model gets the frame from ~0.95 m back; at 1 m/s and 4 Hz that is
    the one 1.0 m back (entries 0.25 m apart), so the new context shows 1 s late."""
    rig = Rig(min_interval_s=0.0, model=ScriptedMemoryModel())
    rig.switcher.wall = rig.clock
    start = rig.run(2.0, 0, speed_mps=1.0)
    assert [s.odometry for s in start] == ["fresh"] * 8
    # 0, 0.25, 0.5, 0.75 m travelled: nothing 0.8–1.1 m back yet (as at the start)
    assert [s.used_past for s in start] == [False] * 4 + [True] * 4
    assert rig.switcher.active == "GO"
    t = rig.clock.t
    statuses = rig.run(2.0, 1, speed_mps=1.0)
    assert all(s.used_past for s in statuses)
    # CO predicted once the past frame is a CO frame too (1.0 m later), active at the third
    assert _switched_at(statuses, "CO") == pytest.approx(t + 1.0 + 0.5)
    assert not any("odometry" in m for _, m in rig.logs)


def test_without_odometry_a_memory_model_runs_single_frame_not_the_defaults() -> None:
    rig = Rig(min_interval_s=0.0, model=ScriptedMemoryModel())
    rig.switcher.wall = rig.clock
    rig.run(3.0, 0, speed_mps=1.0)
    predictor = rig.switcher.predictor
    assert rig.switcher.active == "GO" and len(predictor.memory) > 0
    t = rig.clock.t
    statuses = rig.run(3.0, 1)  # CO frames, odometry stops
    # within odom_timeout_s (0.5 s) the last distance still counts; then single-frame mode
    late = [s for s in statuses if s.image_wall > t + 0.5]
    assert late and all(s.odometry == "stopped" and not s.used_past for s in late)
    assert all(s.active is not None for s in statuses)  # never the default set
    assert len(predictor.memory) == 0  # what it remembered is forgotten
    # the last message came 1/16 s before t: single-frame from the frame at t + 0.5 on (the
    # two before: GO from the past frame), and CO at the third single-frame prediction
    assert [s.used_past for s in statuses[:3]] == [True, True, False]
    assert _switched_at(statuses, "CO") == pytest.approx(t + 0.5 + 0.5)
    stopped = [m for lvl, m in rig.logs if lvl == "warn" and "odometry stopped" in m]
    assert stopped == ["odometry stopped: single-frame mode (none for 0.5 s; the memory "
                       "needs it)"]
    # odometry comes back: said once; the past frame again once 0.8 m lie behind
    t = rig.clock.t
    statuses = rig.run(3.0, 3, speed_mps=1.0)
    assert [m for lvl, m in rig.logs if "odometry back" in m] == [
        "odometry back: the memory is used again"]
    assert [s.used_past for s in statuses[:6]] == [False] * 4 + [True] * 2
    assert all(s.odometry == "fresh" for s in statuses)
    # and switches a memory later again: CN frames from t on, the past frame from 1.0 m
    # back is a CN frame from t + 1.0 (the first 0.8 m: single-frame, CN at once)
    assert _switched_at(statuses, "CN") == pytest.approx(t + 0.5)
    assert sum("odometry stopped" in m for _, m in rig.logs) == 1


def test_an_odometry_jump_restarts_the_memory() -> None:
    rig = Rig(min_interval_s=0.0, model=ScriptedMemoryModel())
    rig.run(2.0, 0, speed_mps=1.0)
    assert rig.run(0.25, 0, speed_mps=1.0)[-1].used_past
    rig.x_m = -40.0  # the EKF restarted elsewhere
    statuses = rig.run(1.5, 0, speed_mps=1.0)
    # the frame that saw the jump is not remembered: the first past frame is the next one's
    assert [s.used_past for s in statuses] == [False] * 5 + [True]
    assert len([m for lvl, m in rig.logs if lvl == "warn" and "jumped" in m]) == 1
    assert all(s.odometry == "fresh" for s in statuses)


def test_no_odometry_from_the_start_is_said_once_after_the_timeout() -> None:
    rig = Rig(min_interval_s=0.0, model=ScriptedMemoryModel())
    statuses = rig.run(1.0, 2)
    assert [s.odometry for s in statuses] == ["starting"] * 3 + ["stopped"]
    assert rig.switcher.active == "GH"  # single-frame, M = 3 predictions
    assert [m for lvl, m in rig.logs if "odometry" in m] == [
        "no odometry: single-frame mode (none for 0.5 s; the memory needs it)"]


def test_a_single_frame_model_ignores_odometry() -> None:
    rig = Rig(min_interval_s=0.0)
    with_odom = rig.run(1.0, 0, speed_mps=1.0)
    without = rig.run(1.0, 1)
    assert all(s.odometry == "unused" and not s.used_past for s in with_odom + without)
    assert not any("odometry" in m for _, m in rig.logs)
    assert rig.switcher.active == "CO"


def test_a_trained_memory_model_gets_its_past_frame_through_the_switcher(v_model: Path) -> None:
    model = ContextModel(v_model)
    assert model.memory.enabled  # memory is the default
    rig = Rig(min_interval_s=0.0, model=model)
    rng = np.random.default_rng(0)
    images = [rng.integers(0, 256, (32, 40, 3), dtype=np.uint8) for _ in range(4)]
    statuses = []
    for k in range(24):  # 1 m/s, one frame and 0.25 m each 0.25 s
        rig.switcher.on_odom(0.25 * k, 0.0)
        rig.switcher.on_image(lambda k=k: (images[k % 4], "rgb8"))
        statuses.append(rig.switcher.step())
        rig.clock.t += 0.25
    assert [s.used_past for s in statuses] == [False] * 4 + [True] * 20
    json.dumps(statuses[-1].to_dict())  # ~status
    assert statuses[-1].to_dict()["used_past"] is True
    for _ in range(4):  # odometry stops: single-frame after 0.5 s
        rig.switcher.on_image(lambda: (images[0], "rgb8"))
        status = rig.switcher.step()
        rig.clock.t += 0.25
    assert not status.used_past and status.odometry == "stopped"
    assert len(rig.switcher.predictor.memory) == 0


def test_image_messages_are_decoded() -> None:
    rgb = np.random.default_rng(0).integers(0, 256, (6, 5, 3), dtype=np.uint8)
    padded = np.zeros((6, 20), np.uint8)  # step 20 > 5·3: row padding
    padded[:, :15] = rgb.reshape(6, 15)
    image, enc = image_from_msg(6, 5, 20, "rgb8", padded.tobytes())
    assert enc == "rgb8"
    np.testing.assert_array_equal(image, rgb)
    with pytest.raises(VagnError, match="16UC1"):
        image_from_msg(6, 5, 10, "16UC1", b"\0" * 60)
    with pytest.raises(VagnError, match="needs 120 bytes"):
        image_from_msg(6, 5, 20, "rgb8", b"\0" * 50)
    ok, png = cv2.imencode(".png", rgb[:, :, ::-1])
    assert ok
    image, enc = image_from_compressed(png.tobytes())
    assert enc == "bgr8"
    np.testing.assert_array_equal(image[:, :, ::-1], rgb)
    with pytest.raises(VagnError, match="cannot decode"):
        image_from_compressed(b"not a jpeg")


def test_the_node_picks_torchscript_without_onnxruntime(v_model: Path, tmp_path: Path,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    make_library(tmp_path / "lib.yaml", "trajectory_planner", CONTEXTS)
    out = export_bundle(tmp_path / "lib.yaml", v_model, tmp_path / "bundle", Config()).out
    bundle = load_bundle(out)
    assert bundle.model_file().name == "model.onnx"
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "onnxruntime" else real(name, *a))
    path = bundle.model_file()
    assert path.name == "model.pt" and ContextModel(path).backend == "torchscript"
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None)
    with pytest.raises(VagnError, match="pip install onnxruntime"):
        bundle.model_file()


def test_the_node_refuses_a_tampered_bundle(v_model: Path, tmp_path: Path) -> None:
    make_library(tmp_path / "lib.yaml", "trajectory_planner", CONTEXTS)
    out = export_bundle(tmp_path / "lib.yaml", v_model, tmp_path / "bundle", Config()).out
    (out / "ros1/default.yaml").write_text("TrajectoryPlannerROS: {max_vel_x: 2.0}\n")
    env = {**os.environ, "PYTHONPATH": str(out / "python")}
    done = subprocess.run([sys.executable, "-m", "vagn.runtime.ros1_node", str(out),
                           "__name:=x"], capture_output=True, text=True, timeout=60, env=env)
    assert done.returncode == 2 and "default.yaml: sha256 differs" in done.stderr
    assert "Traceback" not in done.stderr


def test_the_runtime_imports_no_training_code() -> None:
    code = ("import sys, vagn.runtime.ros1_node, vagn.runtime.switcher, vagn.runtime.bundle, "
            "vagn.runtime.bundle_readme\n"
            "bad = [m for m in sys.modules if m.split('.')[0] in ('torch', 'numba', 'cma', "
            "'typer', 'rosbags', 'scipy', 'matplotlib') or m.startswith(('vagn.tune', "
            "'vagn.planners', 'vagn.context', 'vagn.sim', 'vagn.ingest')) or m == 'vagn.config']\n"
            "assert not bad, bad\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr


# ------------------------------------------------------------------------- with ROS
def _ros_missing() -> str | None:
    if shutil.which("roscore") is None:
        return "roscore is not installed"
    if not ROS_PYTHON.is_file():
        return f"{ROS_PYTHON} is missing"
    probe = subprocess.run([str(ROS_PYTHON), "-c", "import rospy, dynamic_reconfigure.server, "
                            "sensor_msgs.msg, nav_msgs.msg, numpy, cv2, onnxruntime"],
                           capture_output=True, text=True, timeout=60)
    if probe.returncode != 0:
        return f"{ROS_PYTHON} cannot import the node's packages ({probe.stderr.strip()[-200:]})"
    return None


@pytest.fixture(scope="module")
def ros1() -> None:
    missing = _ros_missing()
    if missing is None:
        return
    message = (f"ROS1 not available: {missing}; as root, scripts/install-ros1.sh installs "
               "Debian's ROS1 packages and .venv/ros1 (make test runs it)")
    if os.environ.get("CI"):
        pytest.fail(message)
    pytest.skip(message)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _ros_env(port: int, root: Path, pythonpath: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("ROS_", "PYTHON", "VIRTUAL_ENV"))}
    (root / "ros_home").mkdir(exist_ok=True)
    env.update({"ROS_MASTER_URI": f"http://127.0.0.1:{port}", "ROS_IP": "127.0.0.1",
                "ROS_HOME": str(root / "ros_home"), "ROS_LOG_DIR": str(root / "ros_log"),
                "PYTHONPATH": str(pythonpath), "PYTHONUNBUFFERED": "1"})
    return env


class Events:
    """The fake robot's stdout, one JSON event a line, read on a thread."""

    def __init__(self, proc: subprocess.Popen) -> None:
        self.queue: queue.Queue = queue.Queue()
        self.all: list[dict[str, Any]] = []
        assert proc.stdout is not None
        stream = proc.stdout
        threading.Thread(target=lambda: [self.queue.put(json.loads(line)) for line in stream
                                         if line.startswith("{")], daemon=True).start()

    def wait(self, pred: Callable[[dict[str, Any]], bool], timeout_s: float,
             what: str) -> dict[str, Any]:
        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")
            try:
                event = self.queue.get(timeout=min(left, 0.2))
            except queue.Empty:
                continue
            self.all.append(event)
            if pred(event):
                return event


class Held:
    """What each server holds, from the `set` events."""

    def __init__(self, expected: dict[str | None, ParameterSet]) -> None:
        self.expected = expected
        self.now: dict[str, dict[str, Any]] = {}
        self.times: dict[str, float] = {}
        self.updates: list[tuple[str, dict[str, Any], dict[str, Any], dict[str, Any]]] = []

    def feed(self, e: dict[str, Any]) -> None:
        if e["event"] != "set":
            return
        before = self.now.get(e["server"], {})
        if e["sent"] is not None:
            self.updates.append((e["server"], before, e["sent"], e["config"]))
        self.now[e["server"]] = e["config"]
        self.times[e["server"]] = e["t"]

    def holds(self, ctx: str | None) -> bool:
        want = self.expected[ctx]
        return all(
            role in self.now and all(self.now[role].get(k) == pytest.approx(v)
                                     for k, v in values.items())
            for role, values in (("planner", want.planner), ("inflation", want.inflation)))


def _pick_frames(model_path: Path, demo_dir: Path,
                 segments: Path) -> tuple[dict[str, Any], float]:
    """Per context, demo frames (image + scan) the model gets right, whatever scan of the set
    comes with whatever image (the node pairs the newest of each) and, for a memory model,
    whatever frame of the set is the past one or none (single-frame mode, the start); and a
    threshold below their confidences. (A frame of the other context as the past one, at a
    switch, may hold the old context back until the past frame is one of these too.)"""
    from vagn.runtime.preprocess import image_to_input, scan_to_input

    demo = Demo.load(demo_dir)
    seg = Segmentation.load(segments)
    labels = seg.labels(demo.stamp_ns)
    model = ContextModel(model_path)
    meta = model.metadata
    images = np.stack([image_to_input(im, "rgb8", meta.input_size) for im in demo.images])
    scans = np.stack([scan_to_input(np.asarray(sc), meta.scan_beams, meta.scan_clip_m,
                                    meta.scan_beams_in) for sc in demo.scan_ranges])

    def probs(k: int, pairs: list[tuple[int, int]], past: np.ndarray | None) -> np.ndarray:
        """P(context k) of (image, scan) pairs, with `past` (an embedding) or none."""
        i, j = np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])
        n = len(pairs)
        if not model.memory.enabled:
            return np.asarray(softmax(model.run(images[i], scans[j])[0]))[:, k]
        has = np.full((n, 1), 0.0 if past is None else 1.0, np.float32)
        emb = np.zeros((n, meta.embedding_size), np.float32) if past is None else \
            np.repeat(past[None], n, axis=0)
        return np.asarray(softmax(model.run(images[i], scans[j], emb, has)[0]))[:, k]

    out: dict[str, Any] = {}
    lowest = 1.0
    for k, name in enumerate(seg.contexts):
        idx = np.flatnonzero(labels == k)
        single = probs(k, [(int(i), int(i)) for i in idx], None)
        best = [int(i) for i in idx[np.argsort(-single)][:6]]
        while best:
            pairs = [(i, j) for i in best for j in best]
            pasts: list[np.ndarray | None] = [None]
            if model.memory.enabled:  # the embedding is the image's alone
                emb = model.run(images[best], scans[best], np.zeros(
                    (len(best), meta.embedding_size), np.float32),
                    np.zeros((len(best), 1), np.float32))[1]
                assert emb is not None
                pasts += list(emb)
            conf = min(float(probs(k, pairs, p).min()) for p in pasts)
            if conf > 0.5:
                break
            best = best[:-1]
        assert best, f"the model gets no {name} frame right"
        lowest = min(lowest, conf)
        raw = np.asarray(demo.images)
        out[f"{name}_images"] = raw[best]
        out[f"{name}_scans"] = np.asarray(demo.scan_ranges)[best]
    return out, min(0.6, lowest - 0.02)


def _stop(proc: subprocess.Popen | None, sig: int = signal.SIGINT, wait_s: float = 10.0) -> None:
    """End a process this test started (its whole session), gently first."""
    if proc is None or proc.poll() is not None:
        return
    try:
        os.killpg(proc.pid, sig)
        proc.wait(timeout=wait_s)
    except (subprocess.TimeoutExpired, ProcessLookupError):
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)


ARRANGEMENTS = {
    # a robot's way: Debian's Python and rospy, the node run from the bundle, onnxruntime
    "debian-python-onnxruntime": ("debian", "auto", "model.onnx (onnxruntime)"),
    # the development venv (vagn installed, Python 3.11 like Debian's): Debian's rospy appended
    # to sys.path by the node, the venv's torch loading the TorchScript file
    "venv-python-torch": ("venv", "torch", "model.pt (torchscript)"),
}


@pytest.mark.parametrize("arrangement", list(ARRANGEMENTS))
def test_the_node_switches_move_base_parameters_over_real_ros(
        ros1: None, small_demo: Path, terrain_segments: Path, vg_terrain_memory_model: Path,
        tmp_path: Path, arrangement: str) -> None:
    """The node with a VG memory model: it switches with the fake robot's odometry (the
    frames judged with their past frame), keeps switching single-frame when the odometry
    stops, and puts the default set back when stopped."""
    python, backend, loaded = ARRANGEMENTS[arrangement]
    model = vg_terrain_memory_model
    memory = ContextModel(model.with_suffix(".onnx")).memory
    assert memory.enabled
    frames, threshold = _pick_frames(model.with_suffix(".onnx"), small_demo, terrain_segments)
    np.savez(tmp_path / "frames.npz", **frames)
    make_library(tmp_path / "library.yaml", "trajectory_planner", ["grass", "cement"])
    config = Config().with_overrides(context={"confidence_threshold": threshold})
    out = export_bundle(tmp_path / "library.yaml", model, tmp_path / "bundle", config).out
    bundle = load_bundle(out)
    expected = bundle.sets
    assert expected["grass"] != expected["cement"] != expected[None]
    names = {"planner": list(expected[None].planner), "inflation": list(expected[None].inflation)}

    port = _free_port()
    env = _ros_env(port, tmp_path, out / "python")
    procs: dict[str, subprocess.Popen | None] = {"roscore": None, "robot": None, "node": None}
    with open(tmp_path / "node.log", "w") as node_log, \
            open(tmp_path / "robot.err", "w") as robot_err, \
            open(tmp_path / "roscore.log", "w") as roscore_log:
        try:
            procs["roscore"] = subprocess.Popen(
                ["roscore", "-p", str(port)], env=env, stdout=roscore_log,
                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True)
            master = xmlrpc.client.ServerProxy(f"http://127.0.0.1:{port}")
            deadline = time.monotonic() + 30
            while True:
                try:
                    master.getPid("/test")
                    break
                except OSError:
                    assert time.monotonic() < deadline, "roscore did not come up in 30 s"
                    assert procs["roscore"].poll() is None, (tmp_path / "roscore.log").read_text()
                    time.sleep(0.2)

            robot = subprocess.Popen(
                [str(ROS_PYTHON), str(Path(__file__).with_name("ros1_fake_robot.py")),
                 "--planner", "trajectory_planner", "--layer", bundle.library.inflation_layer,
                 "--base", str(out / "ros1/base.yaml"), "--frames", str(tmp_path / "frames.npz"),
                 "--names", json.dumps(names), "--speed", str(ROBOT_SPEED_MPS),
                 "--odom-topic", bundle.settings.odom_topic],
                env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=robot_err, text=True,
                bufsize=1, start_new_session=True)
            procs["robot"] = robot
            events = Events(robot)
            held = Held(expected)

            def wait_until(pred: Callable[[], bool], timeout_s: float, what: str) -> None:
                for e in list(events.all):
                    held.feed(e)
                if pred():
                    return

                def check(e: dict[str, Any]) -> bool:
                    held.feed(e)
                    return pred()

                events.wait(check, timeout_s, what)

            def command(text: str) -> None:
                assert robot.stdin is not None
                robot.stdin.write(text + "\n")
                robot.stdin.flush()

            events.wait(lambda e: e["event"] == "ready", 30, "the fake move_base")
            for e in events.all:
                held.feed(e)
            assert not held.holds(None)  # the servers start at base.yaml + the cfg defaults

            if python == "debian":
                node_cmd, node_env = [str(ROS_PYTHON)], env
            else:
                # this checkout's vagn (the venv's editable install may point elsewhere)
                node_cmd, node_env = [sys.executable], {**env, "PYTHONPATH": str(REPO / "src")}
            procs["node"] = subprocess.Popen(
                [*node_cmd, "-m", "vagn.runtime.ros1_node", str(out), "--backend", backend],
                env=node_env,
                stdout=node_log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                start_new_session=True)
            wait_until(lambda: held.holds(None), 40, "the default set at the node's start")

            latencies = []
            switched: dict[str, dict[str, Any]] = {}
            plan = [("grass", "on"), ("cement", "on"), (None, "on"), ("grass", "on"),
                    ("odom off", "off"), ("cement", "off"), ("grass", "off")]
            for ctx, odom in plan:
                if ctx == "odom off":
                    # the robot drives on with grass in view; the odometry stops
                    command("odom off")
                    events.wait(lambda e: e["event"] == "status"
                                and e["data"].get("odometry") == "stopped", 15,
                                "a status in single-frame mode")
                    continue
                # a context lasts longer than the update interval on a robot: measure the switch,
                # not the rate limit (which would hold a switch back until the interval is over)
                time.sleep(bundle.settings.min_reconfigure_interval_s + 0.1)
                start = len(events.all)
                command("stop" if ctx is None else f"play {ctx}")
                wait_until(lambda ctx=ctx: held.holds(ctx), 15, f"the {ctx or 'default'} set")
                t_held = max(held.times.values())
                mine = events.all[start:]
                statuses = [e for e in mine if e["event"] == "status" and e["data"]["changed"]]
                assert statuses, "no ~status message for the switch"
                switch = statuses[-1]["data"]
                assert switch["active"] == (ctx or "default")
                if ctx is None:
                    assert switch["image_wall"] is None and "no image" in switch["reason"]
                    continue
                switched[f"{ctx} odom {odom}"] = switch
                if odom == "off":  # single-frame mode, switching all the same
                    assert switch["odometry"] == "stopped" and not switch["used_past"], switch
                else:
                    assert switch["odometry"] == "fresh", switch
                playing = next(e["t"] for e in mine if e["event"] == "playing")
                latencies.append({"context": ctx, "odometry": odom,
                                  "used_past": switch["used_past"],
                                  "arrival_to_held_ms": 1000 * (t_held - switch["image_wall"]),
                                  "decision_to_held_ms": 1000 * (t_held - switch["decided_wall"]),
                                  "first_frame_to_held_ms": 1000 * (t_held - playing)})

            # grass was seen over more than 0.8 m before cement came: the switch to cement
            # was judged with its past frame (grass's or cement's own)
            assert switched["cement odom on"]["used_past"], switched
            # every update held only values that changed, and every value is the bundle's
            assert len(held.updates) >= 8
            for server, before, sent, after in held.updates:
                assert sent, server
                for k, v in sent.items():
                    assert before.get(k) != pytest.approx(v), (server, k)
                    assert after[k] == pytest.approx(v)
                for k in after:
                    if k not in sent:
                        assert after[k] == before.get(k), (server, k)

            # a clean stop: SIGINT puts the default set back and the node exits 0
            node = procs["node"]
            assert node is not None
            node.send_signal(signal.SIGINT)
            wait_until(lambda: held.holds(None), 15, "the default set after SIGINT")
            assert node.wait(timeout=15) == 0
            command("quit")
            events.wait(lambda e: e["event"] == "bye", 15, "the fake robot's exit")
            assert robot.wait(timeout=15) == 0
        except BaseException:
            for name in ("node", "robot", "roscore"):
                _stop(procs[name])
            for log_name in ("node.log", "robot.err", "roscore.log"):  # for the failure report
                text = (tmp_path / log_name).read_text()[-3000:]
                print(f"--- {log_name} (tail)\n{text}", file=sys.stderr)
            raise
        finally:
            for name in ("node", "robot", "roscore"):
                _stop(procs[name])
    log = (tmp_path / "node.log").read_text()
    assert "Traceback" not in log, log
    assert "the default set is back" in log and loaded in log
    assert "+ /odometry/filtered" in log and "memory: each frame is judged" in log
    assert log.count("odometry stopped: single-frame mode") == 1, log
    assert all(p is None or p.returncode is not None for p in procs.values())

    arrival = [r["arrival_to_held_ms"] for r in latencies]
    report = {
        "what": "wall time from the arrival at the node of the camera frame that completes a "
                "context switch to the moment both dynamic_reconfigure servers (planner and "
                "inflation layer) hold the new set; first_frame_to_held includes the "
                f"policy's wait, at most {bundle.settings.policy.hysteresis_frames} frames at "
                f"{bundle.settings.rate_hz:g} Hz, and with odometry the memory's (the past "
                f"frame of the old context, up to {memory.range_m[1]:g} m at "
                f"{ROBOT_SPEED_MPS:g} m/s)",
        "switches": latencies,
        "arrival_to_held_ms_mean": sum(arrival) / len(arrival),
        "arrival_to_held_ms_max": max(arrival),
        "distance_at_1_5_mps_m": SPEED_MPS * max(arrival) / 1000.0,
        "first_frame_to_held_ms_max": max(r["first_frame_to_held_ms"] for r in latencies),
        "distance_first_frame_at_1_5_mps_m": SPEED_MPS * max(
            r["first_frame_to_held_ms"] for r in latencies) / 1000.0,
        "arrangement": arrangement,
    }
    (tmp_path / "latency.json").write_text(json.dumps(report, indent=2))
    print(f"\nROS1 node latency ({arrangement}):", json.dumps(report, indent=2))
    # Generous bounds, far above what was measured (40–65 ms from arrival; 0.4–0.6 s from the
    # first frame, most of it the hysteresis), so that only a regression of an order of
    # magnitude fails, not a busy machine: a switch that takes a second is 1.5 m at 1.5 m/s.
    assert report["arrival_to_held_ms_max"] < MAX_SWITCH_MS, report
    # a switch waits at most M predictions, whatever their confidence, and with odometry
    # until the past frame is of the new context too (the memory's range at the robot's speed)
    hysteresis_ms = 1000 * bundle.settings.policy.hysteresis_frames / bundle.settings.rate_hz
    memory_ms = 1000 * memory.range_m[1] / ROBOT_SPEED_MPS
    assert report["first_frame_to_held_ms_max"] < hysteresis_ms + memory_ms + MAX_SWITCH_MS, \
        report
