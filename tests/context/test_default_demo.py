"""The context predictor on the simulator's default demo (slow: trains the memory V and VG
networks, the defaults, each with its refit on every frame; ~5 minutes).

Issue 22's targets, on a demo simulated with another seed (unseen noise, lighting and sun):
VG recall ≥ 90 % in every context, V agreement ≥ 90 %, and VG's active set (the runtime
policy's) ≥ 95 % with no more switches than context changes plus one per 200 frames. The
validation bounds are the earlier issue's (VG 95 %, V 85 %).

Why memory: the context of a frame is the region the robot stands in, while the camera's nearest
ground is 0.67 m ahead: just before a terrain change the camera sees only the new ground, and
just after a bin region ends (1 m after its last bin) the bin is beside or behind the robot. The
single-frame networks (`context.memory_m: 0`) therefore passed or failed the 90 % recall by a
frame or two, with the CPU, the thread count and the seed (lowest recall on the seed-7 demo
84.9–94.2 %, at CN's end; V agreement 77–92 %). The frame from 0.95 m back tells them apart.

Measured with the memory networks (training seed 0, 2 threads, on this 2-core machine; the
seed-7 demo, then the seed-8 one): VG validation 100 %, agreement 99.0 / 98.3 %, lowest recall
97.0 (CO) / 94.7 % (CO), active set 96.7 / 95.0 % with 9 switches for 8 changes; V validation
95.7 %, agreement 94.2 / 97.3 % (CH's recall 66 / 92 %: hostile and open bins confused), active
set 93.5 / 95.0 %. The seeds and thread counts of the issue note are measured in its note.
Training is deterministic on one machine and thread count, not across CPUs or thread counts.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.sim.courses import default_demo
from vagn.config import Config
from vagn.context import predict, train

pytestmark = pytest.mark.slow
#: the issue's targets for the memory predictors (the defaults), on a demo of another seed
VAL_ACCURACY = {"v": 0.85, "vg": 0.95}  # the held-out model's (single-frame measurements above)
AGREEMENT_OTHER_SEED = {"v": 0.90, "vg": 0.95}
RECALL_OTHER_SEED = 0.90  # VG, every context
ACTIVE_AGREEMENT = 0.95  # VG: the policy's active set against the ground truth
SWITCHES_PER_FRAME = 1 / 200  # beyond one switch per context change (and the first)


@pytest.fixture(scope="module")
def demos(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("context-default")
    return default_demo(root, 0), default_demo(root, 7)


@pytest.mark.parametrize("modality", ["v", "vg"])
def test_validation_accuracy_and_recall_on_another_seed(demos, modality: str,
                                                        tmp_path: Path) -> None:
    demo, other = demos
    config = Config()
    assert config.context.memory_m > 0  # the default predictor has memory
    result = train(demo, tmp_path / f"{modality}.pt", config, modality, seed=0)
    assert result.contexts == ("GO", "CO", "GH", "GN", "CH", "CN")
    assert result.val_accuracy >= VAL_ACCURACY[modality], result.confusion
    pred = predict(result.onnx_path, other, config, tmp_path / "p.csv")
    assert pred.agreement is not None and pred.active_agreement is not None
    active = np.asarray(pred.active)
    switches = int((active[1:] != active[:-1]).sum()) + int(active[0] != "default")
    labels = np.asarray([result.contexts.index(c) for c in _labels(tmp_path / "p.csv")])
    changes = int((labels[1:] != labels[:-1]).sum()) + 1  # and the first: default → a context
    print(f"{modality}: val {result.val_accuracy:.3f}; seed 7 agreement {pred.agreement:.3f}, "
          f"recall {pred.recall}; active {pred.active_agreement:.3f}, {switches} switches "
          f"for {changes - 1} changes")
    assert pred.agreement >= AGREEMENT_OTHER_SEED[modality], pred.recall
    if modality == "vg":
        assert min(pred.recall.values()) >= RECALL_OTHER_SEED, pred.recall
        assert pred.active_agreement >= ACTIVE_AGREEMENT, pred.active_recall
        assert switches <= changes + len(active) * SWITCHES_PER_FRAME, switches


def _labels(csv_path: Path) -> list[str]:
    rows = csv_path.read_text().splitlines()
    return [r.split(",")[-1] for r in rows[1:]]
