"""The human-like teleoperator that drives the demonstration. It is deliberately *not* a DWA.

The human follows the global plan (the route they were shown), but passes every bin on the
plan's side at the clearance of its class (footprint to bin surface; a human keeps away from
"hostile" bins and brushes past "nonhostile" ones) and drives at the speed of the terrain under
the robot. Their intended path is an elastic band: the plan, bent around each bin's clearance
disc and kept off the walls, relaxed under a smoothness term and a weak spring to the plan, so
it touches each disc and rejoins the plan over about a metre, as a driver's line does (the
smoothing acts on the deviation from the plan, so elsewhere the band *is* the plan). The
speed profile respects the human's own acceleration and comes to rest at the goal. A path-
tracking controller (curvature feed-forward plus lateral and heading feedback) turns the path
into joystick commands, with smooth (Ornstein–Uhlenbeck) speed and turn-rate noise on top.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vagn.config import DemonstratorConfig, RobotConfig
from vagn.errors import VagnError
from vagn.sim.course import TERRAIN_TYPES, Course
from vagn.sim.robot import RobotState

SPACING_M = 0.05
_BAND_ITERATIONS = 600
_SMOOTHING = 0.45  # Laplacian step (stable below 0.5)
_SPRING = 0.0015  # pull back to the plan: rejoins it over ~sqrt(0.45/0.0015) points ≈ 0.9 m


@dataclass(frozen=True)
class DemoPath:
    """The human's intended path (map frame) and speed profile, sampled every SPACING_M."""

    xy: np.ndarray  #: N×2 (m)
    yaw_rad: np.ndarray  #: N
    curvature: np.ndarray  #: N (1/m, left positive)
    s_m: np.ndarray  #: N arc length
    speed_mps: np.ndarray  #: N

    @property
    def length_m(self) -> float:
        return float(self.s_m[-1])


def footprint_half_width_m(robot: RobotConfig) -> float:
    """Half the footprint's width: the distance from the centre to its side."""
    return float(max(abs(p[1]) for p in robot.footprint))


def demonstrator_path(
    course: Course,
    robot: RobotConfig,
    demo: DemonstratorConfig,
    plan: np.ndarray,
    *,
    command_dt_s: float,
    physics_dt_s: float,
    calibration_rounds: int = 2,
) -> DemoPath:
    """Bend the global plan (M×3) around the bins at their classes' clearances.

    The controller cuts a little inside the arcs around bins, so the band's discs are
    calibrated: the noise-free demonstrator is driven in the simulator's physics, the clearance
    it reaches at each bin is measured, and each disc grows by the shortfall."""
    for terrain in {TERRAIN_TYPES[i] for i in np.unique(course.terrain_at(plan[:, :2]))}:
        if terrain not in demo.speed_mps:
            raise VagnError(f"sim.demonstrator.speed_mps has no speed for terrain '{terrain}'")
    for ob in course.obstacles:
        if ob.cls not in demo.clearance_m:
            raise VagnError(f"sim.demonstrator.clearance_m has no clearance for class '{ob.cls}'")
    ref = _resample(plan[:, :2], SPACING_M)
    half_width = footprint_half_width_m(robot)
    target = np.asarray([demo.clearance_m[ob.cls] for ob in course.obstacles])
    radii = course.circles[:, 2] + half_width + target
    path = _band_path(course, robot, demo, ref, radii, half_width)
    for _ in range(calibration_rounds):
        if len(radii) == 0:
            break
        reached = _noise_free_clearance(course, robot, demo, path, command_dt_s, physics_dt_s)
        shortfall = np.where(np.isfinite(reached), target - reached, 0.0)
        if np.abs(shortfall).max() < 0.005:
            break
        radii = radii + shortfall
        path = _band_path(course, robot, demo, ref, radii, half_width)
    return path


