from __future__ import annotations

from vagn.config import Config


def small_config(**tune: object) -> Config:
    return Config().with_overrides(tune={"min_steps": 10, "popsize": 6, **tune})
