"""The predictor's memory of frames a distance of travel back (`vagn.runtime.memory`)."""

from __future__ import annotations

import numpy as np
import pytest

from vagn.runtime.memory import (
    FrameMemory,
    MemorySettings,
    min_rate_hz,
    past_index,
    speed_band_mps,
    travelled_m,
)

SETTINGS = MemorySettings(0.95, (0.8, 1.1), 3.0)


def _emb(k: int) -> np.ndarray:
    return np.full(4, float(k), np.float32)


def test_travelled_is_the_path_length_from_zero() -> None:
    xy = np.array([[0.0, 0.0], [3.0, 4.0], [3.0, 4.0], [0.0, 0.0]])
    assert travelled_m(xy).tolist() == [0.0, 5.0, 5.0, 10.0]
    assert travelled_m(np.zeros((0, 2))).shape == (0,)


def test_the_entry_nearest_to_memory_m_back_inside_the_range() -> None:
    mem = FrameMemory(SETTINGS)
    for k, d in enumerate([0.0, 0.3, 0.6, 0.9, 1.2]):  # 1.5 m/s at 5 Hz
        mem.add(d, 0.2 * k, _emb(k))
    got = mem.past(1.5, 1.0)  # entries 1.5, 1.2, 0.9 (, 0.6 dropped) m back
    assert got is not None and got[0] == 2.0  # 0.9 m back is nearest to 0.95
    assert mem.past(1.75, 1.0)[0] == 3.0  # 0.85 back (entry 3) beats 1.15 (outside)


def test_no_entry_in_the_range_or_too_old_means_the_current_frame() -> None:
    mem = FrameMemory(SETTINGS)
    mem.add(0.0, 0.0, _emb(0))
    assert mem.past(0.5, 0.4) is None  # only 0.5 m travelled: the start
    assert mem.past(2.0, 1.0) is None  # 2 m back: outside the trained range
    assert mem.past(0.9, 3.5) is None  # 0.9 m back but 3.5 s old: stopped on the way
    assert mem.past(0.9, 2.9)[0] == 0.0


def test_lost_or_restarted_odometry_empties_the_memory() -> None:
    mem = FrameMemory(SETTINGS)
    mem.add(5.0, 0.0, _emb(0))
    assert mem.past(None, 0.5) is None and len(mem) == 0
    mem.add(5.0, 1.0, _emb(1))
    assert mem.past(0.3, 1.2) is None and len(mem) == 0  # the EKF restarted from zero


def test_entries_no_longer_usable_are_dropped() -> None:
    mem = FrameMemory(SETTINGS)
    for k in range(100):
        mem.add(0.3 * k, 0.2 * k, _emb(k))
    assert len(mem) <= 5  # 1.1 m of travel at 0.3 m per entry, and the newest


@pytest.mark.parametrize("seed", range(5))
def test_the_recorded_choice_is_the_runtime_s(seed: int) -> None:
    """`past_index` over recorded frames (training, `vagn predict`) picks the frame the
    runtime's ring would give, stops and turns on the spot included."""
    rng = np.random.default_rng(seed)
    n = 150
    speed = np.where(rng.random(n) < 0.15, 0.0, rng.uniform(0.2, 1.5, n))  # some stops
    t = np.arange(n) * 0.2
    d = np.concatenate([[0.0], np.cumsum(speed[:-1] * 0.2)])
    mem = FrameMemory(SETTINGS)
    for i in range(n):
        got = mem.past(float(d[i]), float(t[i]))
        j = past_index(d, t, i, SETTINGS.memory_m, SETTINGS)
        if j < 0:
            assert got is None
        else:
            assert got is not None and got[0] == float(j), (i, j)
        mem.add(float(d[i]), float(t[i]), _emb(i))


def _every_frame_finds_a_past(speeds_mps: np.ndarray, rate_hz: float) -> bool:
    """The slow reference: a frame every 1/rate_hz (2 ms more: the node predicts at the slot
    or a little after), speeds_mps[k] · 1/rate_hz on before frame k; the ring's answer at
    every frame once the start (max_age_s and 1.1 m) lies behind."""
    mem = FrameMemory(SETTINGS)
    ok = True
    d = 0.37
    for k, v in enumerate(speeds_mps):
        d += float(v) / rate_hz
        t = k * (1.0 / rate_hz + 0.002)
        if t > SETTINGS.max_age_s + 1.0 and k > 1.2 * rate_hz / min(speeds_mps) + 1:
            ok &= mem.past(d, t) is not None
        mem.add(d, t, _emb(k))
    return ok


@pytest.mark.parametrize("rate_hz", [5.0, 2.0, 1.5])
def test_the_speed_band_is_where_every_frame_finds_its_past_frame(rate_hz: float) -> None:
    """Whatever the speed does inside the band, every frame finds its past frame; beyond
    either end some frame does not: a little slower throughout, or now and then faster."""
    slowest, fastest = speed_band_mps(SETTINGS, rate_hz)
    assert fastest == pytest.approx(0.3 * rate_hz)
    # 14, 5, 4 frames surely younger than 3 s
    assert slowest == pytest.approx(0.8 * rate_hz / {5.0: 14, 2.0: 5, 1.5: 4}[rate_hz])
    rng = np.random.default_rng(int(rate_hz * 10))
    n = int(60 * rate_hz)
    for _ in range(20):
        assert _every_frame_finds_a_past(rng.uniform(slowest, fastest, n), rate_hz)
    for v in np.linspace(1.001 * slowest, 0.999 * fastest, 12):  # constant, near the ends
        assert _every_frame_finds_a_past(np.full(n, v), rate_hz), v
    assert not _every_frame_finds_a_past(rng.uniform(slowest, 1.1 * fastest, n), rate_hz)
    assert not _every_frame_finds_a_past(np.full(n, 0.99 * slowest), rate_hz)


def test_below_the_lowest_rate_no_speed_works() -> None:
    r = min_rate_hz(SETTINGS)
    assert r == pytest.approx(1.0)  # above it 3 young frames 0.3 m apart reach 0.8 m back
    lo, hi = speed_band_mps(SETTINGS, 1.01 * r)
    assert lo < hi
    lo, hi = speed_band_mps(SETTINGS, r)
    assert lo > hi
    assert speed_band_mps(MemorySettings(0.0, (0.0, 0.0), 0.0), 5.0) == (float("inf"), 0.0)
