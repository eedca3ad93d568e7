"""Writing a trained context network as TorchScript (`model.pt`) and ONNX (`model.onnx`), each
carrying the metadata of `vagn.runtime.model_file`, and checking that both files, loaded back
through the runtime, reproduce the in-memory network."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from vagn.atomic import write_with
from vagn.context.networks import IMAGE_EMBEDDING
from vagn.runtime.memory import MemorySettings
from vagn.runtime.model_file import (
    EXTRA_FILE,
    FORMAT_VERSION,
    INPUTS,
    KIND,
    METADATA_KEY,
    ContextModel,
    torchscript_notices_silenced,
)

ONNX_OPSET = 17  # onnxruntime builds of the Noetic era read up to 17
AGREEMENT = 1e-5  # the largest logit difference tolerated between a file and the network


def metadata(contexts: tuple[str, ...], modality: str, input_hw: tuple[int, int],
             mean_rgb: tuple[float, ...], std_rgb: tuple[float, ...], scan_beams: int,
             scan_beams_in: int, scan_clip_m: float, training: dict[str, Any],
             memory: MemorySettings | None = None) -> dict[str, Any]:
    meta = {
        "format_version": FORMAT_VERSION, "kind": KIND, "contexts": list(contexts),
        "modality": modality, "input_size": list(input_hw), "mean_rgb": list(mean_rgb),
        "std_rgb": list(std_rgb), "scan_beams": scan_beams, "scan_beams_in": scan_beams_in,
        "scan_clip_m": scan_clip_m, "training": training, "torch_version": torch.__version__,
        "memory_m": 0.0,
    }
    if memory is not None and memory.enabled:
        meta.update({"memory_m": memory.memory_m, "memory_range_m": list(memory.range_m),
                     "memory_max_age_s": memory.max_age_s, "embedding_size": IMAGE_EMBEDDING})
    return meta


def export(model: nn.Module, meta: dict[str, Any], out_pt: Path, out_onnx: Path,
           check_images: np.ndarray, check_scans: np.ndarray) -> None:
    """Write both files atomically, then verify them on the `check_*` inputs (a memory model:
    with every other frame's past frame given, the embedding output too)."""
    model = model.cpu().eval()
    text = json.dumps(meta, sort_keys=True)
    feed = _feed(model, meta, check_images, check_scans)
    names = list(feed)
    outputs = ["logits", "embedding"] if "has_past" in feed else ["logits"]
    with torchscript_notices_silenced():
        scripted = torch.jit.script(model)
        write_with(out_pt, lambda tmp: torch.jit.save(scripted, str(tmp),
                                                       _extra_files={EXTRA_FILE: text}))
        first = tuple(torch.from_numpy(v[:1]) for v in feed.values())
        write_with(out_onnx, lambda tmp: _write_onnx(model, first, names, outputs, text, tmp))
    with torch.no_grad():
        out = model(*[torch.from_numpy(v) for v in feed.values()])
    expected = [o.numpy() for o in (out if isinstance(out, tuple) else (out,))]
    for path in (out_pt, out_onnx):
        loaded = ContextModel(path)
        logits, embedding = loaded.run(feed["image"], feed.get("scan"),
                                       feed.get("past_embedding"), feed.get("has_past"))
        got = [logits] + ([embedding] if embedding is not None else [])
        if len(got) != len(expected):
            raise RuntimeError(f"{path} has {len(got)} outputs, the network {len(expected)}")
        worst = max(float(np.abs(g - e).max()) for g, e in zip(got, expected))
        if worst > AGREEMENT:
            raise RuntimeError(f"{path} differs from the trained network by {worst:.2e}")


def _feed(model: nn.Module, meta: dict[str, Any], images: np.ndarray,
          scans: np.ndarray) -> dict[str, np.ndarray]:
    """The check inputs by name, in the order the network takes them (`INPUTS`)."""
    feed = {"image": np.ascontiguousarray(images, dtype=np.float32)}
    if meta["modality"] == "vg":
        feed["scan"] = np.ascontiguousarray(scans, dtype=np.float32)
    if float(meta.get("memory_m", 0.0)) > 0:
        n = len(images)
        with torch.no_grad():  # real embeddings: the frames' own, rolled by one
            now = model.image(torch.from_numpy(feed["image"])).numpy()  # type: ignore
        feed["past_embedding"] = np.roll(now, 1, axis=0)
        feed["has_past"] = (np.arange(n) % 2 == 0).astype(np.float32).reshape(n, 1)
    assert list(feed) == [k for k in INPUTS if k in feed]
    return feed


def _write_onnx(model: nn.Module, args: tuple[torch.Tensor, ...], names: list[str],
                outputs: list[str], text: str, path: Path) -> None:
    import onnx

    # The TorchScript-based exporter writes opset 17 directly (the torch.export-based one
    # starts at 18 and converts down, less reliably) and keeps the batch axis dynamic.
    torch.onnx.export(model, args, str(path), opset_version=ONNX_OPSET, dynamo=False,
                      input_names=names, output_names=outputs,
                      dynamic_axes={n: {0: "batch"} for n in [*names, *outputs]})
    proto = onnx.load(str(path))
    entry = proto.metadata_props.add()
    entry.key, entry.value = METADATA_KEY, text
    proto.producer_name = "vagn"
    onnx.checker.check_model(proto)
    onnx.save(proto, str(path))
