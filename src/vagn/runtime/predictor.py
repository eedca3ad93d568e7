"""The runtime context predictor and its one switching policy.

Every caller that switches parameters by context — the ROS1 node on the robot and the
closed-loop evaluation in the simulator — goes through `ContextPredictor`, so both follow the
same policy (`ContextPolicy`):

* a prediction whose confidence (the top softmax probability) is below the threshold is
  *unsure*; while unsure, the current context's parameters are kept for at most `unsure_hold_s`,
  then the library's default set takes over;
* a new context becomes active only after it wins `hysteresis_frames` consecutive confident
  predictions (the first context too: until then the default set is active);
* `fallback()` (images stopped, the model failed) returns to the default set at once.

`Decision.context` is the active parameter set: a context name, or None for the default set.
"""

from __future__ import annotations

from typing import NamedTuple, Optional, Union

import numpy as np

from vagn.runtime.memory import FrameMemory
from vagn.runtime.model_file import ContextModel, softmax
from vagn.runtime.preprocess import image_to_input, scan_to_input


class Decision(NamedTuple):
    context: Optional[str]  #: the active set: a context name, or None for the default set
    predicted: str  #: this frame's most probable context
    confidence: float  #: its probability
    unsure: bool  #: confidence below the threshold
    changed: bool  #: the active set changed with this frame
    reason: str  #: why the active set is what it is (for logs)


class ContextPolicy:
    """Hysteresis and the unsure policy, on (predicted context, confidence, time) alone."""

    def __init__(self, hysteresis_frames: int, confidence_threshold: float,
                 unsure_hold_s: float) -> None:
        self.hysteresis_frames = int(hysteresis_frames)
        self.confidence_threshold = float(confidence_threshold)
        self.unsure_hold_s = float(unsure_hold_s)
        self.reset()

    def reset(self) -> None:
        self.active = None  # type: Optional[str]
        self._candidate = None  # type: Optional[str]
        self._wins = 0
        self._unsure_since = None  # type: Optional[float]

    def observe(self, predicted: str, confidence: float, stamp_s: float) -> Decision:
        before = self.active
        unsure = confidence < self.confidence_threshold
        if unsure:
            self._candidate, self._wins = None, 0
            if self._unsure_since is None:
                self._unsure_since = stamp_s
            if self.active is None:
                reason = "unsure: default set"
            elif stamp_s - self._unsure_since > self.unsure_hold_s:
                self.active = None
                reason = f"unsure for more than {self.unsure_hold_s:g} s: default set"
            else:
                reason = f"unsure: keeping {self.active}"
        else:
            self._unsure_since = None
            if predicted == self.active:
                self._candidate, self._wins = None, 0
                reason = "confirmed"
            else:
                if predicted == self._candidate:
                    self._wins += 1
                else:
                    self._candidate, self._wins = predicted, 1
                if self._wins >= self.hysteresis_frames:
                    self.active = predicted
                    self._candidate, self._wins = None, 0
                    reason = f"{predicted} won {self.hysteresis_frames} frames"
                else:
                    reason = f"{predicted} pending ({self._wins}/{self.hysteresis_frames})"
        return Decision(self.active, predicted, float(confidence), unsure,
                        self.active != before, reason)

    def fallback(self, reason: str) -> Decision:
        """Back to the default set now (no images, a failed model)."""
        before = self.active
        self.reset()
        return Decision(None, "", 0.0, True, before is not None, reason)


class ContextPredictor:
    """A model file plus the policy: raw camera frames (and scans, and the distance travelled)
    in, decisions out. A memory model keeps the embeddings of the frames it saw
    (`vagn.runtime.memory.FrameMemory`) and is given the one from `memory_m` back; without
    odometry (`travelled_m` None) it runs as at the start, on the current frame alone."""

    def __init__(self, model: Union[ContextModel, str], hysteresis_frames: int = 3,
                 confidence_threshold: float = 0.6, unsure_hold_s: float = 2.0) -> None:
        self.model = model if isinstance(model, ContextModel) else ContextModel(model)
        self.metadata = self.model.metadata
        self.policy = ContextPolicy(hysteresis_frames, confidence_threshold, unsure_hold_s)
        self.memory = FrameMemory(self.model.memory)
        self.used_past = False  #: whether the latest frame was judged with a past frame

    @property
    def needs_scan(self) -> bool:
        return self.metadata.modality == "vg"

    @property
    def has_memory(self) -> bool:
        return self.model.memory.enabled

    def reset(self) -> None:
        """A fresh start: the policy's state and the memory's."""
        self.policy.reset()
        self.memory.clear()

    def probabilities(self, image: np.ndarray, encoding: str,
                      scan: Optional[np.ndarray] = None, stamp_s: float = 0.0,
                      travelled_m: Optional[float] = None) -> np.ndarray:
        """Softmax over the contexts (in `metadata.contexts` order) for one raw frame; a memory
        model remembers the frame (when `travelled_m` is given)."""
        meta = self.metadata
        x = image_to_input(image, encoding, meta.input_size)[None]
        s = None
        if self.needs_scan:
            if scan is None:
                raise ValueError("a VG model needs the scan with every image")
            s = scan_to_input(scan, meta.scan_beams, meta.scan_clip_m, meta.scan_beams_in)[None]
        if not self.has_memory:
            return softmax(self.model.logits(x, s))[0]
        past = self.memory.past(travelled_m, stamp_s)
        self.used_past = past is not None
        logits, embedding = self.model.run(
            x, s, None if past is None else past[None],
            np.array([[1.0 if self.used_past else 0.0]], np.float32))
        assert embedding is not None
        self.memory.add(travelled_m, stamp_s, embedding[0])
        return softmax(logits)[0]

    def update(self, image: np.ndarray, encoding: str, stamp_s: float,
               scan: Optional[np.ndarray] = None,
               travelled_m: Optional[float] = None) -> Decision:
        """One frame: its prediction through the policy. `travelled_m`: the odometry's distance
        travelled (any origin; None when there is no fresh odometry)."""
        probs = self.probabilities(image, encoding, scan, stamp_s, travelled_m)
        best = int(np.argmax(probs))
        return self.policy.observe(self.metadata.contexts[best], float(probs[best]), stamp_s)

    def fallback(self, reason: str) -> Decision:
        return self.policy.fallback(reason)
