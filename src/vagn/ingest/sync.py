"""Time alignment of each stream to the steps.

Commands, images and the plan contribute, per step, their latest message not newer than the
step within the stream's staleness bound (`latest_not_newer`): what the planner had at that
moment. The odometry pose is instead taken *at* the step's time, as costmap_2d takes the
sensor's pose from tf at the scan's stamp: interpolated between the messages on both sides of
the step (`bracketing`, `interpolate_odometry`).

A stream's staleness bound is the configured one, raised to a multiple of the stream's own
median period where the stream is slower than that (`staleness_bound`): at one message per
period the latest message is up to a period old, and a bound shorter than the period would
throw most steps away.
"""

from __future__ import annotations

from dataclasses import dataclass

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


@dataclass(frozen=True)
class Bracket:
    """Per step, the two messages a value is interpolated between: `value = (1 − frac)·lo +
    frac·hi`. Where a message lies exactly at the step, or only one side counts (`held`: the
    value is held from that message), `lo == hi` and `frac == 0`; where nothing counts,
    `lo == hi == −1`."""

    lo: np.ndarray  #: int64 N, index into the sorted stream (−1: none)
    hi: np.ndarray  #: int64 N
    frac: np.ndarray  #: float64 N in [0, 1)
    held: np.ndarray  #: bool N

    @property
    def found(self) -> np.ndarray:
        return self.lo >= 0

    @property
    def interpolated(self) -> np.ndarray:
        return self.lo != self.hi


def bracketing(
    stream_ns_sorted: np.ndarray, steps_ns: np.ndarray, max_age_ns: int, hold_ns: int
) -> Bracket:
    """The messages to interpolate each step's value between, as tf2 interpolates a transform.

    The latest message at or before the step and the earliest one after it count when each lies
    within `max_age_ns` of the step. With both, the value is interpolated at the step's time;
    with only one, that message's value is held if it lies within `hold_ns` (tf holds a stream's
    end value within its extrapolation tolerance); with neither, the step has no value.
    Among messages with equal stamps the later-recorded one is taken, as by `latest_not_newer`.
    """
    stamps = np.asarray(stream_ns_sorted, dtype=np.int64)
    steps = np.asarray(steps_ns, dtype=np.int64)
    n = len(steps)
    none = np.full(n, -1, dtype=np.int64)
    if len(stamps) == 0:
        return Bracket(none, none.copy(), np.zeros(n), np.zeros(n, dtype=bool))
    before = np.searchsorted(stamps, steps, side="right") - 1  # latest ≤ step
    after = np.searchsorted(stamps, steps, side="right")  # earliest > step
    has_before = before >= 0
    has_after = after < len(stamps)
    t_before = stamps[np.clip(before, 0, None)]
    # the later-recorded of several messages sharing the first stamp after the step
    after_last = np.searchsorted(stamps, stamps[np.clip(after, 0, len(stamps) - 1)], "right") - 1
    after = np.where(has_after, after_last, -1)
    t_after = stamps[np.clip(after, 0, None)]
    age_before = steps - t_before
    lead_after = t_after - steps
    ok_before = has_before & (age_before <= max_age_ns)
    ok_after = has_after & (lead_after <= max_age_ns)
    at_step = has_before & (age_before == 0)
    both = ok_before & ok_after & ~at_step
    hold_before = ok_before & ~both & ~at_step & (age_before <= hold_ns)
    hold_after = ok_after & ~both & ~at_step & ~hold_before & (lead_after <= hold_ns)
    lo = np.where(both | at_step | hold_before, before, np.where(hold_after, after, -1))
    hi = np.where(both, after, lo)
    span = np.where(both, t_after - t_before, 1).astype(np.float64)
    frac = np.where(both, age_before / span, 0.0)
    return Bracket(lo.astype(np.int64), hi.astype(np.int64), frac, hold_before | hold_after)


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles in (−π, π]."""
    return np.asarray(-(np.remainder(-np.asarray(a) + np.pi, 2 * np.pi) - np.pi))


def interpolate_odometry(values: np.ndarray, bracket: Bracket) -> np.ndarray:
    """Odometry rows (x, y, yaw, vx, vy, vth) at the bracketed steps (rows where nothing was
    found are NaN): the pose interpolated, x and y linearly and yaw along the shorter way round;
    the velocity the nearer message's (the earlier one on a tie).

    The velocity is not interpolated: a robot's velocity follows its commands in steps, and
    interpolating blends the velocity reached *after* the step's command into the state the
    command was chosen from (on the simulator's bags, where the command changes at the scan,
    up to 0.03 m/s off its state at the step; the nearer message, the earlier on the ties
    there, matches it exactly). The nearer message is at most half a period from the step."""
    values = np.asarray(values, dtype=np.float64)
    out = np.full((len(bracket.lo), values.shape[1]), np.nan)
    ok = bracket.found
    lo, hi, f = bracket.lo[ok], bracket.hi[ok], bracket.frac[ok]
    a, b = values[lo], values[hi]
    row = a.copy()  # rows held or at a message: its own values, untouched
    between = lo != hi
    fb = f[between][:, None]
    row[between, :2] = a[between, :2] + fb * (b[between, :2] - a[between, :2])
    turn = wrap_angle(b[between, 2] - a[between, 2])
    row[between, 2] = wrap_angle(a[between, 2] + fb[:, 0] * turn)
    row[:, 3:] = values[np.where(f <= 0.5, lo, hi), 3:]
    out[ok] = row
    return out


@dataclass(frozen=True)
class StalenessBound:
    configured_s: float
    median_period_s: float | None  #: None: fewer than two distinct stamps
    effective_s: float

    @property
    def scaled(self) -> bool:
        return self.effective_s > self.configured_s


def staleness_bound(
    stream_ns_sorted: np.ndarray, configured_s: float, period_factor: float, cap_s: float
) -> StalenessBound:
    """`max(configured, min(cap, factor × median period))`: a stream slower than its bound gets
    a bound of its own period (with room for jitter), never more than `cap_s`; the configured
    bound always holds."""
    distinct = np.unique(np.asarray(stream_ns_sorted, dtype=np.int64))
    if len(distinct) < 2:
        return StalenessBound(configured_s, None, configured_s)
    period = float(np.median(np.diff(distinct))) / 1e9
    effective = max(configured_s, min(cap_s, period_factor * period))
    return StalenessBound(configured_s, period, effective)


def uniform_steps(start_ns: int, end_ns: int, rate_hz: float) -> np.ndarray:
    period = 1e9 / rate_hz
    count = int(np.floor((end_ns - start_ns) / period)) + 1
    return start_ns + np.round(np.arange(count) * period).astype(np.int64)
