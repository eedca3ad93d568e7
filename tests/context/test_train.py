"""Training, exporting and predicting on a small simulated demo (a few epochs, small inputs)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from tests.conftest import run_vagn
from vagn.config import Config
from vagn.context import predict, train
from vagn.context.core import TrainResult
from vagn.context.networks import IMAGE_EMBEDDING, MemoryNetV
from vagn.errors import VagnError
from vagn.runtime.model_file import EXTRA_FILE, ContextModel, torchscript_notices_silenced

LOOK_M = 0.8  #: frames are labelled with the context this far ahead (what the camera shows)


def small_config() -> Config:
    return Config().with_overrides(context={"input_size": (32, 40), "scan_beams": 90,
                                            "epochs": 3, "batch_size": 16, "guard_steps": 2})


@pytest.fixture(scope="module")
def trained(small_demo: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, TrainResult]:
    root = tmp_path_factory.mktemp("context")
    return {m: train(small_demo, root / f"model_{m}.pt", small_config(), m, seed=0)
            for m in ("v", "vg")}


def _three_context_demo(root: Path, seed: int) -> Path:
    """The three-context course (grass among orange bins, open grass, open cement) simulated
    with small images and few beams and ingested, each frame labelled with the context of what
    the camera shows: the course's context 0.8 m ahead of the robot.

    The simulator's ground truth is the context under the robot, but a forward camera does not
    see that: its lowest rows show the ground 0.67 m ahead (`sim.camera`), and a bin leaves its
    80° view about 0.9 m before the robot is beside it. So the last frames before a change of
    terrain show only the new terrain, and the last frames among the bins no bin; a held-out
    block there would test what the images cannot show, not what the model learnt."""
    from tests.sim.courses import three_context_course_dict
    from vagn.ingest import Demo, ingest
    from vagn.segment.segments import from_labels
    from vagn.sim.course import Course
    from vagn.sim.simulate import simulate

    config = Config().with_overrides(
        sim={"lidar": {"num_beams": 90, "angle_increment_rad": 6.283185307 / 90},
             "camera": {"image_size": (24, 32)}},
        ingest={"image_size": (24, 32)})
    course = Course.from_dict(three_context_course_dict())
    sim = simulate(root / "three.bag", course=course, config=config, seed=seed,
                   segments=root / "three.segments.yaml")
    demo_dir = ingest([sim.bag], root / "demo", config).out
    demo = Demo.load(demo_dir)
    pose = demo.map_pose  # on the course: the odometry placed by the localiser's map→odom
    yaw = pose[:, 2]
    x = pose[:, 0] + LOOK_M * np.cos(yaw)
    y = pose[:, 1] + LOOK_M * np.sin(yaw)
    # near the goal that point lies past the end wall (off the course): the wall's foot
    lo_x, lo_y, hi_x, hi_y = course.bounds
    ahead = np.column_stack([np.clip(x, lo_x, hi_x - 1e-6), np.clip(y, lo_y, hi_y - 1e-6)])
    labels = course.context_at(ahead)
    from_labels(course.context_names, np.asarray(demo.stamp_ns), labels, 0.05,
                source="the context 0.8 m ahead").write(demo_dir / "segments.yaml")
    return demo_dir


def test_a_small_model_learns_three_contexts_from_the_images(tmp_path: Path) -> None:
    """A V model on 24×32 images, twelve epochs, learns a course of three contexts (about 310
    frames): at least 80% of the held-out frames right, where chance is 33%, and every context
    at least half recalled. Measured with the simulation's and the training's seeds 0-11: 100%
    on nine, 93-95% on the others (seeds 3 and 7: the two at the start plateau at 67% for up to
    seven epochs, so fewer epochs fail); a few seconds on one idle core, 30 s on a busy one."""
    demo = _three_context_demo(tmp_path, seed=0)
    config = Config().with_overrides(context={"input_size": (24, 32), "scan_beams": 90,
                                              "epochs": 12, "batch_size": 8, "guard_steps": 2,
                                              "refit": False})
    result = train(demo, tmp_path / "model.pt", config, "v", seed=0)
    assert result.contexts == ("GH", "GO", "CO")
    assert result.confusion.sum() >= 60  # a fifth of every segment is held out
    assert result.val_accuracy >= 0.8, result.confusion
    recall = np.diag(result.confusion) / result.confusion.sum(axis=1)
    assert recall.min() >= 0.5, result.confusion


def _inputs(n: int = 5) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(1)
    return (rng.uniform(0, 1, (n, 3, 32, 40)).astype(np.float32),
            rng.uniform(0, 1, (n, 90)).astype(np.float32))


def _in_memory(result: TrainResult, images: np.ndarray, scans: np.ndarray) -> np.ndarray:
    """The trained network's logits, each frame its own past one (a memory network)."""
    args = [torch.from_numpy(images)] + ([torch.from_numpy(scans)]
                                         if result.modality == "vg" else [])
    if isinstance(result.network, MemoryNetV):
        n = len(images)
        args += [torch.zeros(n, IMAGE_EMBEDDING), torch.zeros(n, 1)]
    with torch.no_grad():
        out = result.network(*args)
    return (out[0] if isinstance(out, tuple) else out).numpy()


