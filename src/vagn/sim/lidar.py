"""The simulated 2-D lidar: the Jackal's VLP-16 projected to the ground plane.

This module owns the ray casting against a course's geometry (wall segments and bin circles)
and the `Lidar` sensor model on top of it (mount offset, beam layout, noise, range limits).
Everything is vectorised over beams × obstacles with numpy broadcasting: the closed-loop
simulator calls `Lidar.scan` hundreds of times per second.

Conventions: angles are radians, counter-clockwise from the +x axis of their frame; a range of
`inf` means "no return" (nothing within range, or a reading outside [range_min, range_max]).
"""

from __future__ import annotations

import numpy as np

from vagn.config import LidarConfig
from vagn.sim.course import Course


def cast_rays(
    origin_xy: np.ndarray,
    angles_rad: np.ndarray,
    segments: np.ndarray,
    circles: np.ndarray,
    range_max_m: float,
) -> np.ndarray:
    """Distance (m) along each world-frame ray from `origin_xy` to the nearest wall segment
    (W×4: x0, y0, x1, y1) or circle (K×3: x, y, radius); `inf` where nothing is hit within
    `range_max_m`.

    Hits exactly at a segment's endpoints count, and so do tangent rays on a circle. A ray
    lying along a segment (collinear) hits the segment's nearest point ahead of the origin.
    An origin strictly inside a circle gives 0 for every ray: the sensor is inside an obstacle.
    Returns float64, one range per angle (`angles_rad` flattened to 1-D).
    """
    origin = np.asarray(origin_xy, dtype=np.float64).reshape(2)
    angles = np.asarray(angles_rad, dtype=np.float64).ravel()
    dirs = np.stack([np.cos(angles), np.sin(angles)])
    segs = np.asarray(segments, dtype=np.float64).reshape(-1, 4) - np.tile(origin, 2)
    circ = np.asarray(circles, dtype=np.float64).reshape(-1, 3).copy()
    circ[:, :2] -= origin
    return _cast_from_zero(dirs, segs, circ, range_max_m)


def _cast_from_zero(
    dirs: np.ndarray, segs: np.ndarray, circles: np.ndarray, range_max_m: float
) -> np.ndarray:
    """`cast_rays` with the origin moved to (0, 0): `dirs` 2×N (cos row, sin row) unit
    vectors, geometry relative to the origin.

    Origin-relative geometry turns most per-pair terms into per-obstacle constants, so the
    M×N work is a small matmul and a few elementwise ops per obstacle kind. Pair arrays are
    laid out obstacles × beams: numpy reduces over a short leading axis an order of magnitude
    faster than over a short trailing one.
    """
    best = np.full(dirs.shape[1], np.inf)
    if len(circles):
        np.minimum(best, _circle_hits(dirs, circles, range_max_m), out=best)
    if len(segs):
        np.minimum(best, _segment_hits(dirs, segs), out=best)
    best[best > range_max_m] = np.inf
    return best


def _segment_hits(dirs: np.ndarray, segs: np.ndarray) -> np.ndarray:
    """Nearest hit distance per ray over the segments (origin at 0); inf for no hit.

    Ray t·d meets segment a + u·e (e = b − a) where
    t = (a × e) / (d × e) and u = (a × d) / (d × e), valid for t ≥ 0 and 0 ≤ u ≤ 1.
    """
    ax, ay = segs[:, 0], segs[:, 1]
    ex, ey = segs[:, 2] - ax, segs[:, 3] - ay
    w = len(segs)
    # One 2W×2 @ 2×N product yields both d × e (denominator) and a × d (u's numerator).
    lhs = np.empty((2 * w, 2))
    lhs[:w, 0], lhs[:w, 1] = ey, -ex
    lhs[w:, 0], lhs[w:, 1] = -ay, ax
    prod = lhs @ dirs
    denom, unum = prod[:w], prod[w:]
    tnum = (ax * ey - ay * ex)[:, None]  # a × e does not depend on the ray
    with np.errstate(divide="ignore", invalid="ignore"):
        t = tnum / denom
        u = unum / denom
    hit = (t >= 0.0) & (u >= 0.0) & (u <= 1.0)  # NaN/inf from parallel rays compare False
    dist: np.ndarray = np.where(hit, t, np.inf).min(axis=0)
    collinear = (denom == 0.0) & (unum == 0.0)
    if collinear.any():
        dist = np.minimum(dist, _collinear_hits(dirs, segs, collinear))
    return dist


def _collinear_hits(dirs: np.ndarray, segs: np.ndarray, collinear: np.ndarray) -> np.ndarray:
    """Rays running along a segment's own line (exactly parallel and through it): the hit is
    the segment's nearest point ahead, 0 when the origin lies on the segment. Rare (a beam
    grazing a wall lengthwise), so it is kept off the hot path."""
    ta = segs[:, 0:2] @ dirs  # the endpoints' positions along each ray
    tb = segs[:, 2:4] @ dirs
    lo, hi = np.minimum(ta, tb), np.maximum(ta, tb)
    t = np.where(lo <= 0.0, 0.0, lo)
    out: np.ndarray = np.where(collinear & (hi >= 0.0), t, np.inf).min(axis=0)
    return out


