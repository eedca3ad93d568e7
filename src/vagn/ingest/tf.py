"""A small tf buffer: static and timed transforms from `/tf_static` and `/tf`, looked up by time.

Like tf2, timed transforms are interpolated (translation linearly, rotation by slerp) between the
two neighbouring samples; a lookup may extrapolate past the ends of a stream by at most
`tolerance_s` (holding the end value), else it fails with a clear message.
"""

from __future__ import annotations

from collections import defaultdict, deque

import numpy as np

from vagn.errors import VagnError


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    x, y, z, w = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def homogeneous(t: np.ndarray, q: np.ndarray) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = quat_to_matrix(q)
    m[:3, 3] = t
    return m


def _slerp(q0: np.ndarray, q1: np.ndarray, a: float) -> np.ndarray:
    q0 = q0 / np.linalg.norm(q0)
    q1 = q1 / np.linalg.norm(q1)
    dot = float(np.dot(q0, q1))
    if dot < 0.0:
        q1, dot = -q1, -dot
    if dot > 0.9995:
        q = q0 + a * (q1 - q0)
        return q / np.linalg.norm(q)
    theta = np.arccos(dot)
    return (np.sin((1 - a) * theta) * q0 + np.sin(a * theta) * q1) / np.sin(theta)


class _Edge:
    def __init__(self) -> None:
        self.stamps: list[int] = []
        self.translations: list[np.ndarray] = []
        self.rotations: list[np.ndarray] = []
        self._sorted: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def add(self, stamp_ns: int, t: np.ndarray, q: np.ndarray) -> None:
        self.stamps.append(stamp_ns)
        self.translations.append(t)
        self.rotations.append(q)
        self._sorted = None

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self._sorted is None:
            order = np.argsort(np.asarray(self.stamps), kind="stable")
            self._sorted = (
                np.asarray(self.stamps, dtype=np.int64)[order],
                np.asarray(self.translations)[order],
                np.asarray(self.rotations)[order],
            )
        return self._sorted


class TfBuffer:
    """Transforms between frames; `lookup(target, source, t)` maps source-frame points to target."""

    def __init__(self, tolerance_s: float = 0.5) -> None:
        self.tolerance_ns = int(tolerance_s * 1e9)
        self._static: dict[tuple[str, str], np.ndarray] = {}
        self._timed: dict[tuple[str, str], _Edge] = defaultdict(_Edge)
        self._children: dict[str, set[str]] = defaultdict(set)

    def add(
        self, parent: str, child: str, stamp_ns: int, t: np.ndarray, q: np.ndarray, static: bool
    ) -> None:
        if not parent or not child or parent == child:
            return
        self._children[parent].add(child)
        self._children[child].add(parent)
        if static:
            self._static[(parent, child)] = homogeneous(t, q)
        else:
            self._timed[(parent, child)].add(stamp_ns, t, q)

    def has_frame(self, frame: str) -> bool:
        return frame in self._children

    def _chain(self, target: str, source: str) -> list[tuple[str, str]] | None:
        """Frames from source to target (breadth-first over the undirected tree)."""
        if target == source:
            return []
        prev: dict[str, str] = {source: ""}
        queue = deque([source])
        while queue:
            frame = queue.popleft()
            for nxt in self._children.get(frame, ()):
                if nxt not in prev:
                    prev[nxt] = frame
                    if nxt == target:
                        hops = []
                        node = target
                        while node != source:
                            hops.append((prev[node], node))
                            node = prev[node]
                        return hops[::-1]
                    queue.append(nxt)
        return None

    def _edge(self, parent: str, child: str, stamp_ns: int) -> np.ndarray:
        """child → parent transform at `stamp_ns`."""
        if (parent, child) in self._static:
            return self._static[(parent, child)]
        stamps, ts, qs = self._timed[(parent, child)].arrays()
        i = int(np.searchsorted(stamps, stamp_ns))
        if i < len(stamps) and stamps[i] == stamp_ns:
            return homogeneous(ts[i], qs[i])
        if i == 0 or i == len(stamps):
            end = 0 if i == 0 else len(stamps) - 1
            if abs(int(stamps[end]) - stamp_ns) > self.tolerance_ns:
                raise VagnError(
                    f"no transform {parent}→{child} at t={stamp_ns / 1e9:.3f} s "
                    f"(the bag has it for {stamps[0] / 1e9:.3f}–{stamps[-1] / 1e9:.3f} s)"
                )
            return homogeneous(ts[end], qs[end])
        a = (stamp_ns - int(stamps[i - 1])) / float(int(stamps[i]) - int(stamps[i - 1]))
        return homogeneous(ts[i - 1] + a * (ts[i] - ts[i - 1]), _slerp(qs[i - 1], qs[i], a))

    def lookup(self, target: str, source: str, stamp_ns: int) -> np.ndarray:
        """4×4 matrix taking points in `source` to `target` at `stamp_ns`."""
        chain = self._chain(target.lstrip("/"), source.lstrip("/"))
        if chain is None:
            raise VagnError(f"no transform between frames '{source}' and '{target}' in the bag")
        m = np.eye(4)
        # chain goes source → … → target; each hop (a, b) is one edge in either direction
        for a, b in chain:
            if (b, a) in self._static or (b, a) in self._timed:
                m = self._edge(b, a, stamp_ns) @ m  # a is the child of b
            else:
                m = np.linalg.inv(self._edge(a, b, stamp_ns)) @ m  # b is the child of a
        return m

    def can_transform(self, target: str, source: str) -> bool:
        return self._chain(target.lstrip("/"), source.lstrip("/")) is not None
