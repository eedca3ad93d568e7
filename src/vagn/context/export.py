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
from vagn.runtime.model_file import (
    EXTRA_FILE,
    FORMAT_VERSION,
    KIND,
    METADATA_KEY,
    ContextModel,
    torchscript_notices_silenced,
)

ONNX_OPSET = 17  # onnxruntime builds of the Noetic era read up to 17
AGREEMENT = 1e-5  # the largest logit difference tolerated between a file and the network


def metadata(contexts: tuple[str, ...], modality: str, input_hw: tuple[int, int],
             mean_rgb: tuple[float, ...], std_rgb: tuple[float, ...], scan_beams: int,
             scan_beams_in: int, scan_clip_m: float, training: dict[str, Any]) -> dict[str, Any]:
    return {
        "format_version": FORMAT_VERSION, "kind": KIND, "contexts": list(contexts),
        "modality": modality, "input_size": list(input_hw), "mean_rgb": list(mean_rgb),
        "std_rgb": list(std_rgb), "scan_beams": scan_beams, "scan_beams_in": scan_beams_in,
        "scan_clip_m": scan_clip_m, "training": training, "torch_version": torch.__version__,
    }


def export(model: nn.Module, meta: dict[str, Any], out_pt: Path, out_onnx: Path,
           check_images: np.ndarray, check_scans: np.ndarray) -> None:
    """Write both files atomically, then verify them on the `check_*` inputs."""
    model = model.cpu().eval()
    text = json.dumps(meta, sort_keys=True)
    args = _inputs(meta, check_images[:1], check_scans[:1])
    with torchscript_notices_silenced():
        scripted = torch.jit.script(model)
        write_with(out_pt, lambda tmp: torch.jit.save(scripted, str(tmp),
                                                       _extra_files={EXTRA_FILE: text}))
        write_with(out_onnx, lambda tmp: _write_onnx(model, args, meta, text, tmp))
    with torch.no_grad():
        expected = model(*_inputs(meta, check_images, check_scans)).numpy()
    for path in (out_pt, out_onnx):
        loaded = ContextModel(path)
        got = loaded.logits(check_images, check_scans if meta["modality"] == "vg" else None)
        worst = float(np.abs(got - expected).max())
        if worst > AGREEMENT:
            raise RuntimeError(f"{path} differs from the trained network by {worst:.2e}")


def _inputs(meta: dict[str, Any], images: np.ndarray, scans: np.ndarray) -> tuple[torch.Tensor,
                                                                                   ...]:
    x = torch.from_numpy(np.ascontiguousarray(images, dtype=np.float32))
    if meta["modality"] == "vg":
        return x, torch.from_numpy(np.ascontiguousarray(scans, dtype=np.float32))
    return (x,)


def _write_onnx(model: nn.Module, args: tuple[torch.Tensor, ...], meta: dict[str, Any],
                text: str, path: Path) -> None:
    import onnx

    names = ["image", "scan"][: len(args)]
    # The TorchScript-based exporter writes opset 17 directly (the torch.export-based one
    # starts at 18 and converts down, less reliably) and keeps the batch axis dynamic.
    torch.onnx.export(model, args, str(path), opset_version=ONNX_OPSET, dynamo=False,
                      input_names=names, output_names=["logits"],
                      dynamic_axes={n: {0: "batch"} for n in [*names, "logits"]})
    proto = onnx.load(str(path))
    entry = proto.metadata_props.add()
    entry.key, entry.value = METADATA_KEY, text
    proto.producer_name = "vagn"
    onnx.checker.check_model(proto)
    onnx.save(proto, str(path))
