"""The one context switching policy, and its settings.

Every caller that switches parameters by context — the ROS1 node on the robot (through
`vagn.runtime.predictor.ContextPredictor`), `vagn predict` (`vagn.context.core.active_at_rate`),
the closed-loop evaluation (`vagn.eval.methods.PredictorChoice`) and the whole-demo drive's lag
(`vagn.tune.whole_demo.policy_lag_s`) — builds `ContextPolicy` from one `PolicySettings`, made
from the config's `context` section (`PolicySettings.from_context`) or from a bundle's
runtime.yaml `policy` (`PolicySettings.from_yaml`):

* a prediction whose confidence (the top softmax probability) is below `confidence_threshold`
  is *unsure*; while unsure, the current context's parameters are kept for at most
  `unsure_hold_s`, then the library's default set takes over;
* a new context becomes active once its consecutive confident predictions add up to one
  *switch*: each counts `vote(confidence)`, 1 / `hysteresis_frames` for a prediction at the
  threshold, rising linearly to a whole vote at `fast_confidence` and above. A marginal context
  thus needs `hysteresis_frames` (M) predictions, a clear one a single one. Measured on demos of
  unseen seeds, the models' predictions past a context change are marginal for a frame or two
  and then near 1.0, while the wrong predictions away from a change are marginal: the fixed
  M-frame wait, (M − 1) / rate_hz = 0.4 s at 5 Hz on every switch, cost the active set 10 % of
  its agreement with the ground truth, the marginal stretches keep their M frames. Without
  `fast_confidence` (None: a bundle written before it existed) every prediction counts 1 / M:
  the fixed M-frame hysteresis, as before. The first context too must win its votes (until then
  the default set is active); an unsure prediction or another context's breaks the count;
* `fallback()` (images stopped, the model failed) returns to the default set at once.

`Decision.context` is the active parameter set: a context name, or None for the default set.

Python 3.8 (the robot's): no numpy needed here, plain typing.
"""

from __future__ import annotations

import math
from typing import Any, Dict, Mapping, NamedTuple, Optional

#: votes are summed in floating point: 3 × (1/3) must reach 1
_VOTE_EPS = 1e-9


class PolicySettings(NamedTuple):
    """How the active set follows the predictions (`context.*` in the config, runtime.yaml's
    `policy` in a bundle). The defaults are the config's (`vagn.config.ContextConfig`)."""

    rate_hz: float = 5.0  #: predictions per second (the paper's 5 Hz)
    hysteresis_frames: int = 3  #: M: consecutive predictions a marginal new context needs
    confidence_threshold: float = 0.6  #: below it a prediction is unsure
    unsure_hold_s: float = 2.0  #: T: while unsure keep the current set this long, then defaults
    #: from this confidence on a prediction is a whole vote (a switch in one frame); None: every
    #: prediction is 1 / M, the fixed M-frame hysteresis of bundles written before it existed
    fast_confidence: Optional[float] = 0.85

    def problem(self) -> Optional[str]:
        """What is out of range (one line), or None."""
        if not (self.rate_hz > 0 and math.isfinite(self.rate_hz)):
            return "rate_hz must be a positive number"
        if self.hysteresis_frames < 1:
            return "hysteresis_frames must be ≥ 1"
        if not 0 <= self.confidence_threshold < 1:
            return "confidence_threshold must lie in [0, 1)"
        if not self.unsure_hold_s >= 0:
            return "unsure_hold_s must be ≥ 0"
        if self.fast_confidence is not None and not (
                self.confidence_threshold < self.fast_confidence <= 1):
            return "fast_confidence must lie in (confidence_threshold, 1] or be null"
        return None

    def vote(self, confidence: float) -> float:
        """What one confident prediction of a new context counts towards its switch (1: it
        switches now)."""
        m = self.hysteresis_frames
        if self.fast_confidence is None or m == 1:
            return 1.0 / m
        share = (confidence - self.confidence_threshold) / (
            self.fast_confidence - self.confidence_threshold)
        return 1.0 / m + (1.0 - 1.0 / m) * min(1.0, max(0.0, share))

    def frames_to_switch(self, confidence: float) -> int:
        """Consecutive predictions of a new context at this confidence before it is active."""
        if confidence < self.confidence_threshold:
            raise ValueError(f"confidence {confidence} is unsure: it never switches")
        return int(math.ceil(1.0 / self.vote(confidence) - _VOTE_EPS))

    def to_yaml(self) -> Dict[str, Any]:
        """runtime.yaml's `policy` section."""
        return {"rate_hz": float(self.rate_hz), "hysteresis_frames": int(self.hysteresis_frames),
                "confidence_threshold": float(self.confidence_threshold),
                "unsure_hold_s": float(self.unsure_hold_s),
                "fast_confidence": (None if self.fast_confidence is None
                                    else float(self.fast_confidence))}

    @classmethod
    def from_yaml(cls, policy: Mapping[str, Any]) -> PolicySettings:
        """From runtime.yaml's `policy`; a key a bundle written before it existed lacks takes
        the value that behaves as such a bundle did. Raises KeyError, TypeError, ValueError."""
        fast = policy.get("fast_confidence")
        return cls(rate_hz=float(policy["rate_hz"]),
                   hysteresis_frames=int(policy["hysteresis_frames"]),
                   confidence_threshold=float(policy["confidence_threshold"]),
                   unsure_hold_s=float(policy["unsure_hold_s"]),
                   fast_confidence=None if fast is None else float(fast))

    @classmethod
    def from_context(cls, context: Any) -> PolicySettings:
        """From the config's `context` section (`vagn.config.ContextConfig`)."""
        return cls(rate_hz=float(context.rate_hz),
                   hysteresis_frames=int(context.hysteresis_frames),
                   confidence_threshold=float(context.confidence_threshold),
                   unsure_hold_s=float(context.unsure_hold_s),
                   fast_confidence=(None if context.fast_confidence is None
                                    else float(context.fast_confidence)))


