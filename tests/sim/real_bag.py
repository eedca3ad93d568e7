"""A small recording shaped like a real robot's bag, for the tests of issue 21's "real bag".

A user's teleoperated bag has no camera (or none vagn is told about), no global plan and no
localiser: only the laser (`/scan`, sensor_msgs/LaserScan), the wheel odometry (`/odom`,
nav_msgs/Odometry, drifting as a real one does: `vagn.sim.odometry.DriftingOdometry`), tf
(odom→base_link on `/tf`, the laser's mount base_link→laser on `/tf_static`; no map→odom) and the
joystick's command (`/cmd_vel`, geometry_msgs/Twist). `record_real_bag` writes such a bag: the
simulator's demonstrator drives a 3 m wide corridor with three bins, and one person walks across
it, through a door in each wall, ahead of the robot. The person is a moving circle cast into the
scans here only (`vagn.sim.lidar.cast_rays`): the simulator's world knows nothing of them, so
the demonstrator drives as if the corridor were empty, and the timing keeps them apart.

What the recorder knows and the bag does not comes back with it (`RealBag`): the true poses and
the odometry's at every scan, the person's track, and the transform that takes a point of the
course (the map frame) to where a mapper working from the drifting odometry puts it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vagn.config import Config
from vagn.sim import messages as m
from vagn.sim.bagwrite import BagWriter
from vagn.sim.course import Course
from vagn.sim.lidar import cast_rays
from vagn.sim.odometry import DriftingOdometry, Pose, compose, invert, run_streams
from vagn.sim.simulate import demonstrate
from vagn.sim.world import Observation, Simulator, StepResult

LENGTH_M = 12.0  #: the corridor (3 m wide)
DOOR_X_M = (5.0, 6.0)  #: a door in each long wall, facing each other
PERSON_RADIUS_M = 0.2  #: a person's legs and hips at the laser's height
#: the person walks from outside one door to outside the other, straight across, at 1.14 m/s
#: (an ordinary walking pace), while the robot is still 2–3 m short of the doors
PERSON_FROM_XY_M = (5.5, -0.5)
PERSON_TO_XY_M = (5.5, 3.5)
PERSON_WALK_S = (1.0, 4.5)
BASE_FRAME, ODOM_FRAME = "base_link", "odom"
TOPICS = {"scan": "/scan", "odom": "/odom", "cmd": "/cmd_vel"}


def corridor_dict() -> dict[str, Any]:
    """The corridor: grass, then cement; a hostile bin before the doors, a nonhostile and a
    hostile one after them, each a little off the centre line."""
    length, (d0, d1) = LENGTH_M, DOOR_X_M
    half = length / 2
    return {
        "format_version": 1,
        "name": "real_bag_corridor",
        "bounds": [0.0, -1.0, length, 4.0],  # the doors open onto 1 m outside each wall
        "walls": [[[d0, 0.0], [0.0, 0.0], [0.0, 3.0], [d0, 3.0]],
                  [[d1, 3.0], [length, 3.0], [length, 0.0], [d1, 0.0]]],
        "terrain": {"default": "grass", "regions": [
            {"terrain": "cement",
             "polygon": [[half, -1.0], [length, -1.0], [length, 4.0], [half, 4.0]]}]},
        "obstacles": [
            {"x": 3.0, "y": 1.7, "radius_m": 0.2, "class": "hostile"},
            {"x": 8.0, "y": 1.3, "radius_m": 0.2, "class": "nonhostile"},
            {"x": 10.0, "y": 1.75, "radius_m": 0.2, "class": "hostile"},
        ],
        "contexts": {"names": ["GO", "CO"], "open": {"grass": "GO", "cement": "CO"}},
        "start": [0.8, 1.5, 0.0],
        "goal": [length - 0.8, 1.5],
    }


def person_xy(t_s: float) -> tuple[float, float] | None:
    """Where the person is `t_s` after the start (None: not in the scene)."""
    t0, t1 = PERSON_WALK_S
    if not t0 <= t_s <= t1:
        return None
    a = (t_s - t0) / (t1 - t0)
    (x0, y0), (x1, y1) = PERSON_FROM_XY_M, PERSON_TO_XY_M
    return x0 + a * (x1 - x0), y0 + a * (y1 - y0)


@dataclass(frozen=True)
class RealBag:
    bag: Path
    course: Course
    config: Config  #: the config the recording was made with
    stamps_ns: np.ndarray  #: N, one per scan
    true_poses: np.ndarray  #: N×3, base_link in the course's (map) frame
    odom_poses: np.ndarray  #: N×3, base_link in odom as `/odom` had it at the scan
    person_xy: np.ndarray  #: N×2, NaN where the person is not in the scene
    person_hits: np.ndarray  #: N, the beams of each scan that ended on the person

    def to_odom(self, step: int, xy: np.ndarray) -> np.ndarray:
        """Map-frame points (K×2) where a mapper placing step `step`'s scan with that step's
        odometry puts them: odom_pose ∘ true_pose⁻¹ applied."""
        t = compose(tuple(self.odom_poses[step]), invert(tuple(self.true_poses[step])))
        c, s = math.cos(t[2]), math.sin(t[2])
        p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        return np.column_stack([t[0] + c * p[:, 0] - s * p[:, 1],
                                t[1] + s * p[:, 0] + c * p[:, 1]])


class _Recorder:
    """Writes the scans (with the person cast in), the drifting odometry, tf and the command."""

    def __init__(self, bag: BagWriter, sim: Simulator, config: Config, seed: int) -> None:
        self.bag, self.sim, self.ts = bag, sim, bag.typestore
        s = config.sim
        self.lidar = s.lidar
        self.odom_every = max(1, round(s.physics_rate_hz / s.odom_rate_hz))
        odometry_rng, _ = run_streams(seed)
        self.odometry = DriftingOdometry(s.odometry, sim.physics_dt_s, odometry_rng)
        self.noise = np.random.default_rng(np.random.SeedSequence(seed).spawn(8)[7])
        self.tick = 0
        self.t0_ns: int | None = None
        self.rows: list[tuple[int, np.ndarray, Pose, tuple[float, float] | None, int]] = []

    def _publish_odometry(self, t_ns: int) -> None:
        o, ts = self.odometry, self.ts
        x, y, yaw = o.pose
        self.bag.write(TOPICS["odom"], t_ns, m.odometry(ts, t_ns, ODOM_FRAME, BASE_FRAME,
                                                        (x, y, yaw), (o.v_mps, 0.0, o.w_radps)))
        q = (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
        self.bag.write("/tf", t_ns, m.tf_message(ts, [
            m.transform_stamped(ts, t_ns, ODOM_FRAME, BASE_FRAME, (x, y, 0.0), q)]))

    def _scan(self, obs: Observation, t_s: float) -> tuple[np.ndarray, tuple[float, float] | None,
                                                          int]:
        """The simulator's scan with the person, if in the scene, cast in (with the lidar's
        range noise on their returns too)."""
        ranges = np.asarray(obs.scan_ranges_m, dtype=np.float64)
        where = person_xy(t_s)
        if where is None:
            return ranges.astype(np.float32), None, 0
        lx, ly, yaw = self.sim.lidar.laser_pose(obs.pose)
        angles = self.sim.lidar.angles_rad + yaw
        person = cast_rays(np.array([lx, ly]), angles, np.zeros((0, 4)),
                           np.array([[where[0], where[1], PERSON_RADIUS_M]]),
                           self.lidar.range_max_m)
        person = person + self.noise.normal(0.0, self.lidar.noise_std_m, person.shape)
        person[(person < self.lidar.range_min_m) | (person > self.lidar.range_max_m)] = np.inf
        on_person = person < ranges
        return np.where(on_person, person, ranges).astype(np.float32), where, int(on_person.sum())

    def on_step(self, obs: Observation, command: tuple[float, float],
                previous: StepResult | None) -> None:
        ts, bag, t = self.ts, self.bag, obs.stamp_ns
        if previous is None:
            self.t0_ns = t
            lx, ly, lz = self.lidar.mount_xyz_m
            bag.write("/tf_static", t, m.tf_message(ts, [
                m.transform_stamped(ts, t, BASE_FRAME, self.lidar.frame, (lx, ly, lz))]),
                latched=True)
            self._publish_odometry(t)
        else:
            for t_ns, state in previous.ticks:
                self.tick += 1
                self.odometry.step(state.v_mps, state.w_radps)
                if self.tick % self.odom_every == 0:
                    self._publish_odometry(t_ns)
        assert self.t0_ns is not None
        ranges, where, hits = self._scan(obs, (t - self.t0_ns) / 1e9)
        lidar = self.lidar
        bag.write(TOPICS["scan"], t, m.laser_scan(
            ts, t, lidar.frame, ranges, lidar.angle_min_rad, lidar.angle_increment_rad,
            lidar.range_min_m, lidar.range_max_m))
        bag.write(TOPICS["cmd"], t, m.twist(ts, *command))
        self.rows.append((t, obs.pose.copy(), self.odometry.pose, where, hits))


def record_real_bag(out: Path, *, seed: int = 0, beams: int = 360) -> RealBag:
    """Drive the corridor with the demonstrator and write the ROS1 bag `out` (see the module
    docstring); drifting odometry with the config's magnitudes, whatever `sim.odometry.enabled`
    says (the simulator's own recorder reads that switch; a real robot's odometry always
    drifts)."""
    config = Config().with_overrides(
        sim={"lidar": {"num_beams": beams, "angle_increment_rad": 2 * math.pi / beams}})
    course = Course.from_dict(corridor_dict(), where="<real bag corridor>")
    sim = Simulator(course, config, render=False)
    with BagWriter(out, "ros1") as bag:
        recorder = _Recorder(bag, sim, config, seed)
        demonstrate(sim, seed, recorder.on_step)
    rows = recorder.rows
    return RealBag(
        bag=out, course=course, config=config,
        stamps_ns=np.array([r[0] for r in rows], dtype=np.int64),
        true_poses=np.array([r[1] for r in rows]),
        odom_poses=np.array([r[2] for r in rows]),
        person_xy=np.array([r[3] if r[3] is not None else (np.nan, np.nan) for r in rows]),
        person_hits=np.array([r[4] for r in rows], dtype=np.int64),
    )
