"""The runtime context predictor: a model file and the one switching policy.

The ROS1 node on the robot and the closed-loop evaluation in the simulator go through
`ContextPredictor`; it feeds each frame's most probable context and its confidence to
`vagn.runtime.policy.ContextPolicy` (re-exported here, with `Decision` and `PolicySettings`),
which `vagn predict` runs too. The policy's rules are in that module's docstring.

`Decision.context` is the active parameter set: a context name, or None for the default set.
"""

from __future__ import annotations

from typing import Optional, Union

import numpy as np

from vagn.runtime.memory import FrameMemory
from vagn.runtime.model_file import ContextModel, softmax
from vagn.runtime.policy import ContextPolicy, Decision, PolicySettings
from vagn.runtime.preprocess import image_to_input, scan_to_input

__all__ = ["ContextPolicy", "ContextPredictor", "Decision", "PolicySettings"]


class ContextPredictor:
    """A model file plus the policy: raw camera frames (and scans, and the distance travelled)
    in, decisions out. A memory model keeps the embeddings of the frames it saw
    (`vagn.runtime.memory.FrameMemory`) and is given the one from `memory_m` back; without
    odometry (`travelled_m` None) it runs as at the start, on the current frame alone."""

    def __init__(self, model: Union[ContextModel, str],
                 policy: Optional[PolicySettings] = None) -> None:
        self.model = model if isinstance(model, ContextModel) else ContextModel(model)
        self.metadata = self.model.metadata
        # None: the config's defaults
        self.policy = ContextPolicy(PolicySettings() if policy is None else policy)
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
