"""Context model files with and without memory (`vagn.context.export`, read back by
`vagn.runtime.model_file`), and files of the previous format version."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from vagn.context.export import export, metadata
from vagn.context.networks import IMAGE_EMBEDDING, build
from vagn.runtime.memory import MemorySettings
from vagn.runtime.model_file import FORMAT_VERSION, ContextModel

HW = (32, 40)
MEMORY = MemorySettings(0.95, (0.8, 1.1), 3.0)


def _net(modality: str, memory: bool) -> torch.nn.Module:
    torch.manual_seed(0)
    return build(modality, 3, HW, [0.4, 0.5, 0.3], [0.2, 0.2, 0.2], memory).eval()


def _inputs(n: int = 6) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    return (rng.random((n, 3, *HW), dtype=np.float32),
            rng.random((n, 90), dtype=np.float32))


def _meta(modality: str, memory: MemorySettings | None) -> dict:
    return metadata(("A", "B", "C"), modality, HW, (0.4, 0.5, 0.3), (0.2, 0.2, 0.2), 90, 90,
                    5.0, {"seed": 0}, memory)


@pytest.mark.parametrize("modality", ["v", "vg"])
def test_a_memory_model_s_files_take_the_past_embedding(modality: str, tmp_path: Path) -> None:
    net = _net(modality, True)
    images, scans = _inputs()
    export(net, _meta(modality, MEMORY), tmp_path / "m.pt", tmp_path / "m.onnx", images, scans)
    s = scans if modality == "vg" else None
    for name in ("m.pt", "m.onnx"):
        model = ContextModel(tmp_path / name)
        assert model.memory == MEMORY and model.metadata.format_version == FORMAT_VERSION
        alone, emb = model.run(images, s)
        assert emb is not None and emb.shape == (6, IMAGE_EMBEDDING)
        # the embedding is the frame's alone; with no past frame the current one stands in
        same, _ = model.run(images, s, emb, np.ones(6))
        np.testing.assert_allclose(alone, same, atol=1e-5)
        np.testing.assert_allclose(model.logits(images, s), alone, atol=1e-6)
        # another frame's embedding as the past one changes the answer, for that frame only
        past = np.roll(emb, 1, axis=0)
        mixed, emb2 = model.run(images, s, past, np.array([1, 0, 1, 0, 1, 0]))
        np.testing.assert_allclose(emb2, emb, atol=1e-6)
        np.testing.assert_allclose(mixed[1::2], alone[1::2], atol=1e-5)
        assert np.abs(mixed[0::2] - alone[0::2]).max() > 1e-4


@pytest.mark.parametrize("modality", ["v", "vg"])
def test_a_single_frame_model_has_no_memory(modality: str, tmp_path: Path) -> None:
    net = _net(modality, False)
    images, scans = _inputs()
    export(net, _meta(modality, None), tmp_path / "m.pt", tmp_path / "m.onnx", images, scans)
    model = ContextModel(tmp_path / "m.onnx")
    assert not model.memory.enabled
    logits, emb = model.run(images, scans if modality == "vg" else None)
    assert emb is None and logits.shape == (6, 3)


@pytest.mark.parametrize("modality", ["v", "vg"])
def test_files_of_format_version_1_still_load_and_run(modality: str, tmp_path: Path) -> None:
    """A file written before memory networks: version 1, no memory keys."""
    net = _net(modality, False)
    images, scans = _inputs()
    meta = {k: v for k, v in _meta(modality, None).items() if not k.startswith("memory")}
    meta["format_version"] = 1
    export(net, meta, tmp_path / "m.pt", tmp_path / "m.onnx", images, scans)
    s = scans if modality == "vg" else None
    with torch.no_grad():
        expected = net(*[torch.from_numpy(a) for a in ([images, scans] if s is not None
                                                        else [images])]).numpy()
    for name in ("m.pt", "m.onnx"):
        model = ContextModel(tmp_path / name)
        assert model.metadata.format_version == 1 and not model.memory.enabled
        np.testing.assert_allclose(model.logits(images, s), expected, atol=1e-5)


def test_damaged_memory_metadata_is_refused(tmp_path: Path) -> None:
    from vagn.errors import VagnError
    from vagn.runtime.model_file import ModelMetadata

    meta = _meta("v", MEMORY)
    ModelMetadata(json.loads(json.dumps(meta)), "ok")
    for bad in ({"memory_m": 2.0}, {"memory_range_m": [1.0]}, {"embedding_size": 0},
                {"memory_max_age_s": -1}):
        with pytest.raises(VagnError, match="metadata"):
            ModelMetadata({**meta, **bad}, "m.onnx")