def test_the_default_model_has_memory_and_memory_m_0_the_paper_s(trained, small_demo: Path,
                                                                 tmp_path: Path) -> None:
    for modality in ("v", "vg"):
        meta = ContextModel(trained[modality].onnx_path).metadata
        assert meta.memory.memory_m == 0.95 and meta.memory.range_m == (0.8, 1.1)
        assert isinstance(trained[modality].network, MemoryNetV)
    single = small_config().with_overrides(context={"memory_m": 0.0, "epochs": 1})
    result = train(small_demo, tmp_path / "single.pt", single, "vg", seed=0)
    assert not isinstance(result.network, MemoryNetV)
    assert not ContextModel(result.onnx_path).memory.enabled


@pytest.mark.parametrize("modality", ["v", "vg"])
def test_training_writes_both_files_with_their_metadata(trained, modality: str) -> None:
    result = trained[modality]
    for path in (result.model_path, result.onnx_path, result.report_path, result.confusion_png):
        assert path.is_file(), path
    report = json.loads(result.report_path.read_text())
    assert report["modality"] == modality and len(report["confusion"]) == len(result.contexts)
    assert 0.0 <= result.val_accuracy <= 1.0 and result.confusion.sum() == report["val_steps"]
    images, scans = _inputs()
    expected = _in_memory(result, images, scans)
    for path in (result.model_path, result.onnx_path):
        model = ContextModel(path)
        meta = model.metadata
        assert meta.contexts == list(result.contexts) and meta.modality == modality
        assert meta.input_size == (32, 40) and meta.scan_beams == 90 and meta.scan_beams_in == 360
        got = model.logits(images, scans if modality == "vg" else None)
        np.testing.assert_allclose(got, expected, atol=1e-5, rtol=0)
    assert ContextModel(result.onnx_path).backend == "onnxruntime"


