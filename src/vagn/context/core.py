"""`vagn train` and `vagn predict`: the context predictor's two entry points.

`train` writes, next to `--out model.pt`: `model.onnx` (the same network), `model.report.json`
(accuracy, confusion matrix, per-context recall, the loss history) and
`model.confusion.png`. `predict` runs a model file through the runtime code on a demo or a bag
and writes per-step predictions as CSV.
"""

from __future__ import annotations

import csv
import io
import json
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from torch import nn

from vagn.atomic import write_text, write_with
from vagn.config import Config
from vagn.context.data import load_frames, split_by_time
from vagn.context.export import export, metadata
from vagn.context.train import EpochReport, confusion, fit, memory_settings, pick_device
from vagn.errors import VagnError
from vagn.runtime.memory import FrameMemory, travelled_m
from vagn.runtime.model_file import MODALITIES, ContextModel, softmax
from vagn.runtime.policy import ContextPolicy, PolicySettings
from vagn.runtime.preprocess import images_to_input, scan_to_input


@dataclass(frozen=True)
class TrainResult:
    network: nn.Module  #: the trained network (eval mode, CPU), as exported
    modality: str
    model_path: Path
    onnx_path: Path
    report_path: Path
    confusion_png: Path
    contexts: tuple[str, ...]
    val_accuracy: float  #: of the model trained without the validation blocks
    confusion: np.ndarray  #: rows true, columns predicted (validation frames), the same model's
    best_epoch: int
    epochs_run: int
    refit_steps: int  #: frames the exported model was refit on (0: no refit)
    device: str


def train(demo: Path, out: Path, config: Config, modality: str, *, epochs: int | None = None,
          seed: int = 0, val_fraction: float | None = None, segments: Path | None = None,
          on_epoch: EpochReport | None = None,
          on_refit_epoch: Callable[[int, int], None] | None = None) -> TrainResult:
    """Train the V or VG context network on the demo's segments and export it.

    The validation figures are those of the model trained without the validation blocks;
    with `context.refit` (the default) the exported model is trained again on every frame
    for the epochs that validation chose."""
    if modality not in MODALITIES:
        raise VagnError(f"--modality must be one of {', '.join(MODALITIES)}, got '{modality}'")
    cfg = config.context
    n_epochs = cfg.epochs if epochs is None else epochs
    fraction = cfg.val_fraction if val_fraction is None else val_fraction
    if n_epochs < 1 or not 0 < fraction < 0.5:
        raise VagnError("--epochs must be ≥ 1 and --val-fraction lie in (0, 0.5)")
    if out.suffix != ".pt":
        raise VagnError(f"--out must name a TorchScript file ending in .pt, got {out}")
    frames = load_frames(Path(demo), cfg.input_size, cfg.scan_beams, cfg.scan_clip_m, segments)
    rng = np.random.default_rng(seed)
    train_idx, val_idx = split_by_time(frames.labels, fraction, cfg.guard_steps, rng,
                                       frames.contexts)
    trained = fit(frames, train_idx, val_idx, modality, cfg, n_epochs, seed, on_epoch)
    k = len(frames.contexts)
    matrix = confusion(trained.val_true, trained.val_pred, k)
    accuracy = float(np.trace(matrix) / matrix.sum())
    exported, refit_steps = trained, 0
    if cfg.refit:
        # The validation blocks and their guards take a fifth or more of every segment
        # out of training, and with them, wherever they fall, the frames next to a context
        # change: the ones that only a few frames show and that a model then gets wrong on
        # another run. Once validation has chosen the epoch, the same schedule runs again on
        # every frame up to that epoch, and that model is exported.
        everything = np.arange(len(frames.labels))
        exported = fit(frames, everything, everything[:0], modality, cfg, n_epochs, seed,
                       _refit_report(on_refit_epoch), stop_epoch=trained.best_epoch)
        refit_steps = len(everything)
    training = {"demo": str(demo), "seed": seed, "epochs_run": trained.epochs_run,
                "best_epoch": trained.best_epoch, "val_accuracy": accuracy,
                "train_steps": len(train_idx), "val_steps": len(val_idx),
                "refit_steps": refit_steps}
    meta = metadata(frames.contexts, modality, cfg.input_size, exported.mean_rgb,
                    exported.std_rgb, cfg.scan_beams, frames.scan_beams_in, cfg.scan_clip_m,
                    training, memory_settings(cfg))
    onnx_path = out.with_suffix(".onnx")
    check = val_idx[:16]
    export(exported.model, meta, out, onnx_path, frames.images[check], frames.scans[check])
    recall = matrix.diagonal() / np.maximum(matrix.sum(axis=1), 1)
    report = {**training, "modality": modality, "contexts": list(frames.contexts),
              "confusion": matrix.tolist(),
              "recall": dict(zip(frames.contexts, recall.round(4).tolist())),
              "history": trained.history}
    report_path = out.with_suffix(".report.json")
    write_text(report_path, json.dumps(report, indent=2) + "\n")
    png = out.with_suffix(".confusion.png")
    plot_confusion(matrix, frames.contexts, f"{modality.upper()} validation accuracy "
                   f"{accuracy:.1%}", png)
    return TrainResult(exported.model, modality, out, onnx_path, report_path, png,
                       frames.contexts, accuracy, matrix, trained.best_epoch, trained.epochs_run,
                       refit_steps, pick_device().type)


