"""The robot node's logic without ROS: frames in, decisions out, parameter sets to the servers.

`ContextSwitcher` takes camera frames (and scans, for VG models) as they arrive, runs the
`ContextPredictor` on the newest frame at most `rate_hz` times a second, and turns its decisions
into the target set of an `Applier`. It falls back to the default set when no frame (or, for a VG
model, no scan) arrived for `image_timeout_s`, and when the model fails on a frame; every
fallback is logged once, when it starts.

A memory model also needs the distance travelled: `on_odom` sums the odometry's positions
(x, y), and each frame takes the sum as it stood when the frame arrived. Odometry older than
`odom_timeout_s` at a frame's arrival (stopped, or never came) gives the predictor no
distance: it runs single-frame, as at the start (the current frame stands in for the past one),
and its memory empties; that is logged once when it starts and once when odometry comes back.
A step of more than `ODOM_JUMP_M` between two messages is not travel but a reset (a restarted
EKF, a set pose): the memory starts again from there. A single-frame model ignores odometry.

`Applier` brings each dynamic_reconfigure server (the planner's, the inflation layer's) to the
target set: one update per server holding only the values that differ from what the server
holds, at most every `min_interval_s`. A failed update forgets what that server holds, so the next
try (after the interval) sends its whole set. The values come only from the bundle's sets, so a
server holds either one of them or what it held before.

`vagn.runtime.ros1_node` wires both to rospy; the tests drive them directly.
"""

from __future__ import annotations

import math
import threading
import time
from typing import Any, Callable, Dict, List, NamedTuple, Optional, Tuple

import numpy as np

from vagn.runtime.parameter_sets import ParameterSet
from vagn.runtime.predictor import ContextPredictor, Decision

Log = Callable[[str, str], None]  #: (level "info" | "warn" | "error", message)
Decoder = Callable[[], Tuple[np.ndarray, str]]  #: → (H×W×C uint8 image, encoding)
Send = Callable[[str, Dict[str, Any]], Dict[str, Any]]  #: (server, changes) → server's config

#: a step longer than this between two odometry messages is a reset, not travel: fresh odometry
#: (≤ odom_timeout_s apart, 0.5 s) of a robot at ≤ 2 m/s moves at most 1 m between messages
ODOM_JUMP_M = 1.0


def _no_log(level: str, message: str) -> None:
    pass


class Status(NamedTuple):
    """What the node publishes after each decision."""

    active: Optional[str]  #: the active set: a context, or None for the default set
    predicted: str
    confidence: float
    unsure: bool
    changed: bool
    reason: str
    image_wall: Optional[float]  #: wall-clock arrival of the frame decided on (None: fallback)
    decided_wall: float
    used_past: bool = False  #: the frame was judged with a past frame (a memory model)
    #: "fresh": the memory is in use; "stopped": no fresh odometry, single-frame mode;
    #: "starting": none yet (the node's first odom_timeout_s); "unused": a single-frame model
    odometry: str = "unused"

    def to_dict(self) -> Dict[str, Any]:
        d = self._asdict()
        d["active"] = self.active if self.active is not None else "default"
        return d


