from __future__ import annotations

from vagn.runtime.predictor import ContextPolicy


def _run(policy: ContextPolicy, frames: list[tuple[str, float]], dt: float = 0.2) -> list:
    return [policy.observe(c, p, i * dt) for i, (c, p) in enumerate(frames)]


def test_a_context_becomes_active_after_m_consecutive_wins() -> None:
    policy = ContextPolicy(hysteresis_frames=3, confidence_threshold=0.6, unsure_hold_s=2.0)
    out = _run(policy, [("GO", 0.9), ("GO", 0.9), ("GO", 0.9), ("GH", 0.9), ("GH", 0.9),
                        ("GO", 0.9), ("GH", 0.9), ("GH", 0.9), ("GH", 0.9)])
    assert [d.context for d in out] == [None, None, "GO", "GO", "GO", "GO", "GO", "GO", "GH"]
    assert [d.changed for d in out] == [False, False, True] + [False] * 5 + [True]


def test_unsure_keeps_the_current_set_for_at_most_t_then_the_defaults() -> None:
    policy = ContextPolicy(hysteresis_frames=1, confidence_threshold=0.6, unsure_hold_s=1.0)
    out = _run(policy, [("CO", 0.95)] + [("CH", 0.4)] * 7, dt=0.25)
    active = [d.context for d in out]
    # unsure from t = 0.25 s: kept while t − 0.25 ≤ 1.0, i.e. up to t = 1.25 s
    assert active == ["CO", "CO", "CO", "CO", "CO", "CO", None, None]
    assert all(d.unsure for d in out[1:])
    assert out[6].changed and "default" in out[6].reason and not out[7].changed


def test_an_unsure_frame_breaks_a_pending_switch() -> None:
    policy = ContextPolicy(hysteresis_frames=2, confidence_threshold=0.6, unsure_hold_s=5.0)
    out = _run(policy, [("GO", 0.9), ("GO", 0.9), ("GN", 0.9), ("GN", 0.5), ("GN", 0.9),
                        ("GN", 0.9)])
    assert [d.context for d in out] == [None, "GO", "GO", "GO", "GO", "GN"]


def test_fallback_returns_to_the_defaults_at_once_and_starts_over() -> None:
    policy = ContextPolicy(hysteresis_frames=2, confidence_threshold=0.6, unsure_hold_s=5.0)
    _run(policy, [("GO", 0.9), ("GO", 0.9)])
    d = policy.fallback("no image for 1.0 s")
    assert d.context is None and d.changed
    assert policy.observe("GO", 0.9, 10.0).context is None  # M wins needed again
    assert policy.observe("GO", 0.9, 10.2).context == "GO"