def _band_path(
    course: Course,
    robot: RobotConfig,
    demo: DemonstratorConfig,
    ref: np.ndarray,
    radii: np.ndarray,
    half_width: float,
) -> DemoPath:
    circles = course.circles
    wall_keep = half_width + demo.wall_clearance_m
    band = _initial_band(ref, circles, radii)
    for it in range(_BAND_ITERATIONS):
        # smooth the *deviation* from the plan, so the band follows the plan's own bends
        dev = band - ref
        band[1:-1] += _SMOOTHING * (dev[:-2] + dev[2:] - 2.0 * dev[1:-1]) - _SPRING * dev[1:-1]
        _push_out_of_discs(band, circles, radii)
        if it % 5 == 0 or it == _BAND_ITERATIONS - 1:  # walls are far from most of the band
            _push_off_walls(band, course.wall_segments, wall_keep)
    xy = _resample(band, SPACING_M)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    d1 = np.gradient(xy, s, axis=0)
    d2 = np.gradient(d1, s, axis=0)
    yaw = np.arctan2(d1[:, 1], d1[:, 0])
    curvature = (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / np.maximum(
        np.hypot(d1[:, 0], d1[:, 1]) ** 3, 1e-9
    )
    speed = _speed_profile(course, robot, demo, xy, s, curvature)
    return DemoPath(xy, yaw, curvature, s, speed)


def _noise_free_clearance(
    course: Course,
    robot: RobotConfig,
    demo: DemonstratorConfig,
    path: DemoPath,
    command_dt_s: float,
    physics_dt_s: float,
) -> np.ndarray:
    """The minimum footprint clearance at each bin when the demonstrator drives `path` without
    noise (inf for a bin it never comes near)."""
    from dataclasses import replace

    from vagn.sim.geometry import circle_clearance
    from vagn.sim.robot import DiffDrive

    quiet = replace(demo, speed_noise_mps=0.0, turn_noise_radps=0.0)
    driver = Demonstrator(path, quiet, robot, command_dt_s, np.random.default_rng(0))
    drive = DiffDrive(robot, physics_dt_s)
    ticks = max(1, round(command_dt_s / physics_dt_s))
    state = RobotState(float(path.xy[0, 0]), float(path.xy[0, 1]), float(path.yaw_rad[0]))
    poses = []
    for _ in range(int(4 * path.length_m / max(float(path.speed_mps.mean()), 0.05) / command_dt_s)):
        v, w = driver.command(state)
        for _ in range(ticks):
            state = drive.step(state, v, w)
            poses.append((state.x_m, state.y_m, state.yaw_rad))
        if driver.remaining_m() < 0.05 and abs(state.v_mps) < 0.02:
            break
    clearance = circle_clearance(np.asarray(poses), np.asarray(robot.footprint), course.circles)
    reached = clearance.min(axis=0)
    return np.where(reached < 1.0, reached, np.inf)


def _resample(xy: np.ndarray, spacing_m: float) -> np.ndarray:
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    n = max(2, round(s[-1] / spacing_m) + 1)
    si = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(si, s, xy[:, 0]), np.interp(si, s, xy[:, 1])], axis=1)


def _initial_band(ref: np.ndarray, circles: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """The plan with the points inside each clearance disc moved to the disc's edge on the side
    the plan passes the bin (the side away from the bin's offset from the plan)."""
    band = ref.copy()
    tangent = np.gradient(ref, axis=0)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-12)
    normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)  # left of the plan
    for (cx, cy, _), radius in zip(circles, radii):
        rel = band - (cx, cy)
        dist = np.hypot(rel[:, 0], rel[:, 1])
        k = int(np.argmin(dist))
        if dist[k] >= radius:
            continue
        # the bin's offset from the plan at its closest point decides the side: pass opposite
        side = -1.0 if float(rel[k] @ normal[k]) < 0.0 else 1.0
        inside = dist < radius
        along = (band[inside] - (cx, cy)) @ tangent[k]
        lateral = np.sqrt(np.maximum(radius**2 - along**2, 0.0))
        band[inside] = (cx, cy) + along[:, None] * tangent[k] + side * lateral[:, None] * normal[k]
    return band


def _push_out_of_discs(band: np.ndarray, circles: np.ndarray, radii: np.ndarray) -> None:
    if len(circles) == 0:
        return
    rel = band[:, None, :] - circles[None, :, :2]
    dist = np.sqrt(rel[..., 0] ** 2 + rel[..., 1] ** 2)
    inside = dist < radii[None, :]
    if not inside.any():
        return
    i, k = np.nonzero(inside)
    band[i] = circles[k, :2] + rel[i, k] * (radii[k] / np.maximum(dist[i, k], 1e-9))[:, None]


