"""The context predictor: training time on the default demo and per-frame inference latency.

`train_default_s`: `vagn train` (V and VG, the config's defaults) on the simulator's default
demo (seed 0, segmented by hand from the ground truth); its baseline is one epoch over the same
frames, measured in the same run, so the ratio says how many epoch-equivalents training took
(early stopping included).
`context_latency_ms_{v,vg}`: one raw camera-sized frame (`FRAME_HW`, bgr8) and a 720-beam
scan through the runtime predictor (`ContextPredictor.probabilities`: BGR→RGB, the resize to
the model's input, scaling, the scan's pooling, the network, softmax) on one thread, batch 1,
for the ONNX file (onnxruntime, what the robot runs) and the TorchScript file. The baseline
does the same work with the same network called eagerly in torch: the same preprocessing
(`vagn.runtime.preprocess`, the frame resized in the timed path), the network, softmax. Both
sides: the best of `TIMINGS` timings of `RUNS` frames each.
Memory models (the default) are timed as the robot runs them, each frame with a past frame's
embedding from the predictor's memory; `context_latency_ms_vg_single` is the paper's
single-frame VG at the default input size (untrained weights), for comparison.
`context_latency_ms_vg_256x320`: a single-frame VG at the paper's input size (untrained weights: latency
does not depend on them). The frame is 480×600, a 480-row camera at the models' 4:5 aspect
(a 480×640 frame is 3:4, which vagn refuses for a 4:5 model rather than distort it). Target:
≤ 5 ms per frame (the paper runs the predictor at 5 Hz, i.e. a 200 ms budget).
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np
import torch
from common import best_of, figure

from vagn.config import Config
from vagn.context.core import train
from vagn.context.export import export, metadata
from vagn.context.networks import build
from vagn.ingest import ingest
from vagn.runtime.model_file import ContextModel, softmax
from vagn.runtime.predictor import ContextPredictor
from vagn.runtime.preprocess import image_to_input, scan_to_input
from vagn.segment.core import segment
from vagn.sim.simulate import simulate

FRAME_HW = (480, 600)  #: the raw camera frame (H × W) every latency figure resizes
RUNS = 20  #: frames per timing: short, so that some timing of a loaded machine runs undisturbed
TIMINGS = 30  #: best of this many


def latency_ms(model_file: Path, image: np.ndarray, scan: np.ndarray) -> float:
    """A memory model's frames come with odometry, 0.3 m and 0.2 s apart (1.5 m/s at 5 Hz), so
    each but the first few is judged with a past frame from its memory, as on the robot."""
    predictor = ContextPredictor(str(model_file))
    clock = {"n": 0}

    def one() -> np.ndarray:
        clock["n"] += 1
        return predictor.probabilities(image, "bgr8", scan, stamp_s=0.2 * clock["n"],
                                       travelled_m=0.3 * clock["n"])

    for _ in range(5):  # warm-up, and the memory filled
        one()
    assert predictor.used_past or not predictor.has_memory
    return best_of(TIMINGS, lambda: [one() for _ in range(RUNS)]) / RUNS * 1e3


def eager_ms(network: torch.nn.Module, model_file: Path, image: np.ndarray,
             scan: np.ndarray) -> float:
    """The predictor's work with the network called eagerly: the same preprocessing (the model
    file's input size and scan settings) of the same raw frame and scan, the network, softmax."""
    meta = ContextModel(str(model_file)).metadata

    past = (torch.zeros(1, meta.embedding_size), torch.ones(1, 1))

    def frame() -> np.ndarray:
        args = [torch.from_numpy(image_to_input(image, "bgr8", meta.input_size)[None])]
        if meta.modality == "vg":
            args.append(torch.from_numpy(scan_to_input(
                scan, meta.scan_beams, meta.scan_clip_m, meta.scan_beams_in)[None]))
        if meta.memory.enabled:  # with a past frame's embedding given
            args += past
        out = network(*args)
        return softmax((out[0] if isinstance(out, tuple) else out).numpy())[0]

    with torch.no_grad():
        frame()
        return best_of(TIMINGS, lambda: [frame() for _ in range(RUNS)]) / RUNS * 1e3


