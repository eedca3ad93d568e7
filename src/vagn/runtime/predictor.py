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

from vagn.runtime.model_file import ContextModel, softmax
from vagn.runtime.policy import ContextPolicy, Decision, PolicySettings
from vagn.runtime.preprocess import image_to_input, scan_to_input

__all__ = ["ContextPolicy", "ContextPredictor", "Decision", "PolicySettings"]


class ContextPredictor:
    """A model file plus the policy: raw camera frames (and scans) in, decisions out."""

    def __init__(self, model: Union[ContextModel, str],
                 policy: Optional[PolicySettings] = None) -> None:
        self.model = model if isinstance(model, ContextModel) else ContextModel(model)
        self.metadata = self.model.metadata
        # None: the config's defaults
        self.policy = ContextPolicy(PolicySettings() if policy is None else policy)

    @property
    def needs_scan(self) -> bool:
        return self.metadata.modality == "vg"

    def probabilities(self, image: np.ndarray, encoding: str,
                      scan: Optional[np.ndarray] = None) -> np.ndarray:
        """Softmax over the contexts (in `metadata.contexts` order) for one raw frame."""
        meta = self.metadata
        x = image_to_input(image, encoding, meta.input_size)[None]
        s = None
        if self.needs_scan:
            if scan is None:
                raise ValueError("a VG model needs the scan with every image")
            s = scan_to_input(scan, meta.scan_beams, meta.scan_clip_m, meta.scan_beams_in)[None]
        return softmax(self.model.logits(x, s))[0]

    def update(self, image: np.ndarray, encoding: str, stamp_s: float,
               scan: Optional[np.ndarray] = None) -> Decision:
        probs = self.probabilities(image, encoding, scan)
        best = int(np.argmax(probs))
        return self.policy.observe(self.metadata.contexts[best], float(probs[best]), stamp_s)

    def fallback(self, reason: str) -> Decision:
        return self.policy.fallback(reason)