def _push_off_walls(band: np.ndarray, segments: np.ndarray, keep_m: float) -> None:
    if len(segments) == 0:
        return
    a, ab = segments[None, :, :2], (segments[:, 2:] - segments[:, :2])[None]
    t = np.clip(((band[:, None] - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-18), 0, 1)
    foot = a + t[..., None] * ab  # N×S×2
    away = band[:, None] - foot
    dist = np.linalg.norm(away, axis=-1)
    k = np.argmin(dist, axis=1)
    i = np.nonzero(dist[np.arange(len(band)), k] < keep_m)[0]
    if len(i) == 0:
        return
    k = k[i]
    band[i] = foot[i, k] + away[i, k] * (keep_m / np.maximum(dist[i, k], 1e-9))[:, None]


def _speed_profile(
    course: Course,
    robot: RobotConfig,
    demo: DemonstratorConfig,
    xy: np.ndarray,
    s: np.ndarray,
    curvature: np.ndarray,
) -> np.ndarray:
    """Terrain speed, capped where the path turns faster than the robot comfortably can, with
    the human's acceleration from rest at the start and down to rest at the goal."""
    terrain = course.terrain_at(xy)
    speed = np.asarray([demo.speed_mps[TERRAIN_TYPES[t]] for t in terrain], dtype=np.float64)
    w_max = 0.8 * robot.max_vel_theta_radps
    speed = np.minimum(speed, w_max / np.maximum(np.abs(curvature), 1e-6))
    ds = np.diff(s)
    a = demo.accel_mps2
    speed[0] = speed[-1] = 0.0
    for i in range(len(speed) - 2, -1, -1):  # brake in time for slower stretches and the goal
        speed[i] = min(speed[i], math.sqrt(speed[i + 1] ** 2 + 2 * a * ds[i]))
    for i in range(1, len(speed)):  # accelerate no harder than the human does
        speed[i] = min(speed[i], math.sqrt(speed[i - 1] ** 2 + 2 * a * ds[i - 1]))
    return speed


class Demonstrator:
    """Joystick commands that track a `DemoPath`, with smooth human-like noise."""

    def __init__(
        self,
        path: DemoPath,
        demo: DemonstratorConfig,
        robot: RobotConfig,
        command_dt_s: float,
        rng: np.random.Generator,
    ) -> None:
        self.path, self.demo, self.robot, self.dt = path, demo, robot, command_dt_s
        self.rng = rng
        self._index = 0
        self._speed_noise = 0.0
        self._turn_noise = 0.0
        self._last_v = 0.0

    def progress(self, state: RobotState) -> int:
        """Index of the nearest path point, searched forward from the last one."""
        hi = min(len(self.path.xy), self._index + 40)
        window = self.path.xy[self._index: hi]
        self._index += int(np.argmin(np.hypot(window[:, 0] - state.x_m, window[:, 1] - state.y_m)))
        return self._index

    def remaining_m(self) -> float:
        return self.path.length_m - float(self.path.s_m[self._index])

    def command(self, state: RobotState) -> tuple[float, float]:
        p, d = self.path, self.demo
        i = self.progress(state)
        last = len(p.xy) - 1
        dx, dy = state.x_m - p.xy[i, 0], state.y_m - p.xy[i, 1]
        lateral = -math.sin(p.yaw_rad[i]) * dx + math.cos(p.yaw_rad[i]) * dy  # left positive
        heading = math.atan2(math.sin(state.yaw_rad - p.yaw_rad[i]),
                             math.cos(state.yaw_rad - p.yaw_rad[i]))
        self._speed_noise = _ou(self._speed_noise, d.speed_noise_mps, d.speed_noise_tau_s,
                                self.dt, self.rng)
        self._turn_noise = _ou(self._turn_noise, d.turn_noise_radps, d.turn_noise_tau_s,
                               self.dt, self.rng)
        # look a little ahead: the robot needs time to reach the commanded velocities
        ahead = min(last, i + max(1, round(state.v_mps * 0.15 / SPACING_M)))
        ex, ey = state.x_m - p.xy[-1, 0], state.y_m - p.xy[-1, 1]
        to_end = math.hypot(ex, ey)
        past_end = i == last and math.cos(p.yaw_rad[-1]) * ex + math.sin(p.yaw_rad[-1]) * ey > 0
        step = 1.5 * d.accel_mps2 * self.dt  # a thumb on a joystick moves smoothly
        if to_end < 0.05 or past_end:  # arrived: let go of the stick
            self._last_v = max(0.0, self._last_v - step)
            return self._last_v, 0.0
        # the profile is zero at the very end: creep the last centimetres
        v = max(float(p.speed_mps[ahead]), min(0.1, to_end))
        v = max(0.0, v + self._speed_noise * min(1.0, v / 0.3))
        v = min(max(v, self._last_v - step), self._last_v + step)
        self._last_v = v
        v_track = max(state.v_mps, 0.2)
        w = v_track * p.curvature[ahead] - 4.0 * v_track * lateral - 3.0 * heading
        w += self._turn_noise * min(1.0, v / 0.3)
        w_max = self.robot.max_vel_theta_radps
        return v, float(min(max(w, -w_max), w_max))


def _ou(x: float, std: float, tau_s: float, dt_s: float, rng: np.random.Generator) -> float:
    """One step of an Ornstein–Uhlenbeck process with stationary std `std`."""
    if std <= 0.0:
        return 0.0
    decay = math.exp(-dt_s / tau_s)
    return x * decay + std * math.sqrt(1.0 - decay**2) * float(rng.standard_normal())
