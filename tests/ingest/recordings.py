"""Generated recordings shaped like real robots' bags, for the ingest tests and their figures.

`slow_odometry_events` is laid out like a Neato's ROS 2 bag: scans and odometry both at ~4.5 Hz
with jittered intervals, each odometry message stamped ~1 ms *after* its scan, so that the
latest odometry not newer than a scan is about one period (0.16–0.27 s) old. The robot's true
state is a smooth function of time (`slow_odometry_truth`) whose yaw crosses ±π, so that pose
interpolation must take the shortest angle.
"""

from __future__ import annotations

import math
from functools import partial
from typing import Any

import numpy as np
from rosbags.typesys.store import Typestore

from tests.conftest import MS, T0, Events
from vagn.sim import messages as m

NEATO_PERIOD_S = 1 / 4.5
ODOM_AFTER_SCAN_NS = 1 * MS


def slow_odometry_truth(t_ns: int) -> tuple[float, float, float, float, float, float]:
    """(x, y, yaw, vx, vy, vth) of the robot at `t_ns`: an arc whose heading passes ±π."""
    s = (t_ns - T0) / 1e9
    yaw = math.atan2(math.sin(2.9 + 0.3 * s), math.cos(2.9 + 0.3 * s))
    return (
        0.2 * s + 0.3 * math.sin(0.25 * s),
        0.5 * math.cos(0.2 * s),
        yaw,
        0.25 + 0.05 * math.sin(0.5 * s),
        0.0,
        0.3 + 0.1 * math.cos(0.4 * s),
    )


def slow_odometry_events(scans: int = 185, seed: int = 0) -> tuple[Events, list[int], list[int]]:
    """The events and the scan and odometry stamps (ns) of a Neato-like recording."""
    rng = np.random.default_rng(seed)
    periods = np.clip(rng.normal(NEATO_PERIOD_S, 0.015, scans), 0.16, 0.30)
    scan_ns = [T0 + 50 * MS + int(round(p * 1e9)) for p in np.cumsum(periods)]
    odom_ns = [t + ODOM_AFTER_SCAN_NS for t in scan_ns]
    ev = Events()
    ev.add("/tf_static", T0, _laser_mount)
    for k, t in enumerate(scan_ns):  # the driver publishes the scan a few ms after its stamp
        ev.add("/scan", t + 4 * MS, partial(_scan, stamp_ns=t, k=k))
    for t in odom_ns:
        ev.add("/odom", t + 2 * MS, partial(_odometry, stamp_ns=t))
    # teleop_twist_keyboard-like commands at 10 Hz, unstamped (record time)
    for t in range(T0, scan_ns[-1] + 100 * MS, 100 * MS):
        ev.add("/cmd_vel", t, partial(_command, s=(t - T0) / 1e9))
    return ev, scan_ns, odom_ns


def _laser_mount(ts: Typestore) -> Any:
    mount = m.transform_stamped(ts, T0, "base_link", "base_laser_link", (-0.1, 0.0, 0.1))
    return m.tf_message(ts, [mount])


def _scan(ts: Typestore, stamp_ns: int, k: int, beams: int = 360) -> Any:
    ranges = 2.0 + 0.5 * np.sin(np.linspace(0, 2 * np.pi, beams) + 0.1 * k)
    return m.laser_scan(ts, stamp_ns, "base_laser_link", ranges, 0.0, 2 * math.pi / beams, 0.2, 5.0)


def _odometry(ts: Typestore, stamp_ns: int) -> Any:
    v = slow_odometry_truth(stamp_ns)
    return m.odometry(ts, stamp_ns, "odom", "base_link", v[:3], v[3:])


def _command(ts: Typestore, s: float) -> Any:
    return m.twist(ts, 0.25 + 0.01 * s, 0.3)
