"""Context model files: the TorchScript file (`model.pt`) and its ONNX twin (`model.onnx`).

Both carry the same metadata as JSON — the TorchScript file as an extra file `vagn.json` in its
archive, the ONNX file as the model property `vagn` — so the robot needs nothing but the file:

| key              | meaning                                                              |
|------------------|----------------------------------------------------------------------|
| format_version   | this module's `FORMAT_VERSION`; a newer file is refused               |
| kind             | always `vagn-context-model`                                          |
| contexts         | context names in the order of the network's outputs                  |
| modality         | `v` (image) or `vg` (image + scan)                                   |
| input_size       | [h, w] the network's input; images are resized to it                  |
| mean_rgb/std_rgb | the normalisation the network applies inside (of RGB in [0, 1])      |
| scan_beams       | the pooled scan's length (VG)                                        |
| scan_beams_in    | the training laser's beam count; another laser is refused            |
| scan_clip_m      | the range clip before scaling                                        |
| training         | how it was trained (demo, seed, epochs, validation accuracy)         |
| memory_m         | (2) metres of travel back to the past frame; 0: a single-frame model  |
| memory_range_m   | (2) [low, high] the distances back it was trained on; none outside     |
| memory_max_age_s | (2) a past frame older than this is not used                          |
| embedding_size   | (2) the length of a frame's embedding (memory models)                 |

Network inputs: `image` N×3×h×w float32 RGB in [0, 1] (and `scan` N×beams float32 in [0, 1]
for VG); output: `logits` N×K. A memory model (`memory_m` > 0) has two more inputs,
`past_embedding` N×E (the past frame's embedding, as this model output it then) and `has_past`
N×1 (1: use it; 0: the current frame stands in for the past one), and a second output,
`embedding` N×E (the current frame's, to keep for later): see `vagn.runtime.memory`.

Version 1 files (before memory networks) load and run as single-frame models.
"""

from __future__ import annotations

import contextlib
import json
import warnings
from pathlib import Path
from typing import Any, Dict, Iterator, List, Optional, Tuple, Union

import numpy as np

from vagn.errors import VagnError
from vagn.runtime.memory import MemorySettings

FORMAT_VERSION = 2
KIND = "vagn-context-model"
METADATA_KEY = "vagn"  # the ONNX property; the TorchScript extra file is METADATA_KEY + ".json"
EXTRA_FILE = METADATA_KEY + ".json"
MODALITIES = ("v", "vg")
#: the network's inputs in the order TorchScript takes them (those the model has)
INPUTS = ("image", "scan", "past_embedding", "has_past")

# torch 2.13 marks TorchScript (and the TorchScript-based ONNX exporter) deprecated. vagn keeps
# TorchScript on purpose (the users' artifact), so exactly these notices are silenced where
# vagn calls those functions; every other warning still shows.
TORCHSCRIPT_NOTICES = (
    r"`torch\.jit\.(script|trace|save|load)` is deprecated",
    r"You are using the legacy TorchScript-based ONNX export",
    r"The feature will be removed\. Please remove usage of this function",
)


@contextlib.contextmanager
def torchscript_notices_silenced() -> Iterator[None]:
    with warnings.catch_warnings():
        for pattern in TORCHSCRIPT_NOTICES:
            warnings.filterwarnings("ignore", message=pattern, category=DeprecationWarning)
        yield


class ModelMetadata:
    """The metadata of a context model file, validated."""

    def __init__(self, data: Dict[str, Any], where: str) -> None:
        if not isinstance(data, dict) or data.get("kind") != KIND:
            raise VagnError(f"{where}: not a vagn context model (no '{KIND}' metadata)")
        version = data.get("format_version")
        if not isinstance(version, int) or version > FORMAT_VERSION or version < 1:
            raise VagnError(f"{where}: model format_version {version} is not supported by this "
                            f"vagn (it reads 1 … {FORMAT_VERSION}): update vagn")
        try:
            self.contexts = [str(c) for c in data["contexts"]]  # type: List[str]
            self.modality = str(data["modality"])
            self.input_size = (int(data["input_size"][0]), int(data["input_size"][1]))
            self.mean_rgb = [float(v) for v in data["mean_rgb"]]
            self.std_rgb = [float(v) for v in data["std_rgb"]]
            self.scan_beams = int(data["scan_beams"])
            self.scan_beams_in = int(data["scan_beams_in"])
            self.scan_clip_m = float(data["scan_clip_m"])
        except (KeyError, TypeError, ValueError, IndexError) as err:
            raise VagnError(f"{where}: damaged vagn model metadata ({err})") from None
        try:
            memory_m = float(data.get("memory_m", 0.0))
            lo, hi = (float(v) for v in data.get("memory_range_m", (0.0, 0.0)))
            max_age_s = float(data.get("memory_max_age_s", 0.0))
            self.embedding_size = int(data.get("embedding_size", 0))
        except (TypeError, ValueError) as err:
            raise VagnError(f"{where}: damaged vagn model metadata ({err})") from None
        self.memory = MemorySettings(memory_m, (lo, hi), max_age_s)
        if memory_m < 0 or (memory_m > 0 and not (0 < lo <= memory_m <= hi and max_age_s > 0
                                                  and self.embedding_size > 0)):
            raise VagnError(f"{where}: damaged vagn model metadata (memory_m {memory_m:g}, "
                            f"range [{lo:g}, {hi:g}], max age {max_age_s:g} s, embedding "
                            f"{self.embedding_size})")
        if self.modality not in MODALITIES or len(self.contexts) < 2:
            raise VagnError(f"{where}: damaged vagn model metadata (modality "
                            f"'{self.modality}', {len(self.contexts)} contexts)")
        self.format_version = version
        self.training = data.get("training", {})
        self.data = dict(data)

    def to_json(self) -> str:
        return json.dumps(self.data, sort_keys=True)


