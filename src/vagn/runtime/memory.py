"""What the context predictor remembers: the embeddings of frames it saw a short distance of
travel earlier.

The context is where the robot stands, but the forward camera sees 0.7–3 m ahead; at a
context's end the current frame alone cannot tell (the last frames of a cement stretch show the
grass ahead). A memory network (`memory_m > 0` in the model's metadata) also takes the
embedding of the frame from `memory_m` metres of travel back — distance along the odometry's
path, so that it means the same at every speed.

`FrameMemory` is the runtime's ring of (distance travelled, time, embedding). `past()` gives the
embedding of the entry nearest to `memory_m` back, provided its distance back lies in the
model's `memory_range_m` (the range it was trained on) and it is at most `max_age_s` old; an
older entry means the robot stopped, turned on the spot or backed up, and what it saw then says
little about where it is now. With no such entry the predictor runs as at the start: the current
frame stands in for the past one (the network was trained that way too). Odometry that stops, or
jumps back (a restarted EKF), empties the ring.

`past_index` is the same choice (`nearest_usable`) over a recorded demo, for training. This
module is runtime code: Python 3.8 and numpy only.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Deque, NamedTuple, Optional, Sequence, Tuple, Union

import numpy as np


class MemorySettings(NamedTuple):
    memory_m: float  #: 0: a single-frame model
    range_m: Tuple[float, float]
    max_age_s: float

    @property
    def enabled(self) -> bool:
        return self.memory_m > 0


def speed_band_mps(settings: MemorySettings, rate_hz: float) -> Tuple[float, float]:
    """(slowest, fastest) speed at which every frame finds a usable past frame, with frames
    remembered 1/rate_hz apart (the predictions), whatever the speed does inside the band.
    Frames lie v/rate_hz apart at speed v, so the range [low, high] holds one at every frame
    while v ≤ (high − low)·rate_hz; only the K = ⌈max_age_s·rate_hz⌉ − 1 latest are surely
    young enough (predictions come 1/rate_hz apart or a little more), and they reach `low`
    back while v ≥ low·rate_hz / K. Empty (slowest > fastest) where no speed works; (inf, 0)
    for a single-frame model."""
    lo, hi = settings.range_m
    if not settings.enabled or rate_hz <= 0:
        return float("inf"), 0.0
    young = math.ceil(settings.max_age_s * rate_hz - 1e-9) - 1
    slowest = lo * rate_hz / young if young > 0 else float("inf")
    return slowest, (hi - lo) * rate_hz


def min_rate_hz(settings: MemorySettings) -> float:
    """The prediction rate above which `speed_band_mps` is not empty: K young frames must
    span `low` in steps of at most high − low, K ≥ ⌈low / (high − low)⌉."""
    lo, hi = settings.range_m
    if not settings.enabled or hi <= lo:
        return float("inf")
    return math.ceil(lo / (hi - lo) - 1e-9) / settings.max_age_s


def travelled_m(xy: np.ndarray) -> np.ndarray:
    """The distance travelled along a path of N×2 positions (the odometry's), from 0."""
    xy = np.asarray(xy, dtype=np.float64)
    if len(xy) == 0:
        return np.zeros(0)
    step = np.hypot(np.diff(xy[:, 0]), np.diff(xy[:, 1]))
    return np.concatenate([[0.0], np.cumsum(step)])


def nearest_usable(back_m: np.ndarray, age_s: np.ndarray, settings: MemorySettings) -> int:
    """The one rule: of entries `back_m` of travel and `age_s` seconds back (oldest first), the
    position of the one nearest to `memory_m` back whose distance back lies in the trained range
    and whose age is at most `max_age_s` (of two as near, the newer); -1 when there is none."""
    lo, hi = settings.range_m
    ok = (back_m >= lo - 1e-9) & (back_m <= hi + 1e-9) & (age_s >= 0.0) & (
        age_s <= settings.max_age_s)
    if not ok.any():
        return -1
    err = np.where(ok, np.abs(back_m - settings.memory_m), np.inf)
    return len(err) - 1 - int(np.argmin(err[::-1]))


class FrameMemory:
    """The runtime's ring of (travelled, time, embedding); see the module docstring."""

    def __init__(self, settings: MemorySettings) -> None:
        self.settings = settings
        self._entries: Deque[Tuple[float, float, np.ndarray]] = deque()

    def __len__(self) -> int:
        return len(self._entries)

    def clear(self) -> None:
        self._entries.clear()

    def past(self, travelled: Optional[float], stamp_s: float) -> Optional[np.ndarray]:
        """The embedding to use as the past frame's at (travelled, stamp_s), or None (use the
        current frame). None for `travelled` (no odometry) empties the ring."""
        if travelled is None:
            self.clear()
            return None
        if self._entries and travelled < self._entries[-1][0] - 1e-6:
            self.clear()  # the odometry went back to an earlier distance: it restarted
            return None
        if not self._entries:
            return None
        d = np.array([e[0] for e in self._entries])
        t = np.array([e[1] for e in self._entries])
        k = nearest_usable(travelled - d, stamp_s - t, self.settings)
        return None if k < 0 else self._entries[k][2]

    def add(self, travelled: Optional[float], stamp_s: float, embedding: np.ndarray) -> None:
        """Remember a frame's embedding; entries no longer usable are dropped."""
        if travelled is None:
            return
        self._entries.append((float(travelled), float(stamp_s),
                              np.array(embedding, dtype=np.float32)))
        hi = self.settings.range_m[1]
        while self._entries and (travelled - self._entries[0][0] > hi + 1e-6
                                 or stamp_s - self._entries[0][1] > self.settings.max_age_s):
            self._entries.popleft()


def past_index(travelled: Union[Sequence[float], np.ndarray],
               stamp_s: Union[Sequence[float], np.ndarray], i: int, back_m: float,
               settings: MemorySettings) -> int:
    """The recorded frame to use as frame i's past one, `back_m` of travel back, by the
    runtime's rule (`nearest_usable`, with `back_m` in place of `memory_m`) over all frames
    before i; -1 when there is none (use frame i itself)."""
    if i <= 0:
        return -1
    d = np.asarray(travelled, dtype=np.float64)
    t = np.asarray(stamp_s, dtype=np.float64)
    return nearest_usable(d[i] - d[:i], t[i] - t[:i], settings._replace(memory_m=back_m))
