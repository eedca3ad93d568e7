"""The switching policy (`vagn.runtime.policy`) on small synthetic prediction streams."""

from __future__ import annotations

import pytest

from vagn.config import Config, ContextConfig
from vagn.runtime.policy import ContextPolicy, PolicySettings
from vagn.runtime.predictor import ContextPolicy as ReExported

#: the fixed M-frame hysteresis of bundles written before `fast_confidence` existed
FIXED = PolicySettings(hysteresis_frames=3, confidence_threshold=0.6, unsure_hold_s=2.0,
                       fast_confidence=None)
#: the shortening hysteresis: M = 3 at the threshold, one frame from 0.85 on
FAST = FIXED._replace(fast_confidence=0.85)


def _run(policy: ContextPolicy, frames: list[tuple[str, float]], dt: float = 0.2) -> list:
    return [policy.observe(c, p, i * dt) for i, (c, p) in enumerate(frames)]


def _frames_to_switch(settings: PolicySettings, confidence: float) -> int:
    """Observed: consecutive predictions of B at this confidence until B is active (from A)."""
    policy = ContextPolicy(settings)
    _run(policy, [("A", 1.0)] * 3)
    assert policy.active == "A"
    for n in range(1, 20):
        if policy.observe("B", confidence, 1.0 + 0.2 * n).context == "B":
            return n
    raise AssertionError("never switched")


def test_the_defaults_are_the_configs() -> None:
    assert PolicySettings() == PolicySettings.from_context(ContextConfig())
    assert PolicySettings.from_context(Config().context).fast_confidence == 0.85
    assert ReExported is ContextPolicy  # the one class, wherever it is imported from


def test_a_context_becomes_active_after_m_consecutive_wins_without_fast_confidence() -> None:
    policy = ContextPolicy(FIXED)
    out = _run(policy, [("GO", 0.9), ("GO", 0.9), ("GO", 0.9), ("GH", 0.9), ("GH", 0.9),
                        ("GO", 0.9), ("GH", 0.9), ("GH", 0.9), ("GH", 0.9)])
    assert [d.context for d in out] == [None, None, "GO", "GO", "GO", "GO", "GO", "GO", "GH"]
    assert [d.changed for d in out] == [False, False, True] + [False] * 5 + [True]
    # without fast_confidence every confidence needs the M frames
    assert {_frames_to_switch(FIXED, c) for c in (0.6, 0.75, 0.9, 1.0)} == {3}


def test_a_confident_prediction_switches_at_once_a_marginal_one_after_m() -> None:
    assert _frames_to_switch(FAST, 0.99) == 1
    assert _frames_to_switch(FAST, 0.85) == 1
    assert _frames_to_switch(FAST, 0.6) == 3  # at the threshold: the whole M
    # in between, linearly: a vote of 1/3 + 2/3 · (c − 0.6) / 0.25 per prediction
    assert _frames_to_switch(FAST, 0.70) == 2  # 0.6 a vote
    assert _frames_to_switch(FAST, 0.63) == 3  # 0.41 a vote: 2 make 0.82
    for c in (0.6, 0.63, 0.7, 0.8, 0.84, 0.85, 0.95):
        assert FAST.frames_to_switch(c) == _frames_to_switch(FAST, c), c
    longer = FAST._replace(hysteresis_frames=5)
    assert _frames_to_switch(longer, 0.6) == 5 and _frames_to_switch(longer, 0.9) == 1
    with pytest.raises(ValueError, match="unsure"):
        FAST.frames_to_switch(0.5)


def test_votes_add_up_over_frames_of_different_confidence() -> None:
    policy = ContextPolicy(FAST)
    _run(policy, [("A", 1.0)])
    assert policy.active == "A"
    # 0.6 (1/3) + 0.7 (0.6): 0.93, pending; + 0.6 (1/3): 1.27, switched
    out = [policy.observe("B", c, 1.0 + 0.2 * i) for i, c in enumerate((0.6, 0.7, 0.6))]
    assert [d.context for d in out] == ["A", "A", "B"]
    assert "pending" in out[1].reason and "after 3 frame" in out[2].reason