@pytest.mark.parametrize("suffix", [".pt", ".onnx"])
def test_a_fresh_process_reproduces_the_trained_network(trained, tmp_path: Path,
                                                        suffix: str) -> None:
    result = trained["vg"]
    images, scans = _inputs()
    np.save(tmp_path / "images.npy", images)
    np.save(tmp_path / "scans.npy", scans)
    code = (
        "import numpy as np, sys\n"
        "from vagn.runtime.model_file import ContextModel\n"
        "m = ContextModel(sys.argv[1])\n"
        "out = m.logits(np.load(sys.argv[2] + '/images.npy'), np.load(sys.argv[2] + '/scans.npy'))\n"
        "np.save(sys.argv[2] + '/out.npy', out)\n"
    )
    path = result.model_path.with_suffix(suffix)
    done = subprocess.run([sys.executable, "-W", "error::DeprecationWarning", "-c", code,
                           str(path), str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    got = np.load(tmp_path / "out.npy")
    expected = _in_memory(result, images, scans)
    if suffix == ".pt":
        np.testing.assert_array_equal(got, expected)
    else:
        np.testing.assert_allclose(got, expected, atol=1e-5, rtol=0)


def test_the_same_seed_gives_the_same_model(trained, small_demo: Path, tmp_path: Path) -> None:
    again = train(small_demo, tmp_path / "again.pt", small_config(), "vg", seed=0)
    other = train(small_demo, tmp_path / "other.pt", small_config(), "vg", seed=1)
    first = trained["vg"].network.state_dict()
    assert all(torch.equal(first[k], v) for k, v in again.network.state_dict().items())
    assert not all(torch.equal(first[k], v) for k, v in other.network.state_dict().items())


def test_validation_figures_are_the_held_out_model_s_and_the_export_is_refit(
        trained, small_demo: Path, tmp_path: Path) -> None:
    """The refit trains the same schedule on every frame up to the epoch that validation
    chose: the validation figures stay those of the model that did not see the validation
    blocks, and the exported network is another one."""
    refit = trained["vg"]
    config = small_config().with_overrides(context={"refit": False})
    held_out = train(small_demo, tmp_path / "held_out.pt", config, "vg", seed=0)
    assert held_out.refit_steps == 0
    assert refit.refit_steps == len(np.load(small_demo / "stamp_ns.npy"))
    assert refit.val_accuracy == held_out.val_accuracy
    np.testing.assert_array_equal(refit.confusion, held_out.confusion)
    first, second = refit.network.state_dict(), held_out.network.state_dict()
    assert not all(torch.equal(first[k], v) for k, v in second.items())
    report = json.loads(refit.report_path.read_text())
    assert report["refit_steps"] == refit.refit_steps
    assert report["train_steps"] + report["val_steps"] < refit.refit_steps
    meta = ContextModel(refit.model_path).metadata
    assert meta.training["refit_steps"] == refit.refit_steps


def test_predict_reports_agreement_with_the_segments(trained, small_demo: Path,
                                                      tmp_path: Path) -> None:
    result = trained["vg"]
    pred = predict(result.onnx_path, small_demo, small_config(), tmp_path / "p.csv")
    lines = (tmp_path / "p.csv").read_text().splitlines()
    assert lines[0] == "step,time_s,predicted,confidence,active,label"
    assert len(lines) - 1 == len(pred.predicted)
    assert pred.agreement is not None and 0 <= pred.agreement <= 1
    assert set(pred.recall) == set(result.contexts)
    assert set(pred.active) <= {*result.contexts, "default"}
    assert pred.active_agreement is not None and 0 <= pred.active_agreement <= 1
    assert set(pred.active_recall) == set(result.contexts)
    proc = run_vagn("predict", result.model_path, small_demo, "--out", tmp_path / "q.csv")
    assert proc.returncode == 0, proc.stderr
    assert "agreement" in proc.stdout and "active set" in proc.stdout


def _rewrite_metadata(src: Path, dst: Path, change: dict) -> None:
    extra = {EXTRA_FILE: ""}
    with torchscript_notices_silenced():
        module = torch.jit.load(str(src), _extra_files=extra)
        meta = {**json.loads(extra[EXTRA_FILE]), **change}
        torch.jit.save(module, str(dst), _extra_files={EXTRA_FILE: json.dumps(meta)})


def test_foreign_and_newer_model_files_are_refused(trained, tmp_path: Path) -> None:
    (tmp_path / "junk.pt").write_bytes(b"PK\x03\x04 not really a zip")
    (tmp_path / "junk.onnx").write_bytes(b"\x08\x07 not a model")
    newer, foreign = tmp_path / "newer.pt", tmp_path / "foreign.pt"
    _rewrite_metadata(trained["v"].model_path, newer, {"format_version": 99})
    _rewrite_metadata(trained["v"].model_path, foreign, {"kind": "something-else"})
    for path, words in ((tmp_path / "junk.pt", "TorchScript"), (tmp_path / "junk.onnx", "not"),
                        (newer, "format_version 99"), (foreign, "not a vagn"),
                        (tmp_path / "missing.pt", "not found")):
        with pytest.raises(VagnError, match=words):
            ContextModel(path)
    proc = run_vagn("predict", newer, tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr


def test_train_without_segments_exits_2_and_writes_nothing(small_demo: Path,
                                                           tmp_path: Path) -> None:
    import shutil

    bare = tmp_path / "bare"
    shutil.copytree(small_demo, bare)
    (bare / "segments.yaml").unlink()
    proc = run_vagn("train", bare, "--out", tmp_path / "m.pt", "--epochs", "1")
    assert proc.returncode == 2 and "segment" in proc.stderr and "Traceback" not in proc.stderr
    assert not list(tmp_path.glob("m.*"))
    proc = run_vagn("train", small_demo, "--out", tmp_path / "m.pt", "--modality", "x")
    assert proc.returncode == 2