def main() -> None:
    torch.set_num_threads(1)
    config = Config()
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        sim = simulate(root / "demo.bag", seed=0, segments=root / "truth.yaml")
        demo = ingest([sim.bag], root / "demo", config).out
        segment(demo, manual=sim.segments)
        torch.set_num_threads(2)
        results, train_s, epoch_s = {}, 0.0, 0.0
        for modality in ("v", "vg"):
            start = time.perf_counter()
            epochs: list[float] = []

            def tick(*_: object, _epochs: list[float] = epochs) -> None:
                _epochs.append(time.perf_counter())

            results[modality] = train(demo, root / f"model_{modality}.pt", config, modality,
                                      seed=0, on_epoch=tick)
            train_s += time.perf_counter() - start
            epoch_s += float(np.median(np.diff([start, *epochs])))
        figure("train_default_s", train_s, "s", baseline=epoch_s,
               note="V and VG; baseline: the sum of their median epoch times (ratio: "
                    "epoch-equivalents)")
        for modality, result in results.items():
            print(f"# {modality}: validation accuracy {result.val_accuracy:.3f}, "
                  f"{result.epochs_run} epochs")
        torch.set_num_threads(1)
        image = rng.integers(0, 256, (*FRAME_HW, 3), dtype=np.uint8)
        scan = rng.uniform(0.2, 10.0, 720).astype(np.float32)
        h, w = FRAME_HW
        for modality, result in results.items():
            base = eager_ms(result.network, result.onnx_path, image, scan)
            size = "×".join(str(v) for v in config.context.input_size)
            note = (f"a raw {h}×{w} bgr8 frame (and a 720-beam scan) to probabilities, "
                    f"resized to {size}; baseline: the same preprocessing, the network eagerly in "
                    f"torch; 1 thread")
            figure(f"context_latency_ms_{modality}", latency_ms(result.onnx_path, image, scan),
                   "ms", baseline=base, note=f"ONNX (onnxruntime): {note}")
            figure(f"context_latency_ms_{modality}_torchscript",
                   latency_ms(result.model_path, image, scan), "ms", baseline=base,
                   note=f"TorchScript: {note}")
        # the paper's single-frame VG at the default input size, beside the memory model's, and
        # at the paper's input size
        hw = tuple(config.context.input_size)
        untrained_vg_latency(root / "single", hw, image, scan, rng, "context_latency_ms_vg_single",
                             f"ONNX, an untrained single-frame VG (memory_m 0) at {hw[0]}×{hw[1]}")
        untrained_vg_latency(root / "big", (256, 320), image, scan, rng,
                             "context_latency_ms_vg_256x320",
                             f"ONNX, untrained VG at 256×320: a raw {h}×{w} bgr8 frame resized to it")


def untrained_vg_latency(stem: Path, hw: tuple[int, ...], image: np.ndarray, scan: np.ndarray,
                         rng: np.random.Generator, name: str, what: str) -> None:
    """One figure: a single-frame VG with untrained weights (latency does not depend on them)
    at input size `hw`, exported to `stem`.pt/.onnx and timed from its ONNX file."""
    net = build("vg", 6, hw, (0.5,) * 3, (0.25,) * 3).eval()
    meta = metadata(tuple(f"c{i}" for i in range(6)), "vg", (hw[0], hw[1]), (0.5,) * 3,
                    (0.25,) * 3, 180, 720, 5.0, {"note": "untrained, for latency"})
    x = rng.uniform(0, 1, (2, 3, *hw)).astype(np.float32)
    s = rng.uniform(0, 1, (2, 180)).astype(np.float32)
    onnx_path = stem.with_suffix(".onnx")
    export(net, meta, stem.with_suffix(".pt"), onnx_path, x, s)
    figure(name, latency_ms(onnx_path, image, scan), "ms",
           baseline=eager_ms(net, onnx_path, image, scan),
           note=f"{what}; baseline: the same preprocessing, the network eagerly in torch; 1 thread")

if __name__ == "__main__":
    main()
