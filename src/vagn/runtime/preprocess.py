"""The one preprocessing of camera images and laser scans, shared by training and the robot.

Training (`vagn.context`) and the runtime predictor call these same functions, so a frame the
robot sees reaches the network exactly as the training frames did. Normalisation (mean and
standard deviation per channel) lives inside the exported network, not here: what leaves this
module is RGB in [0, 1], channels first, at the model's input size.
"""

from __future__ import annotations

from typing import Optional, Sequence

import cv2
import numpy as np

from vagn.errors import VagnError

#: sensor_msgs/Image encodings with colour, and how to get RGB from them
_TO_RGB = {
    "rgb8": None,
    "bgr8": cv2.COLOR_BGR2RGB,
    "rgba8": cv2.COLOR_RGBA2RGB,
    "bgra8": cv2.COLOR_BGRA2RGB,
}
#: how far an image's aspect ratio may be from the model's before it is refused, not resized
ASPECT_TOLERANCE = 0.05


def image_to_input(image: np.ndarray, encoding: str, input_hw: Sequence[int]) -> np.ndarray:
    """One camera image (H×W×C uint8 as the message holds it) → float32 3×h×w RGB in [0, 1].

    The image is resized (cv2's area interpolation) to the model's input size `input_hw`;
    an image whose aspect ratio differs from the model's, or an encoding without colour, is an
    error rather than a silently distorted input."""
    return images_to_input(np.asarray(image)[None], encoding, input_hw)[0]


def images_to_input(images: np.ndarray, encoding: str, input_hw: Sequence[int]) -> np.ndarray:
    """A batch N×H×W×C uint8 → float32 N×3×h×w RGB in [0, 1] (see `image_to_input`)."""
    if encoding not in _TO_RGB:
        raise VagnError(f"image encoding '{encoding}' is not supported: the model needs colour "
                        f"({', '.join(_TO_RGB)})")
    channels = 4 if encoding.endswith("a8") else 3
    images = np.asarray(images)
    if images.ndim != 4 or images.shape[-1] != channels or images.dtype != np.uint8:
        raise VagnError(f"a {encoding} image must be H×W×{channels} uint8, got shape "
                        f"{images.shape[1:]} {images.dtype}")
    h, w = int(input_hw[0]), int(input_hw[1])
    src_h, src_w = images.shape[1], images.shape[2]
    if abs((src_w / src_h) / (w / h) - 1.0) > ASPECT_TOLERANCE:
        raise VagnError(f"image of {src_h}×{src_w} pixels does not have the model's aspect "
                        f"ratio ({h}×{w}): crop it, or train on images of this camera")
    out = np.empty((len(images), 3, h, w), dtype=np.float32)
    code = _TO_RGB[encoding]
    for i, image in enumerate(images):
        if code is not None:
            image = cv2.cvtColor(image, code)
        if (src_h, src_w) != (h, w):
            image = cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA)
        out[i] = np.transpose(image, (2, 0, 1)) * np.float32(1.0 / 255.0)
    return out


def scan_to_input(ranges: np.ndarray, beams: int, clip_m: float,
                  expected_beams: Optional[int] = None) -> np.ndarray:
    """Laser ranges (B or N×B, metres) → float32 (N×)`beams` in [0, 1].

    Each output beam is the nearest return of its share of the input beams (obstacles must not
    be averaged away); no return (+inf, NaN, or beyond `clip_m`) reads as `clip_m`.
    `expected_beams` (the training scan's width) turns a scan from another laser into an
    error."""
    ranges = np.asarray(ranges, dtype=np.float32)
    single = ranges.ndim == 1
    batch = ranges[None] if single else ranges
    if batch.ndim != 2:
        raise VagnError(f"a scan must be a vector of ranges, got shape {ranges.shape}")
    width = batch.shape[1]
    if expected_beams is not None and width != expected_beams:
        raise VagnError(f"the scan has {width} beams but the model was trained on "
                        f"{expected_beams}")
    if width < beams:
        raise VagnError(f"the scan has {width} beams, fewer than the model's {beams}")
    clean = np.where(np.isfinite(batch), batch, np.float32(clip_m))
    clean = np.clip(clean, 0.0, clip_m)
    starts = _pool_starts(width, beams)
    pooled = np.minimum.reduceat(clean, starts, axis=1) / np.float32(clip_m)
    pooled = pooled.astype(np.float32)
    return pooled[0] if single else pooled


def _pool_starts(width: int, beams: int) -> np.ndarray:
    return np.floor(np.arange(beams) * (width / beams)).astype(np.int64)
