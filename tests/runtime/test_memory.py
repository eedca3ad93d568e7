"""The predictor's memory of frames a distance of travel back (`vagn.runtime.memory`)."""

from __future__ import annotations

import numpy as np
import pytest

from vagn.runtime.memory import FrameMemory, MemorySettings, past_index, travelled_m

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
