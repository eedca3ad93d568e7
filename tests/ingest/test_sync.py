from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.conftest import MS
from vagn.ingest.sync import (
    Bracket,
    bracketing,
    interpolate_odometry,
    latest_not_newer,
    sort_stream,
    staleness_bound,
    uniform_steps,
)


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


def reference_bracket(
    stream: list[int], steps: list[int], max_age: int, hold: int
) -> list[tuple[int, int, float]]:
    """(lo, hi, frac) per step, message by message (the stream is sorted)."""
    out = []
    for s in steps:
        before = [i for i, t in enumerate(stream) if t <= s]
        after = [i for i, t in enumerate(stream) if t > s]
        b = before[-1] if before else None  # the later-recorded among equal stamps
        a = max(i for i in after if stream[i] == stream[after[0]]) if after else None
        if b is not None and stream[b] == s:
            out.append((b, b, 0.0))
            continue
        ok_b = b is not None and s - stream[b] <= max_age
        ok_a = a is not None and stream[a] - s <= max_age
        if ok_b and ok_a:
            assert a is not None and b is not None
            out.append((b, a, (s - stream[b]) / (stream[a] - stream[b])))
        elif ok_b and b is not None and s - stream[b] <= hold:
            out.append((b, b, 0.0))
        elif ok_a and a is not None and stream[a] - s <= hold:
            out.append((a, a, 0.0))
        else:
            out.append((-1, -1, 0.0))
    return out


@settings(max_examples=300, deadline=None)
@given(
    st.lists(st.integers(0, 1000), max_size=30),
    st.lists(st.integers(-50, 1100), max_size=30),
    st.integers(0, 200),
    st.integers(0, 200),
)
def test_bracketing_matches_reference(
    stream: list[int], steps: list[int], age: int, hold: int
) -> None:
    stream_sorted = np.sort(np.asarray(stream, dtype=np.int64))
    got = bracketing(stream_sorted, np.asarray(steps, dtype=np.int64), age, hold)
    want = reference_bracket(stream_sorted.tolist(), steps, age, hold)
    assert list(zip(got.lo.tolist(), got.hi.tolist())) == [(lo, hi) for lo, hi, _ in want]
    assert got.frac.tolist() == pytest.approx([f for _, _, f in want])
    # held: one message's value without one at the step's time
    held = [lo >= 0 and lo == hi and stream_sorted[lo] != s for (lo, hi, _), s in zip(want, steps)]
    assert got.held.tolist() == held


def test_bracketing_holds_one_side_only_within_the_hold() -> None:
    stream = np.array([100, 200])
    # 250: only 200 before it (none after); 50 old is within the bound 60 and the hold 60
    assert bracketing(stream, np.array([250]), 60, 60).lo.tolist() == [1]
    # ... but not within a hold of 40 (tf's tolerance shorter than the bound)
    assert bracketing(stream, np.array([250]), 60, 40).lo.tolist() == [-1]
    # the bounds are inclusive on both sides, as `latest_not_newer`'s
    assert bracketing(stream, np.array([250, 50]), 50, 50).lo.tolist() == [1, 0]
    assert bracketing(stream, np.array([250, 50]), 49, 50).lo.tolist() == [-1, -1]
    assert bracketing(stream, np.array([250, 50]), 50, 49).lo.tolist() == [-1, -1]
    # 150: both sides within the bound: interpolated even where the hold would not reach
    b = bracketing(stream, np.array([150]), 60, 0)
    assert (b.lo.tolist(), b.hi.tolist(), b.frac.tolist()) == ([0], [1], [0.5])


def test_interpolate_odometry_matches_reference() -> None:
    rng = np.random.default_rng(4)
    values = np.column_stack(
        [rng.normal(size=(40, 2)), rng.uniform(-math.pi, math.pi, 40), rng.normal(size=(40, 3))]
    )
    values[5, 2], values[6, 2] = 3.1, -3.1  # across ±π: the short way is 0.083 rad, not 6.2
    lo = rng.integers(0, 39, 200)
    lo[:3] = 5
    hi = np.where(rng.random(200) < 0.8, lo + 1, lo)
    frac = np.where(hi > lo, rng.random(200), 0.0)
    lo[-5:], hi[-5:] = -1, -1
    got = interpolate_odometry(values, Bracket(lo, hi, frac, np.zeros(200, dtype=bool)))
    for k in range(200):
        if lo[k] < 0:
            assert np.isnan(got[k]).all()
            continue
        a, b, f = values[lo[k]], values[hi[k]], frac[k]
        d = math.atan2(math.sin(b[2] - a[2]), math.cos(b[2] - a[2]))
        yaw = a[2] + f * d
        for j in (0, 1):
            assert got[k, j] == pytest.approx(a[j] + f * (b[j] - a[j]), abs=1e-12)
        nearer = a if f <= 0.5 else b
        assert got[k, 3:].tolist() == nearer[3:].tolist()
        assert math.cos(got[k, 2] - yaw) == pytest.approx(1.0, abs=1e-12)
        assert -math.pi < got[k, 2] <= math.pi
    # a quarter of the way from 3.1 to −3.1 is 3.1 + 0.021, wrapped; never towards 0
    one = Bracket(np.array([5]), np.array([6]), np.array([0.25]), np.array([False]))
    yaw = interpolate_odometry(values, one)[0, 2]
    assert yaw == pytest.approx(3.1 + 0.25 * (2 * math.pi - 6.2))


def test_staleness_bound_scales_to_a_slow_stream_only() -> None:
    fast = np.arange(0, 10**9, 20 * MS)  # 50 Hz
    slow = np.cumsum(np.full(20, 222 * MS))  # 4.5 Hz
    rare = np.cumsum(np.full(5, 2000 * MS))  # 0.5 Hz
    assert staleness_bound(fast, 0.2, 1.5, 1.0).effective_s == 0.2
    b = staleness_bound(slow, 0.2, 1.5, 1.0)
    assert b.scaled and b.median_period_s == pytest.approx(0.222)
    assert b.effective_s == pytest.approx(0.333)
    assert staleness_bound(rare, 0.2, 1.5, 1.0).effective_s == 1.0  # capped
    assert staleness_bound(rare, 3.0, 1.5, 1.0).effective_s == 3.0  # the configured one holds
    assert staleness_bound(slow, 0.2, 0.0, 1.0).effective_s == 0.2  # factor 0: off
    one = staleness_bound(np.array([5, 5]), 0.2, 1.5, 1.0)
    assert one.median_period_s is None and one.effective_s == 0.2
