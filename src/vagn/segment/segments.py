"""`segments.yaml`: which visual context every step of a demonstration is in.

The file names the contexts (in class-index order: the context predictor's outputs) and lists
segments, each a context and a range: `start_s`/`end_s` in seconds (ROS time with `time: ros`,
or since the demo's first step with `time: relative`), or `start_step`/`end_step` (step
indices). A step belongs to the segment with start ≤ step < end (the last segment's end is
inclusive). Contexts may recur. Segments must be in order, without gaps or overlaps, cover
the whole demo and name only listed contexts; every listed context needs a step.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from vagn.atomic import write_text
from vagn.config import read_yaml
from vagn.errors import VagnError

FORMAT_VERSION = 1
TIME_BASES = ("ros", "relative")
_TOL_S = 1e-6
_SLACK = 1.0  #: how far (s, or steps) segments may reach past the demo's ends


@dataclass(frozen=True)
class Segment:
    context: str
    start: float  #: seconds (or a step index, when `unit` is "step")
    end: float


@dataclass(frozen=True)
class Segmentation:
    contexts: tuple[str, ...]
    segments: tuple[Segment, ...]
    unit: str  #: "ros" or "relative" (seconds) or "step"
    source: str = ""

    # ------------------------------------------------------------------ files
    @classmethod
    def load(cls, path: str | Path) -> Segmentation:
        path = Path(path)
        data = read_yaml(path, "segments file")
        return cls.from_dict(data, where=str(path))

    @classmethod
    def from_dict(cls, data: Any, where: str = "<segments>") -> Segmentation:
        def fail(msg: str) -> VagnError:
            return VagnError(f"{where}: {msg}")

        if not isinstance(data, dict):
            raise fail("the top level must be a mapping")
        known = {"format_version", "contexts", "segments", "time", "source"}
        unknown = sorted(set(data) - known)
        if unknown:
            raise fail(f"unknown key '{unknown[0]}' (known: {', '.join(sorted(known))})")
        for key in ("format_version", "contexts", "segments"):
            if key not in data:
                raise fail(f"missing key '{key}'")
        if data["format_version"] != FORMAT_VERSION:
            raise fail(f"format_version {data['format_version']!r} is not supported "
                       f"(this vagn reads {FORMAT_VERSION})")
        contexts = data["contexts"]
        if (not isinstance(contexts, list) or not contexts
                or not all(isinstance(c, str) and c for c in contexts)):
            raise fail("'contexts' must be a non-empty list of names")
        if len(set(contexts)) != len(contexts):
            raise fail("'contexts' lists a name twice")
        time_base = data.get("time", "ros")
        if time_base not in TIME_BASES:
            raise fail(f"'time' must be one of {', '.join(TIME_BASES)}, got {time_base!r}")
        items = data["segments"]
        if not isinstance(items, list) or not items:
            raise fail("'segments' must be a non-empty list")
        segments, units = [], set()
        for i, item in enumerate(items):
            key = f"segments[{i}]"
            if not isinstance(item, dict):
                raise fail(f"'{key}' must be a mapping")
            if set(item) == {"context", "start_s", "end_s"}:
                units.add(time_base)
                lo, hi = item["start_s"], item["end_s"]
            elif set(item) == {"context", "start_step", "end_step"}:
                units.add("step")
                lo, hi = item["start_step"], item["end_step"]
                if not all(isinstance(v, int) and not isinstance(v, bool) for v in (lo, hi)):
                    raise fail(f"'{key}': start_step and end_step must be integers")
            else:
                raise fail(f"'{key}' needs context and start_s/end_s (or start_step/end_step), "
                           f"got {sorted(item)}")
            if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)
                       for v in (lo, hi)):
                raise fail(f"'{key}': the range must be finite numbers")
            if item["context"] not in contexts:
                raise fail(f"'{key}': unknown context '{item['context']}' "
                           f"(listed: {', '.join(contexts)})")
            if hi <= lo:
                raise fail(f"'{key}': the range ends before it starts ({lo} → {hi})")
            segments.append(Segment(item["context"], float(lo), float(hi)))
        if len(units) != 1:
            raise fail("segments mix times and step indices: use one kind")
        for i, (a, b) in enumerate(itertools.pairwise(segments)):
            if b.start < a.end - _TOL_S:
                raise fail(f"segments[{i}] and segments[{i + 1}] overlap "
                           f"({a.end} > {b.start})")
            if b.start > a.end + _TOL_S:
                raise fail(f"a gap between segments[{i}] and segments[{i + 1}] "
                           f"({a.end} → {b.start})")
        return cls(tuple(contexts), tuple(segments), units.pop(), str(data.get("source", "")))

    def to_dict(self) -> dict[str, Any]:
        if self.unit == "step":
            items = [{"context": s.context, "start_step": int(s.start), "end_step": int(s.end)}
                     for s in self.segments]
        else:
            items = [{"context": s.context, "start_s": round(s.start, 6),
                      "end_s": round(s.end, 6)} for s in self.segments]
        out: dict[str, Any] = {"format_version": FORMAT_VERSION, "contexts": list(self.contexts)}
        if self.unit != "step":
            out["time"] = self.unit
        if self.source:
            out["source"] = self.source
        out["segments"] = items
        return out

    def write(self, path: Path) -> None:
        write_text(path, yaml.safe_dump(self.to_dict(), sort_keys=False))

    # ------------------------------------------------------------------ per step
    def labels(self, stamps_ns: np.ndarray, where: str = "segments") -> np.ndarray:
        """The context index of every step (stamps of the demo's steps); the segments must
        cover the demo from its first step to its last, and every context needs a step."""
        n = len(stamps_ns)
        if self.unit == "step":
            t = np.arange(n, dtype=np.float64)
            lo_ok, hi_ok = 0.0, n - 1.0
        else:
            t = stamps_ns.astype(np.float64) / 1e9
            if self.unit == "relative":
                t = t - t[0]
            lo_ok, hi_ok = float(t[0]), float(t[-1])
        first, last = self.segments[0], self.segments[-1]
        if first.start > lo_ok + _TOL_S or last.end < hi_ok - _TOL_S:
            raise VagnError(
                f"{where}: the segments cover {first.start:g} … {last.end:g} but the demo runs "
                f"{lo_ok:g} … {hi_ok:g} ({self._unit_name()}); every step needs a context"
            )
        if first.start < lo_ok - _SLACK or last.end > hi_ok + _SLACK:
            raise VagnError(
                f"{where}: the segments ({first.start:g} … {last.end:g}) reach outside the demo "
                f"({lo_ok:g} … {hi_ok:g}, {self._unit_name()}): is this the demo they were "
                "made for?"
            )
        out = np.full(n, -1, dtype=np.int64)
        for k, seg in enumerate(self.segments):
            inside = (t >= seg.start - _TOL_S) & (t < seg.end - _TOL_S)
            if k == len(self.segments) - 1:
                inside |= (t >= seg.start - _TOL_S) & (t <= seg.end + _TOL_S)
            out[inside & (out < 0)] = self.contexts.index(seg.context)
        empty = [c for i, c in enumerate(self.contexts) if not (out == i).any()]
        if empty:
            raise VagnError(f"{where}: context '{empty[0]}' has no step of the demo")
        return out

    def _unit_name(self) -> str:
        return {"ros": "ROS time, s", "relative": "s since the first step", "step": "steps"}[
            self.unit
        ]


def from_labels(
    contexts: tuple[str, ...], stamps_ns: np.ndarray, labels: np.ndarray, step_s: float,
    source: str,
) -> Segmentation:
    """Contiguous ROS-time segments from per-step labels (the last ends one step after)."""
    change = np.flatnonzero(np.diff(labels)) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [len(labels)]])
    segs = []
    for a, b in zip(starts, ends):
        end_ns = stamps_ns[b] if b < len(stamps_ns) else stamps_ns[-1] + round(step_s * 1e9)
        segs.append(Segment(contexts[int(labels[a])], float(stamps_ns[a]) / 1e9,
                            float(end_ns) / 1e9))
    return Segmentation(tuple(contexts), tuple(segs), "ros", source)
