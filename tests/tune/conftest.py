from __future__ import annotations

from pathlib import Path

import pytest

from tests.sim.courses import simulated_bag
from vagn.config import Config
from vagn.ingest import ingest
from vagn.segment.core import segment


@pytest.fixture(scope="session")
def small_demo(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A short simulated demo (straight course: GO, GH, CO, CN) with its true segments."""
    root = tmp_path_factory.mktemp("tune-demo")
    result = simulated_bag(root / "s.bag", length_m=8.0)
    demo = ingest([result.bag], root / "demo", Config()).out
    segment(demo, manual=result.segments)
    return demo


def small_config(**tune: object) -> Config:
    return Config().with_overrides(tune={"min_steps": 10, "popsize": 6, **tune})
