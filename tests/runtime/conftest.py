"""Fixtures for the runtime tests: small trained models and libraries written by vagn.tune."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from vagn.config import Config
from vagn.planners.params import space_for
from vagn.tune.library import ContextEntry, Library

TERRAIN = {"GO": "grass", "GH": "grass", "CO": "cement", "CN": "cement"}


def small_context_config(**context: object) -> Config:
    return Config().with_overrides(context={"input_size": (32, 40), "scan_beams": 90,
                                            "epochs": 2, "batch_size": 16, "guard_steps": 2,
                                            **context})


def make_library(path: Path, planner: str, contexts: list[str],
                 layer: str = "inflater_layer") -> Library:
    """A library as vagn tune writes it: the start values as the default set, and per context
    distinct values of every tuned parameter (inside the tuning boxes)."""
    space = space_for(planner)
    default = dict(space.start)
    entries = {}
    for k, name in enumerate(contexts):
        values = {}
        for p in space.parameters:
            frac = (k + 1) / (len(contexts) + 1)
            v = p.lower + frac * (p.upper - p.lower)
            values[p.name] = int(round(v)) if p.integer else round(v, 6)
        entries[name] = ContextEntry(values, {"loss_default": 0.3, "loss_tuned": 0.1,
                                              "steps": 40})
    cfg = Config().with_overrides(planner={"name": planner})
    lib = Library(planner, tuple(space.names), default, entries,
                  fixed=dict(cfg.planner.fixed(cfg.robot)),
                  bounds={p.name: (p.lower, p.upper) for p in space.parameters},
                  inflation_layer=layer)
    lib.write(path)
    return lib


@pytest.fixture(scope="session")
def v_model(small_demo: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A V model of the small demo's four contexts (two epochs: for its files, not its skill)."""
    from vagn.context import train

    root = tmp_path_factory.mktemp("runtime-v")
    return train(small_demo, root / "model.pt", small_context_config(), "v", seed=0).model_path


@pytest.fixture(scope="session")
def terrain_segments(small_demo: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The small demo's segments with two contexts by terrain: grass (GO, GH), cement (CO, CN)."""
    data = yaml.safe_load((small_demo / "segments.yaml").read_text())
    data["contexts"] = ["grass", "cement"]
    for seg in data["segments"]:
        seg["context"] = TERRAIN[seg["context"]]
    path = tmp_path_factory.mktemp("terrain") / "segments.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@pytest.fixture(scope="session")
def vg_terrain_memory_model(small_demo: Path, terrain_segments: Path,
                            tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The same VG model as a memory network (the default, 0.95 m back): the node's test
    feeds it odometry. Twelve epochs at 0.001: at vg_terrain_model's 0.005 (8 epochs) the
    memory network collapsed to one context on this small demo (single-frame accuracy 0.38;
    here 0.86, with the past frame 0.87)."""
    from vagn.context import train

    root = tmp_path_factory.mktemp("runtime-vg-memory")
    cfg = small_context_config(epochs=12, learning_rate=0.001)
    assert cfg.context.memory_m > 0
    return train(small_demo, root / "model.pt", cfg, "vg", seed=0,
                 segments=terrain_segments).model_path


@pytest.fixture(scope="session")
def vg_terrain_model(small_demo: Path, terrain_segments: Path,
                     tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A VG model that tells grass from cement confidently (eight epochs), single-frame (the
    bundle tests' single-frame and version-1 cases)."""
    from vagn.context import train

    root = tmp_path_factory.mktemp("runtime-vg")
    cfg = small_context_config(epochs=8, learning_rate=0.005, memory_m=0.0)
    return train(small_demo, root / "model.pt", cfg, "vg", seed=0,
                 segments=terrain_segments).model_path