class Applier:
    """Brings the servers to the target set (see the module doc)."""

    ECHO_S = 1.0

    def __init__(self, servers: Dict[str, str], send: Send, min_interval_s: float,
                 log: Log = _no_log, clock: Callable[[], float] = time.monotonic) -> None:
        self.servers = dict(servers)  #: role ("planner", "inflation") → server name
        self.send = send
        self.min_interval_s = float(min_interval_s)
        self.log = log
        self.clock = clock
        self.held: Dict[str, Optional[Dict[str, Any]]] = {r: None for r in servers}
        self.last_call: Dict[str, float] = {r: -1e18 for r in servers}
        self.target: Optional[ParameterSet] = None
        self.target_label = "default"
        self.calls: List[Tuple[str, Dict[str, Any]]] = []  #: (server, changes) sent, for logs
        self._lock = threading.Lock()
        self._failing: Dict[str, str] = {}
        self.wake = {r: threading.Event() for r in servers}  #: set when a server has work
        self._kept: Dict[str, Dict[str, Tuple[Any, Any]]] = {r: {} for r in servers}

    def seed(self, role: str, config: Dict[str, Any], published: bool = False) -> None:
        """What a server holds now (its current configuration), so only differences are sent.
        Called at connection, and with `published` on every update the server publishes: a
        move_base that restarted with its launch values, or a value changed by hand, is set
        back to the target. A publication within `ECHO_S` of an update of ours is its echo
        (possibly of an earlier one, arriving late) and is not taken."""
        if published and self.clock() - self.last_call[role] < self.ECHO_S:
            return
        with self._lock:
            held = dict(config)
            for k, (sent, kept) in self._kept.get(role, {}).items():
                if held.get(k) == kept:  # the server clamps what it was sent: do not insist
                    held[k] = sent
            changed = held != self.held[role]
            self.held[role] = held
        if changed:
            self.wake[role].set()

    def set_target(self, pset: ParameterSet, label: str) -> None:
        with self._lock:
            changed = pset != self.target
            self.target, self.target_label = pset, label
        if changed:
            for event in self.wake.values():
                event.set()

    def _wanted(self, role: str) -> Dict[str, Any]:
        assert self.target is not None
        return dict(self.target.planner if role == "planner" else self.target.inflation)

    def pending(self) -> Dict[str, Dict[str, Any]]:
        """Per server, the values it does not hold yet."""
        with self._lock:
            if self.target is None:
                return {}
            out = {}
            for role in self.servers:
                wanted = self._wanted(role)
                held = self.held[role]
                changes = wanted if held is None else {
                    k: v for k, v in wanted.items() if k not in held or held[k] != v}
                if changes:
                    out[role] = changes
            return out

    def in_sync(self) -> bool:
        return not self.pending()

    def step(self, force: bool = False) -> bool:
        """One pass over the servers; True when all hold the target. `force` ignores the
        interval (the last update on exit)."""
        for role in self.servers:
            self.step_server(role, force)
        return self.in_sync()

    def due_in(self, role: str) -> Optional[float]:
        """Seconds until the server may be updated (0: now), None when it holds the target."""
        if role not in self.pending():
            return None
        return max(0.0, self.last_call[role] + self.min_interval_s - self.clock())

    def step_server(self, role: str, force: bool = False) -> None:
        """Update one server if it lacks values of the target and its interval is over (each
        server may have its own thread: a slow one does not hold up the other)."""
        changes = self.pending().get(role)
        now = self.clock()
        if not changes or (not force and now - self.last_call[role] < self.min_interval_s):
            return
        self.last_call[role] = now
        name, label = self.servers[role], self.target_label
        try:
            result = self.send(name, dict(changes))
        except Exception as err:  # a server that is gone, slow or refuses: retried later
            with self._lock:
                self.held[role] = None
            text = f"{type(err).__name__}: {err}"
            if self._failing.get(role) != text:
                self.log("warn", f"could not set {label} on {name} ({text}); retrying every "
                                 f"{max(self.min_interval_s, 0.1):g} s with the whole set")
            self._failing[role] = text
            return
        self._failing.pop(role, None)
        self.calls.append((name, dict(changes)))
        held = ({k: result.get(k, v) for k, v in changes.items()} if isinstance(result, dict)
                else dict(changes))
        off = {k: (v, held[k]) for k, v in changes.items()
               if isinstance(v, float) and abs(float(held[k]) - v) > 1e-9 * max(1.0, abs(v))}
        if off:
            self.log("warn", f"{name} holds other values than sent: " + ", ".join(
                f"{k} {a:g} → {b:g}" for k, (a, b) in off.items()))
        with self._lock:
            self._kept[role].update(off)
            base = self.held[role] or {}
            base.update(changes)  # what was asked for: a clamped value is not sent again
            self.held[role] = base
        self.log("info", f"set {label} on {name}: " + ", ".join(
            f"{k}={_fmt(v)}" for k, v in changes.items()))


def _fmt(value: Any) -> str:
    return f"{value:.4g}" if isinstance(value, float) else str(value)


class _Odom(NamedTuple):
    travelled_m: float  #: summed from the positions since the start
    arrival: float  #: monotonic, of the latest message
    resets: int  #: jumps seen so far (`ODOM_JUMP_M`)


class _Frame(NamedTuple):
    decode: Decoder
    arrival: float  #: monotonic
    wall: float
    odom: Optional[_Odom]  #: the odometry as it stood at the frame's arrival


