"""The 2-D lidar: analytic scenes, the sensor model, and the vectorised caster against a
slow per-beam reference on random scenes."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from vagn.config import Config, LidarConfig
from vagn.sim.course import Course
from vagn.sim.lidar import Lidar, cast_rays

NO_CIRCLES = np.zeros((0, 3))
NO_SEGMENTS = np.zeros((0, 4))


def cast1(angle: float, segments: Any = NO_SEGMENTS, circles: Any = NO_CIRCLES,
          origin: tuple[float, float] = (0.0, 0.0), range_max: float = 30.0) -> float:
    out = cast_rays(np.array(origin), np.array([angle]), np.asarray(segments, dtype=float),
                    np.asarray(circles, dtype=float), range_max)
    assert out.shape == (1,)
    return float(out[0])


# ---------------------------------------------------------------- the slow reference
def reference_cast(origin: np.ndarray, angles: np.ndarray, segments: np.ndarray,
                   circles: np.ndarray, range_max: float) -> np.ndarray:
    """One beam at a time, the textbook way."""
    px, py = float(origin[0]), float(origin[1])
    if any(math.hypot(px - cx, py - cy) < r for cx, cy, r in circles):
        return np.zeros(len(angles))
    out = np.full(len(angles), np.inf)
    for i, a in enumerate(angles):
        dx, dy = math.cos(a), math.sin(a)
        best = math.inf
        for x0, y0, x1, y1 in segments:
            ex, ey = x1 - x0, y1 - y0
            wx, wy = x0 - px, y0 - py
            denom = dx * ey - dy * ex
            if denom == 0.0:
                if wx * dy - wy * dx != 0.0:
                    continue  # parallel, off the ray's line
                ta, tb = wx * dx + wy * dy, (x1 - px) * dx + (y1 - py) * dy
                if max(ta, tb) >= 0.0:
                    best = min(best, max(0.0, min(ta, tb)))
                continue
            t = (wx * ey - wy * ex) / denom
            u = (wx * dy - wy * dx) / denom
            if t >= 0.0 and 0.0 <= u <= 1.0:
                best = min(best, t)
        for cx, cy, r in circles:
            mx, my = px - cx, py - cy
            b = dx * mx + dy * my
            disc = b * b - (mx * mx + my * my - r * r)
            if disc < 0.0:
                continue
            t = -b - math.sqrt(disc)
            if t >= 0.0:
                best = min(best, t)
        out[i] = best if best <= range_max else math.inf
    return out


def random_scene(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    segments = rng.uniform(-10.0, 10.0, size=(int(rng.integers(0, 10)), 4))
    k = int(rng.integers(0, 10))
    circles = np.column_stack([rng.uniform(-10.0, 10.0, size=(k, 2)), rng.uniform(0.1, 1.5, k)])
    while True:  # an origin outside every circle (the inside case has its own test)
        origin = rng.uniform(-8.0, 8.0, size=2)
        if np.all(np.hypot(*(circles[:, :2] - origin).T) > circles[:, 2] + 1e-6):
            break
    return origin, segments, circles, float(rng.uniform(3.0, 20.0))


@pytest.mark.parametrize("seed", range(12))
def test_matches_the_reference_on_random_scenes(seed: int) -> None:
    rng = np.random.default_rng(seed)
    origin, segments, circles, range_max = random_scene(rng)
    angles = rng.uniform(-4.0, 4.0, size=240)
    fast = cast_rays(origin, angles, segments, circles, range_max)
    slow = reference_cast(origin, angles, segments, circles, range_max)
    assert fast.dtype == np.float64
    np.testing.assert_allclose(fast, slow, rtol=0.0, atol=1e-9)


def test_random_scenes_exercise_hits_and_misses() -> None:
    # Guards the reference comparison against passing vacuously (all inf or all hits).
    finite = total = 0
    for seed in range(12):
        rng = np.random.default_rng(seed)
        origin, segments, circles, range_max = random_scene(rng)
        fast = cast_rays(origin, rng.uniform(-4.0, 4.0, size=240), segments, circles, range_max)
        finite += int(np.isfinite(fast).sum())
        total += fast.size
    assert 0.2 * total < finite < 0.9 * total


@pytest.mark.parametrize("seed", range(4))
def test_scan_matches_the_reference_in_the_map_frame(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    origin, segments, circles, range_max = random_scene(rng)
    segs = [[(float(x0), float(y0)), (float(x1), float(y1))] for x0, y0, x1, y1 in segments]
    course = tiny_course(walls=segs, bins=[(float(x), float(y), float(r)) for x, y, r in circles],
                         bounds=(-12.0, -12.0, 12.0, 12.0))
    cfg = replace(Config().sim.lidar, range_max_m=range_max, range_min_m=0.0)
    lidar = Lidar(course, cfg)
    yaw = float(rng.uniform(-math.pi, math.pi))
    c, s = math.cos(yaw), math.sin(yaw)
    base = origin - np.array([c * 0.12, s * 0.12])  # so the laser sits at `origin`
    ranges = lidar.scan((base[0], base[1], yaw))
    ref = reference_cast(origin, lidar.angles_rad + yaw, segments, circles, range_max)
    assert ranges.dtype == np.float32 and ranges.shape == (cfg.num_beams,)
    np.testing.assert_allclose(ranges, ref, rtol=1e-6, atol=1e-6)


# ---------------------------------------------------------------- analytic cases
WALL_X5 = [[5.0, -20.0, 5.0, 20.0]]


def test_perpendicular_wall_at_its_distance() -> None:
    assert cast1(0.0, WALL_X5) == pytest.approx(5.0, abs=1e-12)


@pytest.mark.parametrize("theta", [0.3, -0.7, 1.2])
def test_oblique_wall_at_d_over_cos(theta: float) -> None:
    assert cast1(theta, WALL_X5) == pytest.approx(5.0 / math.cos(theta), abs=1e-9)


def test_a_wall_behind_or_beside_is_not_hit() -> None:
    assert cast1(math.pi, WALL_X5) == math.inf
    assert cast1(math.pi / 2, [[5.0, -1.0, 5.0, 1.0]]) == math.inf


def test_bin_straight_ahead_at_centre_distance_minus_radius() -> None:
    assert cast1(0.0, circles=[[4.0, 0.0, 0.5]]) == pytest.approx(3.5, abs=1e-12)
    # centre off the beam by h: the beam enters sqrt(r² − h²) before the centre's abscissa
    h, r = 0.3, 0.5
    assert cast1(0.0, circles=[[4.0, h, r]]) == pytest.approx(4.0 - math.sqrt(r * r - h * h))


def test_the_nearer_obstacle_wins() -> None:
    assert cast1(0.0, WALL_X5, [[3.0, 0.0, 0.5]]) == pytest.approx(2.5)
    assert cast1(0.0, WALL_X5, [[7.0, 0.0, 0.5]]) == pytest.approx(5.0)


def test_beam_through_a_gap_between_two_walls() -> None:
    walls = [[5.0, 0.5, 5.0, 3.0], [5.0, -3.0, 5.0, -0.5]]
    assert cast1(0.0, walls) == math.inf
    assert cast1(0.0, [*walls, [10.0, -5.0, 10.0, 5.0]]) == pytest.approx(10.0)
    # aimed at a wall: blocked
    assert cast1(math.atan2(1.0, 5.0), walls) == pytest.approx(math.hypot(5.0, 1.0))


def test_hits_exactly_at_endpoints_count() -> None:
    assert cast1(0.0, [[5.0, 0.0, 5.0, 3.0]]) == 5.0  # u == 0
    assert cast1(0.0, [[5.0, -3.0, 5.0, 0.0]]) == 5.0  # u == 1
    # and just past either end the beam goes by
    assert cast1(-1e-4, [[5.0, 0.0, 5.0, 3.0]]) == math.inf
    assert cast1(1e-4, [[5.0, -3.0, 5.0, 0.0]]) == math.inf


def test_tangent_hits_and_near_tangent_misses() -> None:
    assert cast1(0.0, circles=[[5.0, 0.5, 0.5]]) == pytest.approx(5.0)  # grazes exactly
    assert cast1(0.0, circles=[[5.0, 0.5 + 1e-6, 0.5]]) == math.inf
    assert cast1(0.0, circles=[[5.0, 0.5 - 1e-6, 0.5]]) == pytest.approx(5.0, abs=2e-3)


def test_bin_behind_is_not_hit() -> None:
    assert cast1(math.pi, circles=[[4.0, 0.0, 0.5]]) == math.inf


def test_parallel_and_collinear_segments() -> None:
    assert cast1(0.0, [[0.0, 1.0, 5.0, 1.0]]) == math.inf  # parallel, off the line
    assert cast1(0.0, [[2.0, 0.0, 5.0, 0.0]]) == 2.0  # along the line: its near end
    assert cast1(0.0, [[5.0, 0.0, 2.0, 0.0]]) == 2.0  # either orientation
    assert cast1(0.0, [[-5.0, 0.0, -2.0, 0.0]]) == math.inf  # behind
    assert cast1(0.0, [[-1.0, 0.0, 3.0, 0.0]]) == 0.0  # the origin lies on it


def test_range_max_cuts_farther_hits() -> None:
    assert cast1(0.0, WALL_X5, range_max=4.0) == math.inf
    assert cast1(0.0, WALL_X5, range_max=5.0) == 5.0
    assert cast1(0.0, circles=[[40.0, 0.0, 0.5]], range_max=30.0) == math.inf
    # a bin whose centre is beyond range but whose near edge is not is still seen
    assert cast1(0.0, circles=[[30.3, 0.0, 0.5]], range_max=30.0) == pytest.approx(29.8)
    # a culled far bin must not hide a near wall
    assert cast1(0.0, WALL_X5, [[40.0, 0.0, 0.5]]) == 5.0


def test_origin_inside_a_bin_gives_zero_everywhere() -> None:
    out = cast_rays(np.array([0.0, 0.0]), np.linspace(-3, 3, 7), np.array(WALL_X5),
                    np.array([[0.1, 0.0, 0.5]]), 30.0)
    np.testing.assert_array_equal(out, np.zeros(7))


def test_nothing_to_hit_gives_inf() -> None:
    out = cast_rays(np.zeros(2), np.linspace(-3, 3, 5), NO_SEGMENTS, NO_CIRCLES, 30.0)
    assert out.shape == (5,) and np.all(np.isinf(out))


# ---------------------------------------------------------------- the sensor model
def tiny_course(walls: list[list[tuple[float, float]]],
                bins: list[tuple[float, float, float]] | None = None,
                bounds: tuple[float, float, float, float] = (-10.0, -10.0, 10.0, 10.0)) -> Course:
    return Course.from_dict({
        "format_version": 1,
        "name": "tiny",
        "bounds": list(bounds),
        "walls": [[list(p) for p in w] for w in walls],
        "terrain": {"default": "grass"},
        "obstacles": [{"x": x, "y": y, "radius_m": r, "class": "hostile"}
                      for x, y, r in (bins or [])],
        "contexts": {"names": ["GO"], "open": {"grass": "GO"}},
        "start": [0.0, 0.0, 0.0],
        "goal": [1.0, 1.0],
    })


def exact_lidar(course: Course, **overrides: Any) -> Lidar:
    """720 beams with beam 360 at angle 0 and beam 540 at +π/2, to rounding."""
    cfg = replace(LidarConfig(), angle_min_rad=-math.pi, angle_increment_rad=2 * math.pi / 720,
                  **overrides)
    return Lidar(course, cfg)


WALL_EAST = [(5.0, -9.0), (5.0, 9.0)]
WALL_NORTH = [(-9.0, 5.0), (9.0, 5.0)]


def test_angles_are_the_configured_beam_layout() -> None:
    cfg = Config().sim.lidar
    lidar = Lidar(tiny_course([WALL_EAST]), cfg)
    a = lidar.angles_rad
    assert a.shape == (cfg.num_beams,)
    assert a[0] == cfg.angle_min_rad
    np.testing.assert_allclose(np.diff(a), cfg.angle_increment_rad, rtol=0, atol=1e-12)
    a[:] = 0.0  # a copy: callers cannot corrupt the sensor
    assert lidar.angles_rad[1] != 0.0


def test_mount_offset_is_applied_in_base_link() -> None:
    lidar = exact_lidar(tiny_course([WALL_EAST]))
    ranges = lidar.scan((0.0, 0.0, 0.0))
    assert ranges[360] == pytest.approx(5.0 - 0.12, abs=1e-5)  # mount x = 0.12 ahead
    assert ranges[0] == math.inf  # facing away, the course is open behind


def test_yaw_rotates_the_beams_with_the_robot() -> None:
    lidar = exact_lidar(tiny_course([WALL_NORTH]))
    ranges = lidar.scan((1.0, 0.0, math.pi / 2))
    # facing north: beam angle 0 points at the wall, the mount offset now along +y
    assert ranges[360] == pytest.approx(5.0 - 0.12, abs=1e-5)
    assert ranges[540] == math.inf  # laser-frame +π/2 is map west: nothing there
    east = exact_lidar(tiny_course([WALL_EAST])).scan((0.0, 1.0, math.pi / 2))
    assert east[180] == pytest.approx(5.0, abs=1e-5)  # laser-frame −π/2 is map east


def test_lateral_mount_offset_rotates_too() -> None:
    lidar = exact_lidar(tiny_course([WALL_NORTH]), mount_xyz_m=(0.0, 0.5, 0.3))
    # facing east, a laser 0.5 m to the robot's left sits 0.5 m closer to the north wall
    assert lidar.scan((0.0, 0.0, 0.0))[540] == pytest.approx(4.5, abs=1e-5)


def test_readings_outside_the_range_limits_are_no_return() -> None:
    course = tiny_course([WALL_EAST], bins=[(0.42, 0.0, 0.25)])  # bin 0.05 m ahead of laser
    ranges = exact_lidar(course, range_min_m=0.1).scan((0.0, 0.0, 0.0))
    assert ranges[360] == math.inf  # below range_min
    assert np.isfinite(exact_lidar(course, range_min_m=0.01).scan((0.0, 0.0, 0.0))[360])
    far = exact_lidar(tiny_course([WALL_EAST]), range_max_m=4.0).scan((0.0, 0.0, 0.0))
    assert far[360] == math.inf


def test_laser_inside_a_bin_reports_no_returns() -> None:
    lidar = exact_lidar(tiny_course([WALL_EAST], bins=[(0.1, 0.0, 0.3)]))
    assert np.all(np.isinf(lidar.scan((0.0, 0.0, 0.0))))


def test_noise_only_with_an_rng() -> None:
    lidar = exact_lidar(tiny_course([WALL_EAST, WALL_NORTH]))
    pose = (0.0, 0.0, 0.3)
    clean = lidar.scan(pose)
    np.testing.assert_array_equal(clean, lidar.scan(pose))
    noisy = lidar.scan(pose, np.random.default_rng(7))
    np.testing.assert_array_equal(noisy, lidar.scan(pose, np.random.default_rng(7)))
    hit = np.isfinite(clean)
    assert hit.sum() > 100
    np.testing.assert_array_equal(np.isfinite(noisy), hit)
    diff = noisy[hit].astype(np.float64) - clean[hit]
    assert np.count_nonzero(diff) > 0.99 * diff.size
    assert 0.007 < diff.std() < 0.013  # noise_std_m = 0.01
    assert np.abs(diff).max() < 0.06


def test_default_course_is_closed_and_seen_from_the_start() -> None:
    course = Course.from_yaml()
    lidar = Lidar(course, Config().sim.lidar)
    ranges = lidar.scan(course.start)
    assert ranges.shape == (720,) and ranges.dtype == np.float32
    assert np.all(np.isfinite(ranges))  # walled all round, well inside range_max
    # the shortest reading is the clearance from the laser to the nearest wall or bin, which
    # a 0.5° beam can overshoot only slightly
    laser = lidar.laser_pose(course.start)[:2]
    a, b = course.wall_segments[:, :2], course.wall_segments[:, 2:]
    u = np.clip(np.einsum("ij,ij->i", laser - a, b - a) / np.einsum("ij,ij->i", b - a, b - a),
                0.0, 1.0)
    wall = np.hypot(*(a + u[:, None] * (b - a) - laser).T).min()
    bins = (np.hypot(*(course.circles[:, :2] - laser).T) - course.circles[:, 2]).min()
    clearance = min(wall, bins)
    assert clearance - 1e-5 <= ranges.min() <= clearance + 0.01
    x0, y0, x1, y1 = course.bounds
    assert ranges.max() <= math.hypot(x1 - x0, y1 - y0)
