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

Network inputs: `image` N×3×h×w float32 RGB in [0, 1] (and `scan` N×beams float32 in [0, 1]
for VG); output: `logits` N×K.
"""

from __future__ import annotations

import contextlib
import json
import warnings
from pathlib import Path
from typing import Any, Dict, Iterator, List, Optional, Union

import numpy as np

from vagn.errors import VagnError

FORMAT_VERSION = 1
KIND = "vagn-context-model"
METADATA_KEY = "vagn"  # the ONNX property; the TorchScript extra file is METADATA_KEY + ".json"
EXTRA_FILE = METADATA_KEY + ".json"
MODALITIES = ("v", "vg")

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

    def logits(self, images: np.ndarray, scans: Optional[np.ndarray] = None) -> np.ndarray:
        images = np.ascontiguousarray(images, dtype=np.float32)
        if self.metadata.modality == "vg":
            if scans is None:
                raise VagnError(f"{self.path}: a VG model needs the laser scan too")
            scans = np.ascontiguousarray(scans, dtype=np.float32)
        return self._run(images, scans)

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

        def run(images: np.ndarray, scans: Optional[np.ndarray]) -> np.ndarray:
            with torch.no_grad():
                args = [torch.from_numpy(images)]
                if scans is not None:
                    args.append(torch.from_numpy(scans))
                return module(*args).numpy()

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
        names = [i.name for i in session.get_inputs()]

        def run(images: np.ndarray, scans: Optional[np.ndarray]) -> np.ndarray:
            feed = {names[0]: images}
            if scans is not None:
                feed[names[1]] = scans
            return np.asarray(session.run(None, feed)[0])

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