class Decision(NamedTuple):
    context: Optional[str]  #: the active set: a context name, or None for the default set
    predicted: str  #: this frame's most probable context
    confidence: float  #: its probability
    unsure: bool  #: confidence below the threshold
    changed: bool  #: the active set changed with this frame
    reason: str  #: why the active set is what it is (for logs)


class ContextPolicy:
    """The switching and unsure policy, on (predicted context, confidence, time) alone."""

    def __init__(self, settings: PolicySettings) -> None:
        problem = settings.problem()
        if problem is not None:
            raise ValueError(f"context policy: {problem}")
        self.settings = settings
        self.reset()

    def reset(self) -> None:
        self.active = None  # type: Optional[str]
        self._candidate = None  # type: Optional[str]
        self._votes = 0.0
        self._wins = 0
        self._unsure_since = None  # type: Optional[float]

    def observe(self, predicted: str, confidence: float, stamp_s: float) -> Decision:
        st = self.settings
        before = self.active
        unsure = confidence < st.confidence_threshold
        if unsure:
            self._candidate, self._votes, self._wins = None, 0.0, 0
            if self._unsure_since is None:
                self._unsure_since = stamp_s
            if self.active is None:
                reason = "unsure: default set"
            elif stamp_s - self._unsure_since > st.unsure_hold_s:
                self.active = None
                reason = f"unsure for more than {st.unsure_hold_s:g} s: default set"
            else:
                reason = f"unsure: keeping {self.active}"
        else:
            self._unsure_since = None
            if predicted == self.active:
                self._candidate, self._votes, self._wins = None, 0.0, 0
                reason = "confirmed"
            else:
                if predicted != self._candidate:
                    self._candidate, self._votes, self._wins = predicted, 0.0, 0
                self._votes += st.vote(confidence)
                self._wins += 1
                if self._votes >= 1.0 - _VOTE_EPS:
                    self.active = predicted
                    reason = f"{predicted} won after {self._wins} frame(s)"
                    self._candidate, self._votes, self._wins = None, 0.0, 0
                else:
                    reason = f"{predicted} pending ({self._votes:.2f} of 1 after {self._wins})"
        return Decision(self.active, predicted, float(confidence), unsure,
                        self.active != before, reason)

    def fallback(self, reason: str) -> Decision:
        """Back to the default set now (no images, a failed model)."""
        before = self.active
        self.reset()
        return Decision(None, "", 0.0, True, before is not None, reason)
