from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from vagn.ingest.sync import latest_not_newer, sort_stream, uniform_steps


def reference(stream: list[int], steps: list[int], max_age: int | None) -> list[int]:
    out = []
    for s in steps:
        best = -1
        for i, t in enumerate(stream):
            if t <= s and (max_age is None or s - t <= max_age):
                best = i  # stream is sorted: the last qualifying one is the latest
        out.append(best)
    return out


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.integers(0, 1000), max_size=30),
    st.lists(st.integers(-50, 1100), max_size=30),
    st.one_of(st.none(), st.integers(0, 200)),
)
def test_latest_not_newer_matches_reference(
    stream: list[int], steps: list[int], age: int | None
) -> None:
    stream_sorted = np.sort(np.asarray(stream, dtype=np.int64))
    got = latest_not_newer(stream_sorted, np.asarray(steps, dtype=np.int64), age)
    assert got.tolist() == reference(stream_sorted.tolist(), steps, age)


def test_equal_stamps_take_the_later_recorded() -> None:
    stamps = np.array([30, 10, 20, 10])
    order = sort_stream(stamps)
    assert order.tolist() == [1, 3, 2, 0]
    idx = latest_not_newer(stamps[order], np.array([10]), None)
    assert order[idx[0]] == 3


def test_uniform_steps() -> None:
    steps = uniform_steps(1_000, 1_000 + 10**9, 10.0)
    assert len(steps) == 11
    assert np.all(np.diff(steps) == 10**8)
