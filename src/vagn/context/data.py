"""Training data for the context predictor: a demo's frames, their segment labels, and a
validation split that respects time.

The validation set is one contiguous block inside every segment (a recurring context has
several segments, so it is validated in each of them), placed at a seeded position; the
`guard_steps` frames on either side of a block belong to neither set, so a validation frame has
no near-duplicate neighbour in training.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vagn.errors import VagnError
from vagn.ingest import Demo
from vagn.runtime.memory import MemorySettings, past_index, travelled_m
from vagn.runtime.preprocess import images_to_input, scan_to_input
from vagn.segment.segments import Segmentation


@dataclass(frozen=True)
class Frames:
    """Preprocessed network inputs of a demo with their labels."""

    images: np.ndarray  #: N×3×h×w float32 RGB in [0, 1]
    scans: np.ndarray  #: N×beams float32 in [0, 1]
    labels: np.ndarray  #: N int64 context index (−1 where unknown)
    contexts: tuple[str, ...]
    scan_beams_in: int
    #: N the distance travelled along the odometry's path (m, from 0) and the time (s): where
    #: a memory network's past frame is found (`vagn.runtime.memory`)
    travelled_m: np.ndarray
    time_s: np.ndarray


def load_frames(demo_dir: Path, input_hw: tuple[int, int], scan_beams: int, scan_clip_m: float,
                segments: Path | None = None, need_labels: bool = True) -> Frames:
    """The demo's images and scans through the runtime preprocessing, and its labels."""
    demo = Demo.load(demo_dir)
    raw = demo.require_images()
    seg_path = Path(segments) if segments is not None else Path(demo_dir) / "segments.yaml"
    if seg_path.is_file():
        seg = Segmentation.load(seg_path)
        labels = seg.labels(demo.stamp_ns, where=str(seg_path))
        contexts = seg.contexts
    elif need_labels:
        raise VagnError(f"{demo_dir}: no segments.yaml: run `vagn segment` first (the context "
                        "predictor learns the segments' contexts)")
    else:
        labels, contexts = np.full(demo.num_steps, -1, dtype=np.int64), ()
    images = images_to_input(np.asarray(raw), "rgb8", input_hw)
    scans = scan_to_input(np.asarray(demo.scan_ranges), scan_beams, scan_clip_m)
    return Frames(images, scans, labels, contexts, int(demo.scan_ranges.shape[1]),
                  travelled_m(np.asarray(demo.pose)[:, :2]), np.asarray(demo.time_s))


def split_by_time(labels: np.ndarray, val_fraction: float, guard_steps: int,
                  rng: np.random.Generator, contexts: tuple[str, ...]) -> tuple[np.ndarray,
                                                                                np.ndarray]:
    """Indices (train, validation): a contiguous validation block inside every segment."""
    n = len(labels)
    role = np.zeros(n, dtype=np.int8)  # 0 train, 1 validation, 2 guard
    bounds = np.flatnonzero(np.diff(labels)) + 1
    starts = np.concatenate([[0], bounds])
    ends = np.concatenate([bounds, [n]])
    for s, e in zip(starts, ends):
        length = e - s
        block = max(1, round(val_fraction * length))
        free = length - block - 2 * guard_steps
        if free < 1:
            continue  # too short to split; its frames train (the context is checked below)
        at = s + guard_steps + int(rng.integers(0, free + 1))
        lo, hi = max(s, at - guard_steps), min(e, at + block + guard_steps)
        role[lo:hi] = 2
        role[at:at + block] = 1
    train, val = np.flatnonzero(role == 0), np.flatnonzero(role == 1)
    for k, name in enumerate(contexts):
        if not (labels[train] == k).any() or not (labels[val] == k).any():
            raise VagnError(f"context '{name}' has too few steps "
                            f"({int((labels == k).sum())}) to hold out a validation block "
                            f"with {guard_steps} guard frames on each side")
    return train, val


def past_frames(frames: Frames, back_m: np.ndarray, settings: MemorySettings) -> np.ndarray:
    """For every frame, the frame `back_m[i]` of travel back (the runtime's choice,
    `vagn.runtime.memory.past_index`), or -1 where there is none (the start, a stop)."""
    return np.asarray([past_index(frames.travelled_m, frames.time_s, i, float(back_m[i]),
                                  settings) for i in range(len(frames.labels))], dtype=np.int64)