def _refit_report(on_refit_epoch: Callable[[int, int], None] | None) -> EpochReport | None:
    if on_refit_epoch is None:
        return None
    return lambda epoch, epochs, *_: on_refit_epoch(epoch, epochs)


def plot_confusion(matrix: np.ndarray, contexts: tuple[str, ...], title: str,
                   out_png: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(4.5, 4.0))
    ax.imshow(matrix, cmap="Blues")
    ax.set_xticks(range(len(contexts)), contexts)
    ax.set_yticks(range(len(contexts)), contexts)
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    for (i, j), v in np.ndenumerate(matrix):
        ax.text(j, i, str(v), ha="center", va="center",
                color="white" if v > matrix.max() / 2 else "black", fontsize=8)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    try:
        return write_with(out_png, lambda tmp: fig.savefig(tmp, format="png", dpi=90))
    finally:
        plt.close(fig)


def format_confusion(matrix: np.ndarray, contexts: tuple[str, ...]) -> str:
    width = max(4, *(len(c) for c in contexts)) + 1
    lines = ["true \\ predicted".ljust(width) + "".join(c.rjust(width) for c in contexts)]
    for name, row in zip(contexts, matrix):
        lines.append(name.ljust(width) + "".join(str(v).rjust(width) for v in row))
    return "\n".join(lines)


# ---------------------------------------------------------------------------------- predict
@dataclass(frozen=True)
class Prediction:
    csv_path: Path
    contexts: tuple[str, ...]
    predicted: np.ndarray  #: per step, index into `contexts`
    confidence: np.ndarray
    active: list[str]  #: the runtime policy's active set per step ("default" or a context)
    agreement: float | None  #: per-frame agreement with segments.yaml, when present
    recall: dict[str, float]
    #: the same for the active set (what the robot would have switched to; "default" counts
    #: as wrong)
    active_agreement: float | None
    active_recall: dict[str, float]


def predict(model_path: Path, source: Path, config: Config, out: Path | None = None,
            ingest_progress: Callable[[int], None] | None = None) -> Prediction:
    """Per-step contexts of a demo directory or a bag (ingested to a temporary demo first)."""
    model = ContextModel(model_path)
    source = Path(source)
    if not source.exists():
        raise VagnError(f"not found: {source}")
    if source.is_dir() and (source / "manifest.json").is_file():
        return _predict_demo(model, source, config, out or source / "predictions.csv")
    from vagn.ingest import ingest

    with tempfile.TemporaryDirectory(prefix="vagn-predict-") as tmp:
        demo = ingest([source], Path(tmp) / "demo", config).out
        return _predict_demo(model, demo, config,
                             out or source.with_name(source.name + ".predictions.csv"))


def _predict_demo(model: ContextModel, demo_dir: Path, config: Config, out: Path) -> Prediction:
    from vagn.ingest import Demo

    meta = model.metadata
    demo = Demo.load(demo_dir)
    raw = np.asarray(demo.require_images())
    seg_file = demo_dir / "segments.yaml"
    labels = None
    if seg_file.is_file():
        from vagn.segment.segments import Segmentation

        seg = Segmentation.load(seg_file)
        names = seg.contexts
        unknown = [c for c in names if c not in meta.contexts]
        if unknown:
            raise VagnError(f"{seg_file}: context '{unknown[0]}' is not one the model knows "
                            f"({', '.join(meta.contexts)})")
        labels = np.asarray([meta.contexts.index(names[i])
                             for i in seg.labels(demo.stamp_ns, where=str(seg_file))])
    settings = PolicySettings.from_context(config.context)
    p = demo_probabilities(model, raw, np.asarray(demo.scan_ranges), np.asarray(demo.time_s),
                           travelled_m(np.asarray(demo.pose)[:, :2]), settings.rate_hz)
    predicted, confidence = p.argmax(axis=1), p.max(axis=1)
    active = active_at_rate(ContextPolicy(settings), np.asarray(demo.time_s),
                            [meta.contexts[k] for k in predicted], confidence, settings.rate_hz)
    agreement: float | None = None
    active_agreement: float | None = None
    recall: dict[str, float] = {}
    active_recall: dict[str, float] = {}
    if labels is not None:
        agreement, recall = _agreement(predicted, labels, meta.contexts)
        index = {name: k for k, name in enumerate(meta.contexts)}
        active_idx = np.asarray([index.get(a, -1) for a in active])  # "default": never right
        active_agreement, active_recall = _agreement(active_idx, labels, meta.contexts)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["step", "time_s", "predicted", "confidence", "active"]
                    + (["label"] if labels is not None else []))
    for i in range(len(p)):
        row = [i, f"{demo.time_s[i]:.3f}", meta.contexts[predicted[i]], f"{confidence[i]:.4f}",
               active[i]]
        writer.writerow(row + ([meta.contexts[labels[i]]] if labels is not None else []))
    write_text(out, buf.getvalue())
    return Prediction(out, tuple(meta.contexts), predicted, confidence, active, agreement,
                      recall, active_agreement, active_recall)


