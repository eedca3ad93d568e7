"""Benchmark helpers: timing and the JSON figure lines of docs/design.md §6."""

from __future__ import annotations

import json
import time
from collections.abc import Callable


def best_of(repeats: int, fn: Callable[[], object]) -> float:
    """The fastest of `repeats` runs (s): the least disturbed by a shared, noisy machine."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def figure(name: str, value: float, unit: str, baseline: float | None = None,
           note: str | None = None) -> None:
    """One JSON figure line; `note` says what the value and the baseline are where the name
    cannot (what was extrapolated, which work each side did)."""
    record: dict[str, object] = {"name": name, "value": round(value, 4), "unit": unit}
    if baseline is not None:
        record["baseline"] = round(baseline, 4)
        record["ratio"] = round(value / baseline, 4) if baseline else None
    if note is not None:
        record["note"] = note
    print(json.dumps(record, ensure_ascii=False))