def _circle_hits(dirs: np.ndarray, circles: np.ndarray, range_max_m: float) -> np.ndarray:
    """Nearest hit distance per ray over the circles (origin at 0); inf for no hit.

    |t·d − c|² = r² gives t² − 2t(d·c) + |c|² − r² = 0; with b = d·c and q = |c|² − r² the
    near root is b − √(b² − q), computed as q / (b + √(b² − q)) to avoid cancellation.
    """
    cxy, r = circles[:, :2], circles[:, 2]
    q = np.einsum("ij,ij->i", cxy, cxy) - r * r
    if (q < 0.0).any():
        return np.zeros(dirs.shape[1])
    # A circle whose near edge is beyond range can never be the reported hit.
    keep = q <= (range_max_m + r) ** 2 - r * r
    if not keep.all():
        cxy, q = cxy[keep], q[keep]
        if not len(q):
            return np.full(dirs.shape[1], np.inf)
    b = cxy @ dirs
    qc = q[:, None]
    disc = b * b - qc
    with np.errstate(divide="ignore", invalid="ignore"):
        t = qc / (b + np.sqrt(disc))
    hit = (disc >= 0.0) & (b > 0.0)  # b > 0: the circle is ahead; q ≥ 0 so both roots agree
    out: np.ndarray = np.where(hit, t, np.inf).min(axis=0)
    return out


class Lidar:
    """A planar laser scanner on the robot, casting against one course's walls and bins."""

    def __init__(self, course: Course, lidar: LidarConfig) -> None:
        self.config = lidar
        self._angles = lidar.angle_min_rad + np.arange(lidar.num_beams) * lidar.angle_increment_rad
        self._dirs = np.stack([np.cos(self._angles), np.sin(self._angles)])  # 2×N
        self._segments = np.array(course.wall_segments, dtype=np.float64).reshape(-1, 4)
        self._circles = np.array(course.circles, dtype=np.float64).reshape(-1, 3)
        self._mount_xy = (float(lidar.mount_xyz_m[0]), float(lidar.mount_xyz_m[1]))

    @property
    def angles_rad(self) -> np.ndarray:
        """Beam angles in the laser frame: angle_min + i · increment (a copy)."""
        return self._angles.copy()

    def laser_pose(self, pose_xyyaw: np.ndarray | tuple[float, float, float]) -> np.ndarray:
        """The laser's (x, y, yaw) in the map for the robot's base_link pose (x, y, yaw)."""
        x, y, yaw = (float(v) for v in np.asarray(pose_xyyaw, dtype=np.float64).reshape(3))
        c, s = np.cos(yaw), np.sin(yaw)
        mx, my = self._mount_xy
        return np.array([x + c * mx - s * my, y + s * mx + c * my, yaw])

    def scan(
        self,
        pose_xyyaw: np.ndarray | tuple[float, float, float],
        rng: np.random.Generator | None = None,
    ) -> np.ndarray:
        """Ranges (float32, num_beams) seen from the robot at `pose_xyyaw` (base_link in map).

        Gaussian noise of `noise_std_m` is added only when `rng` is given (so scans are
        deterministic by default). Readings — after noise — above range_max or below range_min
        are `inf` (no return); in particular a laser inside a bin reports no returns at all.
        """
        lx, ly, yaw = self.laser_pose(pose_xyyaw)
        # Rotate the (few) obstacles into the laser frame instead of the (many) beams into the
        # map: the beam directions stay precomputed and no trig runs per beam per scan.
        c, s = np.cos(yaw), np.sin(yaw)
        rot = np.array([[c, -s], [s, c]])  # rows @ rot == R(−yaw) applied to each row
        segs = np.empty_like(self._segments)
        segs[:, 0:2] = (self._segments[:, 0:2] - (lx, ly)) @ rot
        segs[:, 2:4] = (self._segments[:, 2:4] - (lx, ly)) @ rot
        circ = np.empty_like(self._circles)
        circ[:, 0:2] = (self._circles[:, 0:2] - (lx, ly)) @ rot
        circ[:, 2] = self._circles[:, 2]
        ranges = _cast_from_zero(self._dirs, segs, circ, self.config.range_max_m)
        if rng is not None and self.config.noise_std_m > 0:
            ranges = ranges + rng.normal(0.0, self.config.noise_std_m, size=ranges.shape)
        ranges[(ranges < self.config.range_min_m) | (ranges > self.config.range_max_m)] = np.inf
        return ranges.astype(np.float32)
