"""The runtime policy replayed over a recording at the robot's rate (`active_at_rate`)."""

from __future__ import annotations

import numpy as np

from vagn.context.core import active_at_rate
from vagn.runtime.predictor import ContextPolicy


def test_the_policy_sees_one_frame_per_slot_and_holds_between() -> None:
    # 20 Hz frames, the policy at 5 Hz: it observes frames 0, 4, 8, ...; with M = 3 the first
    # context wins at its third observation (frame 8), and B, predicted from frame 20 on, at
    # frame 28: not at frame 22 as an every-frame policy would have it
    time_s = np.arange(40) * 0.05
    predicted = ["A"] * 20 + ["B"] * 20
    active = active_at_rate(ContextPolicy(3, 0.6, 2.0), time_s, predicted, np.full(40, 0.9), 5.0)
    assert active == ["default"] * 8 + ["A"] * 20 + ["B"] * 12
    every_frame = active_at_rate(ContextPolicy(3, 0.6, 2.0), time_s, predicted,
                                 np.full(40, 0.9), 20.0)
    assert every_frame.index("B") == 22


def test_unsure_frames_keep_the_set_for_the_hold_then_fall_back() -> None:
    time_s = np.arange(60) * 0.05
    confidence = np.where(np.arange(60) < 12, 0.9, 0.3)  # sure for 0.6 s, then unsure
    active = active_at_rate(ContextPolicy(3, 0.6, 1.0), time_s, ["A"] * 60, confidence, 5.0)
    # A from frame 8; unsure from the observation at 0.6 s (frame 12): kept while unsure for at
    # most 1 s, i.e. through the observation at 1.6 s (frame 32); the one at 1.8 s falls back
    assert active[8:36] == ["A"] * 28
    assert active[36:] == ["default"] * 24