def test_alternating_marginal_noise_never_switches() -> None:
    """A stretch of A with marginal wrong predictions in between (every other frame, and
    pairs): the count starts over at each, so the set never leaves A."""
    for settings in (FIXED, FAST):
        policy = ContextPolicy(settings)
        frames = [("A", 0.95)] * 3
        for i in range(30):
            frames += [("B", 0.8), ("A", 0.9)] if i % 3 else [("B", 0.65), ("B", 0.65),
                                                                ("A", 0.9)]
        out = _run(policy, frames)
        assert {d.context for d in out[3:]} == {"A"}, settings
        assert sum(d.changed for d in out) == 1
        # two contexts alternating, both marginal: neither ever wins from the default set
        policy = ContextPolicy(settings)
        out = _run(policy, [("A" if i % 2 else "B", 0.8) for i in range(40)])
        assert {d.context for d in out} == {None}


def test_an_unsure_or_other_prediction_breaks_a_pending_switch() -> None:
    policy = ContextPolicy(FIXED._replace(hysteresis_frames=2, unsure_hold_s=5.0))
    out = _run(policy, [("GO", 0.9), ("GO", 0.9), ("GN", 0.9), ("GN", 0.5), ("GN", 0.9),
                        ("GN", 0.9)])
    assert [d.context for d in out] == [None, "GO", "GO", "GO", "GO", "GN"]
    policy = ContextPolicy(FAST)
    out = _run(policy, [("A", 0.9), ("B", 0.7), ("C", 0.7), ("B", 0.7), ("B", 0.7)])
    assert [d.context for d in out] == ["A", "A", "A", "A", "B"]


def test_unsure_keeps_the_current_set_for_at_most_t_then_the_defaults() -> None:
    for fast in (None, 0.85):
        policy = ContextPolicy(FIXED._replace(hysteresis_frames=1, unsure_hold_s=1.0,
                                              fast_confidence=fast))
        out = _run(policy, [("CO", 0.95)] + [("CH", 0.4)] * 7, dt=0.25)
        active = [d.context for d in out]
        # unsure from t = 0.25 s: kept while t − 0.25 ≤ 1.0, i.e. up to t = 1.25 s
        assert active == ["CO", "CO", "CO", "CO", "CO", "CO", None, None]
        assert all(d.unsure for d in out[1:])
        assert out[6].changed and "default" in out[6].reason and not out[7].changed
    policy = ContextPolicy(FAST._replace(unsure_hold_s=1.0))
    out = _run(policy, [("CO", 0.95)] + [("CO", 0.5)] * 4 + [("CO", 0.7)], dt=0.25)
    # a sure prediction of the kept context inside the hold keeps it; the hold starts over
    assert [d.context for d in out] == ["CO"] * 6 and out[-1].reason == "confirmed"


def test_fallback_returns_to_the_defaults_at_once_and_starts_over() -> None:
    for settings, after in ((FIXED._replace(hysteresis_frames=2), 2), (FAST, 1)):
        policy = ContextPolicy(settings)
        _run(policy, [("GO", 0.9), ("GO", 0.9)])
        d = policy.fallback("no image for 1.0 s")
        assert d.context is None and d.changed and policy.active is None
        out = [policy.observe("GO", 0.9, 10.0 + 0.2 * i) for i in range(after)]
        assert [o.context for o in out] == [None] * (after - 1) + ["GO"]  # the wins again


def test_out_of_range_settings_are_refused() -> None:
    for bad, message in (({"fast_confidence": 0.5}, "fast_confidence"),
                         ({"fast_confidence": 1.2}, "fast_confidence"),
                         ({"hysteresis_frames": 0}, "hysteresis_frames"),
                         ({"rate_hz": 0.0}, "rate_hz"),
                         ({"confidence_threshold": 1.0}, "confidence_threshold"),
                         ({"unsure_hold_s": -1.0}, "unsure_hold_s")):
        settings = FAST._replace(**bad)
        assert message in (settings.problem() or ""), bad
        with pytest.raises(ValueError, match=message):
            ContextPolicy(settings)
    assert FAST.problem() is None and FIXED.problem() is None


def test_runtime_yaml_without_fast_confidence_is_the_fixed_hysteresis() -> None:
    old = {"rate_hz": 5.0, "hysteresis_frames": 3, "confidence_threshold": 0.6,
           "unsure_hold_s": 2.0}  # a bundle's policy before fast_confidence existed
    assert PolicySettings.from_yaml(old) == FIXED
    assert PolicySettings.from_yaml(FAST.to_yaml()) == FAST
    assert PolicySettings.from_yaml({**old, "fast_confidence": None}) == FIXED