def rate_slots(time_s: np.ndarray, rate_hz: float) -> np.ndarray:
    """Which recorded frames the robot's node would judge: the newest frame once its slot has
    come, slots `1 / rate_hz` s apart (N bool)."""
    period_s = 1.0 / rate_hz
    out, next_slot = np.zeros(len(time_s), dtype=bool), -np.inf
    for i, t in enumerate(time_s):
        if t >= next_slot - 1e-6:  # 20 Hz stamps reach a 0.2 s slot only up to rounding
            out[i], next_slot = True, t + period_s
    return out


def demo_probabilities(model: ContextModel, images: np.ndarray, scan_ranges: np.ndarray,
                       time_s: np.ndarray, travelled: np.ndarray, rate_hz: float,
                       batch: int = 64) -> np.ndarray:
    """N×K softmax of every recorded frame. A memory model's past frame is the one the robot
    would have had: its memory holds the frames judged at `rate_hz` (`rate_slots`), and the
    choice is the runtime's (`FrameMemory`); every frame is embedded first, then judged."""
    meta = model.metadata

    def inputs(lo: int, hi: int) -> tuple[np.ndarray, np.ndarray | None]:
        x = images_to_input(images[lo:hi], "rgb8", meta.input_size)
        s = None
        if meta.modality == "vg":
            s = scan_to_input(scan_ranges[lo:hi], meta.scan_beams, meta.scan_clip_m,
                              meta.scan_beams_in)
        return x, s

    n = len(images)
    if not model.memory.enabled:
        return np.concatenate([softmax(model.logits(*inputs(lo, min(lo + batch, n))))
                               for lo in range(0, n, batch)])
    embeddings = np.concatenate([model.run(*inputs(lo, min(lo + batch, n)))[1]
                                 for lo in range(0, n, batch)])
    memory, slots = FrameMemory(model.memory), rate_slots(time_s, rate_hz)
    past = np.zeros_like(embeddings)
    has = np.zeros((n, 1), np.float32)
    for i in range(n):
        got = memory.past(float(travelled[i]), float(time_s[i]))
        if got is not None:
            past[i], has[i] = got, 1.0
        if slots[i]:
            memory.add(float(travelled[i]), float(time_s[i]), embeddings[i])
    out = []
    for lo in range(0, n, batch):
        hi = min(lo + batch, n)
        out.append(softmax(model.run(*inputs(lo, hi), past[lo:hi], has[lo:hi])[0]))
    return np.concatenate(out)


def active_at_rate(policy: ContextPolicy, time_s: np.ndarray, predicted: Sequence[str],
                   confidence: np.ndarray, rate_hz: float) -> list[str]:
    """The runtime policy's active set ("default" or a context) at every recorded frame, run as
    the robot's node runs it: on the newest frame once its slot has come (slots `1 / rate_hz` s
    apart), the decision holding until the next. The policy counts predictions, not frames, so
    at the paper's 5 Hz a marginal new context wins (M − 1) / 5 s after it is first seen, a
    confident one at once, whatever the recording's frame rate."""
    active, current = [], "default"
    for t, name, c, slot in zip(time_s, predicted, confidence, rate_slots(time_s, rate_hz)):
        if slot:
            current = policy.observe(name, float(c), float(t)).context or "default"
        active.append(current)
    return active


def _agreement(pred: np.ndarray, labels: np.ndarray,
               contexts: Sequence[str]) -> tuple[float, dict[str, float]]:
    recall = {name: float((pred[labels == k] == k).mean())
              for k, name in enumerate(contexts) if (labels == k).any()}
    return float((pred == labels).mean()), recall
