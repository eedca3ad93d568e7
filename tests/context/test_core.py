"""The runtime policy replayed over a recording at the robot's rate (`active_at_rate`)."""

from __future__ import annotations

import numpy as np

from vagn.context.core import active_at_rate
from vagn.runtime.policy import ContextPolicy, PolicySettings

FIXED = PolicySettings(hysteresis_frames=3, confidence_threshold=0.6, unsure_hold_s=2.0,
                       fast_confidence=None)


def test_the_policy_sees_one_frame_per_slot_and_holds_between() -> None:
    # 20 Hz frames, the policy at 5 Hz: it observes frames 0, 4, 8, ...; with M = 3 the first
    # context wins at its third observation (frame 8), and B, predicted from frame 20 on, at
    # frame 28: not at frame 22 as an every-frame policy would have it
    time_s = np.arange(40) * 0.05
    predicted = ["A"] * 20 + ["B"] * 20
    active = active_at_rate(ContextPolicy(FIXED), time_s, predicted, np.full(40, 0.9), 5.0)
    assert active == ["default"] * 8 + ["A"] * 20 + ["B"] * 12
    every_frame = active_at_rate(ContextPolicy(FIXED), time_s, predicted,
                                 np.full(40, 0.9), 20.0)
    assert every_frame.index("B") == 22


def test_unsure_frames_keep_the_set_for_the_hold_then_fall_back() -> None:
    time_s = np.arange(60) * 0.05
    confidence = np.where(np.arange(60) < 12, 0.9, 0.3)  # sure for 0.6 s, then unsure
    active = active_at_rate(ContextPolicy(FIXED._replace(unsure_hold_s=1.0)), time_s, ["A"] * 60,
                            confidence, 5.0)
    # A from frame 8; unsure from the observation at 0.6 s (frame 12): kept while unsure for at
    # most 1 s, i.e. through the observation at 1.6 s (frame 32); the one at 1.8 s falls back
    assert active[8:36] == ["A"] * 28
    assert active[36:] == ["default"] * 24


def test_a_confident_context_wins_on_its_first_slot_a_marginal_one_on_its_third() -> None:
    # 20 Hz frames, 5 Hz slots at frames 0, 4, 8, ...; fast_confidence 0.85: A at 0.95 is
    # active from frame 0, B at 0.95 from frame 20 (the slot after its first frame, 18); C at
    # the threshold needs three slots from frame 28: frames 28, 32, 36 → active from 36
    time_s = np.arange(48) * 0.05
    predicted = ["A"] * 18 + ["B"] * 10 + ["C"] * 20
    confidence = np.asarray([0.95] * 28 + [0.6] * 20)
    fast = FIXED._replace(fast_confidence=0.85)
    active = active_at_rate(ContextPolicy(fast), time_s, predicted, confidence, 5.0)
    assert active == ["A"] * 20 + ["B"] * 16 + ["C"] * 12
    before = active_at_rate(ContextPolicy(FIXED), time_s, predicted, confidence, 5.0)
    # with the fixed M = 3: A from its third slot (frame 8); B, seen on two slots only, never
    assert before == ["default"] * 8 + ["A"] * 28 + ["C"] * 12