class ContextModel:
    """A loaded model file: `logits(images, scans)` on preprocessed inputs (numpy in, out)."""

    def __init__(self, path: Union[str, Path]) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            raise VagnError(f"model file not found: {self.path}")
        with open(self.path, "rb") as f:
            magic = f.read(4)
        if magic[:2] == b"PK":
            self.backend = "torchscript"
            self._load_torchscript()
        else:
            self.backend = "onnxruntime"
            self._load_onnx()

    @property
    def contexts(self) -> List[str]:
        return self.metadata.contexts

    @property
    def memory(self) -> MemorySettings:
        return self.metadata.memory

    def logits(self, images: np.ndarray, scans: Optional[np.ndarray] = None) -> np.ndarray:
        """The logits of single frames (a memory model: each frame its own past one)."""
        return self.run(images, scans)[0]

    def run(self, images: np.ndarray, scans: Optional[np.ndarray] = None,
            past_embedding: Optional[np.ndarray] = None,
            has_past: Optional[np.ndarray] = None) -> Tuple[np.ndarray, Optional[np.ndarray]]:
        """(logits, embedding) of N frames. A memory model takes the past frames' embeddings
        (N×E) and which of them to use (N, bool or 0/1; default: none); its embedding is the
        current frames' (None for a single-frame model)."""
        images = np.ascontiguousarray(images, dtype=np.float32)
        n = images.shape[0]
        feed = {"image": images}
        if self.metadata.modality == "vg":
            if scans is None:
                raise VagnError(f"{self.path}: a VG model needs the laser scan too")
            feed["scan"] = np.ascontiguousarray(scans, dtype=np.float32)
        if self.memory.enabled:
            e = self.metadata.embedding_size
            past = (np.zeros((n, e), np.float32) if past_embedding is None
                    else np.ascontiguousarray(past_embedding, dtype=np.float32).reshape(n, e))
            has = (np.zeros((n, 1), np.float32) if has_past is None
                   else np.asarray(has_past, dtype=np.float32).reshape(n, 1))
            feed["past_embedding"], feed["has_past"] = past, has
        out = self._run(feed)
        return out[0], (out[1] if len(out) > 1 else None)

    # ------------------------------------------------------------------ backends
    def _load_torchscript(self) -> None:
        try:
            import torch
        except ImportError:
            raise VagnError(f"{self.path}: a TorchScript model needs torch; use the .onnx "
                            "file with onnxruntime instead") from None
        extra = {EXTRA_FILE: ""}
        try:
            with torchscript_notices_silenced():
                module = torch.jit.load(str(self.path), map_location="cpu", _extra_files=extra)
        except Exception as err:  # torch raises RuntimeError/ValueError for foreign files
            raise VagnError(f"{self.path}: not a loadable TorchScript file "
                            f"({str(err).splitlines()[0][:120]})") from None
        self.metadata = ModelMetadata(_parse_json(extra[EXTRA_FILE], self.path), str(self.path))
        module.eval()

        def run(feed: Dict[str, np.ndarray]) -> List[np.ndarray]:
            # TorchScript takes the inputs by position, in the order of `INPUTS`
            with torch.no_grad():
                out = module(*[torch.from_numpy(feed[k]) for k in INPUTS if k in feed])
            outs = out if isinstance(out, (tuple, list)) else (out,)
            return [o.numpy() for o in outs]

        self._run = run

    def _load_onnx(self) -> None:
        try:
            import onnxruntime
        except ImportError:
            raise VagnError(f"{self.path}: an ONNX model needs onnxruntime "
                            "(pip install onnxruntime)") from None
        options = onnxruntime.SessionOptions()
        options.intra_op_num_threads = 1
        options.inter_op_num_threads = 1
        try:
            session = onnxruntime.InferenceSession(str(self.path), options,
                                                   providers=["CPUExecutionProvider"])
        except Exception as err:  # onnxruntime's own error types vary across versions
            raise VagnError(f"{self.path}: not a vagn model (neither TorchScript nor a "
                            f"loadable ONNX file: {str(err).splitlines()[0][:120]})") from None
        props = session.get_modelmeta().custom_metadata_map
        if METADATA_KEY not in props:
            raise VagnError(f"{self.path}: not a vagn context model (no '{KIND}' metadata)")
        self.metadata = ModelMetadata(_parse_json(props[METADATA_KEY], self.path),
                                      str(self.path))

        def run(feed: Dict[str, np.ndarray]) -> List[np.ndarray]:
            # by name: version 1 files too name their inputs `image` and `scan`
            return [np.asarray(o) for o in session.run(None, feed)]

        self._run = run


def _parse_json(text: Union[str, bytes], path: Path) -> Any:
    try:
        return json.loads(text) if text else None
    except ValueError:
        raise VagnError(f"{path}: damaged vagn model metadata (not JSON)") from None


def softmax(logits: np.ndarray) -> np.ndarray:
    shifted = logits - logits.max(axis=-1, keepdims=True)
    e = np.exp(shifted)
    return e / e.sum(axis=-1, keepdims=True)
