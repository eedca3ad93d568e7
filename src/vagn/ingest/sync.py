"""Time alignment: for every step, the latest message of a stream not newer than the step."""

from __future__ import annotations

import numpy as np


def sort_stream(stamps_ns: np.ndarray) -> np.ndarray:
    """Order of a stream by stamp; among equal stamps the later-recorded message comes last
    (so it is the one taken)."""
    return np.argsort(np.asarray(stamps_ns, dtype=np.int64), kind="stable")


def latest_not_newer(
    stream_ns_sorted: np.ndarray, steps_ns: np.ndarray, max_age_ns: int | None
) -> np.ndarray:
    """Index into the sorted stream for each step, −1 where nothing is fresh enough.

    A message counts for a step when `step − max_age ≤ stamp ≤ step`; `max_age_ns=None` means
    any earlier message counts (the global plan stays valid until replaced).
    """
    idx = np.searchsorted(stream_ns_sorted, steps_ns, side="right") - 1
    if len(stream_ns_sorted) == 0:
        return np.full(len(steps_ns), -1, dtype=np.int64)
    ok = idx >= 0
    if max_age_ns is not None:
        age = steps_ns - stream_ns_sorted[np.clip(idx, 0, None)]
        ok &= age <= max_age_ns
    return np.where(ok, idx, -1).astype(np.int64)


def uniform_steps(start_ns: int, end_ns: int, rate_hz: float) -> np.ndarray:
    period = 1e9 / rate_hz
    count = int(np.floor((end_ns - start_ns) / period)) + 1
    return start_ns + np.round(np.arange(count) * period).astype(np.int64)