class ContextSwitcher:
    """Frames and scans in; decisions (and the applier's target) out. Thread-safe: the
    callbacks may run on other threads than `step`."""

    def __init__(self, predictor: ContextPredictor, sets: Dict[Optional[str], ParameterSet],
                 applier: Applier, rate_hz: float, image_timeout_s: float,
                 log: Log = _no_log, clock: Callable[[], float] = time.monotonic,
                 wall: Callable[[], float] = time.time, odom_timeout_s: float = 0.5) -> None:
        self.predictor = predictor
        self.sets = sets
        self.applier = applier
        self.period_s = 1.0 / float(rate_hz)
        self.image_timeout_s = float(image_timeout_s)
        self.odom_timeout_s = float(odom_timeout_s)
        self.log = log
        self.clock = clock
        self.wall = wall
        self._lock = threading.Lock()
        self._frame: Optional[_Frame] = None
        self._new_frame = False
        self._scan: Optional[Tuple[np.ndarray, float]] = None
        self._last_image = clock()  # the timeout counts from the start
        self._started = self._last_image
        self._odom: Optional[_Odom] = None
        self._odom_xy: Optional[Tuple[float, float]] = None
        self._odometry = "unused" if not predictor.has_memory else "starting"
        self._resets_seen = 0
        self._next_slot = -1e18
        self._fallback_reason: Optional[str] = None
        self._active: Optional[str] = None
        self.frame_ready = threading.Event()
        applier.set_target(sets[None], "default")

    @property
    def active(self) -> Optional[str]:
        return self._active

    # ------------------------------------------------------------------ callbacks
    def on_image(self, decode: Decoder) -> None:
        """A frame arrived; `decode` turns it into (image, encoding) when it is used."""
        now = self.clock()
        with self._lock:
            self._frame = _Frame(decode, now, self.wall(), self._odom)
            self._new_frame = True
            self._last_image = now
        self.frame_ready.set()

    def on_scan(self, ranges: Any) -> None:
        with self._lock:
            self._scan = (np.asarray(ranges, dtype=np.float32), self.clock())

    def on_odom(self, x: float, y: float) -> None:
        """An odometry position (its frame's x, y in metres): the distance travelled grows by
        the step from the previous one (a jump beyond `ODOM_JUMP_M` counts as a reset)."""
        x, y = float(x), float(y)
        if not (math.isfinite(x) and math.isfinite(y)):
            return  # a broken message: as if none came
        now = self.clock()
        with self._lock:
            travelled = self._odom.travelled_m if self._odom is not None else 0.0
            resets = self._odom.resets if self._odom is not None else 0
            if self._odom_xy is not None:
                step = math.hypot(x - self._odom_xy[0], y - self._odom_xy[1])
                if step > ODOM_JUMP_M:
                    resets += 1
                else:
                    travelled += step
            self._odom_xy = (x, y)
            self._odom = _Odom(travelled, now, resets)

    # ------------------------------------------------------------------ the loop's step
    def wait_s(self) -> float:
        """How long the loop may sleep before the next `step` could do something."""
        now = self.clock()
        with self._lock:
            slot = self._next_slot - now if self._new_frame else self.period_s
        return float(min(max(slot, 0.0), self.period_s))

    def step(self) -> Optional[Status]:
        """Check the timeouts; predict on the newest frame when its slot has come."""
        now = self.clock()
        with self._lock:
            silent = now - self._last_image
            frame = self._frame if self._new_frame and now >= self._next_slot else None
            if frame is not None:
                self._new_frame = False
                self._next_slot = now + self.period_s
            scan = self._scan
        if silent > self.image_timeout_s:
            return self._fallback(f"no image for {self.image_timeout_s:g} s")
        if frame is None:
            return None
        scan_ranges = None
        if self.predictor.needs_scan:
            if scan is None or now - scan[1] > self.image_timeout_s:
                return self._fallback(f"no scan for {self.image_timeout_s:g} s (VG model)")
            scan_ranges = scan[0]
        travelled = self._travelled(frame) if self.predictor.has_memory else None
        try:
            image, encoding = frame.decode()
            decision = self.predictor.update(image, encoding, frame.arrival, scan=scan_ranges,
                                             travelled_m=travelled)
        except Exception as err:  # a bad frame or a failing model: never the node's end
            return self._fallback(f"model failed: {type(err).__name__}: "
                                  f"{str(err).splitlines()[0] if str(err) else ''}"[:200])
        if self._fallback_reason is not None:
            self.log("info", f"predicting again ({decision.reason})")
            self._fallback_reason = None
        return self._decided(decision, frame.wall, self.predictor.has_memory
                             and self.predictor.used_past)

    def _travelled(self, frame: _Frame) -> Optional[float]:
        """The distance travelled to give the predictor with this frame, None for single-frame
        mode (the memory then empties); logs the changes of the odometry's state."""
        odom = frame.odom
        if odom is None or frame.arrival - odom.arrival > self.odom_timeout_s:
            if odom is None and frame.arrival - self._started <= self.odom_timeout_s:
                return None  # the start: the odometry's first message may still be on its way
            if self._odometry != "stopped":
                what = "odometry stopped" if odom is not None else "no odometry"
                self.log("warn", f"{what}: single-frame mode (none for "
                                 f"{self.odom_timeout_s:g} s; the memory needs it)")
            self._odometry = "stopped"
            return None
        if self._odometry == "stopped":
            self.log("info", "odometry back: the memory is used again")
        self._odometry = "fresh"
        if odom.resets != self._resets_seen:
            self._resets_seen = odom.resets
            self.log("warn", f"odometry jumped more than {ODOM_JUMP_M:g} m (restarted or reset "
                             "pose): the memory starts again")
            return None
        return odom.travelled_m

    def fail(self, reason: str) -> Optional[Status]:
        """Back to the default set for a reason found outside `step`."""
        return self._fallback(reason)

    def _fallback(self, reason: str) -> Optional[Status]:
        if self._fallback_reason == reason:
            return None  # already in this fallback: nothing new to say or send
        decision = self.predictor.fallback(reason)
        self._fallback_reason = reason
        self.log("warn", f"{reason}: the default set")
        return self._decided(decision, None)

    def _decided(self, decision: Decision, image_wall: Optional[float],
                 used_past: bool = False) -> Status:
        before = self._active
        self._active = decision.context
        if decision.context != before:
            self.log("info", f"context {before or 'default'} → {decision.context or 'default'} "
                             f"({decision.reason})")
        self.applier.set_target(self.sets[decision.context], decision.context or "default")
        return Status(decision.context, decision.predicted, decision.confidence,
                      decision.unsure, decision.context != before, decision.reason, image_wall,
                      self.wall(), used_past, self._odometry)
