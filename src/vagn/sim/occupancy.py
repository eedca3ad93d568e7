"""An occupancy grid from scans, and a lidar cast in it: the compiled pieces of a rebuilt world.

The grid (`GridFrame`) has its cells on the local costmap's lattice: cell (i, j) — row i along
y, column j along x, as nav_msgs/OccupancyGrid — covers [x0 + j·res, x0 + (j+1)·res) ×
[y0 + i·res, y0 + (i+1)·res), with the origin (x0, y0) a whole number of cells from the frame's
origin, so that a rebuilt cell is one of the cells the costmap's rolling window marks.

* The mapper (`accumulate_scans`): every beam is a ray from the laser through the cells it
  crosses (an exact grid traversal, Amanatides & Woo), counting a *pass* in each cell before
  the one its return lies in and a *hit* there; a beam without a return within `max_range_m`
  (+inf, or farther) passes through every cell up to that range. `classify` turns the counts
  into occupied / free / unknown as gmapping does (occupied when more than `occupied_ratio` of
  the rays that reached the cell ended in it, with at least `min_hits` of them; free when
  observed otherwise; unknown when no ray reached it).
* The returns (`dedup_points`): every return, averaged per square of a sub-lattice of each cell,
  kept only in occupied cells (what passed through a transient object goes with it), stored
  cell by cell (`CellPoints`) for the cast and the collision check.
* The cast (`cast_scan`): a beam walks the cells from the laser; the first occupied cell stops
  it, at the nearest of the cell's returns that lie within `radius_m` of the beam, or, when the
  returns lie on both sides of it but none that close (a sparsely seen surface), where the
  beam crosses the line between the nearest ones on each side; a beam that passes an occupied
  cell with all its returns on one side (it grazes the cell's corner, not the surface) goes
  on. Unknown cells are transparent: behind a bin's unseen side the beam goes on to the wall.
  `mode="cells"` stops at the first occupied cell's middle instead (the comparison for the
  choice: `benchmarks/bench_world.py`).
* The footprint (`footprint_contact`): whether the footprint polygon holds a return of an
  occupied cell (a collision), and whether it covers an unknown cell's centre.

Slow, obvious references of every kernel are in `tests/sim/test_occupancy.py`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

UNKNOWN, FREE, OCCUPIED = -1, 0, 100  #: nav_msgs/OccupancyGrid values (int8)


@dataclass(frozen=True)
class GridFrame:
    """Where the grid lies: origin (lower-left corner of cell [0, 0]), resolution, size."""

    origin_x_m: float
    origin_y_m: float
    resolution_m: float
    size_x: int  #: columns (along x)
    size_y: int  #: rows (along y)

    @classmethod
    def covering(cls, x_min: float, y_min: float, x_max: float, y_max: float,
                 resolution_m: float, margin_cells: int = 1) -> GridFrame:
        """The smallest grid on the lattice of `resolution_m` (cells a whole number of cells
        from the frame's origin) holding the box, with `margin_cells` around it."""
        col0 = math.floor(x_min / resolution_m) - margin_cells
        row0 = math.floor(y_min / resolution_m) - margin_cells
        col1 = math.floor(x_max / resolution_m) + margin_cells + 1
        row1 = math.floor(y_max / resolution_m) + margin_cells + 1
        return cls(col0 * resolution_m, row0 * resolution_m, resolution_m, col1 - col0,
                   row1 - row0)

    @property
    def shape(self) -> tuple[int, int]:
        return self.size_y, self.size_x

    def cell_of(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(row, column) of each point (N×2); may lie outside the grid."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        col = np.floor((xy[:, 0] - self.origin_x_m) / self.resolution_m).astype(np.int64)
        row = np.floor((xy[:, 1] - self.origin_y_m) / self.resolution_m).astype(np.int64)
        return row, col

    def centres(self) -> tuple[np.ndarray, np.ndarray]:
        """x of every column's centre, y of every row's centre."""
        r = self.resolution_m
        return (self.origin_x_m + (np.arange(self.size_x) + 0.5) * r,
                self.origin_y_m + (np.arange(self.size_y) + 0.5) * r)


@dataclass(frozen=True)
class CellPoints:
    """Returns sorted by cell: cell k = row · size_x + col holds points[start[k]:start[k+1]]."""

    points: np.ndarray  #: K×2 float64
    start: np.ndarray  #: size_y · size_x + 1, int64

    @classmethod
    def of(cls, points: np.ndarray, frame: GridFrame) -> CellPoints:
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        row, col = frame.cell_of(pts)
        inside = (row >= 0) & (row < frame.size_y) & (col >= 0) & (col < frame.size_x)
        pts, key = pts[inside], (row * frame.size_x + col)[inside]
        order = np.argsort(key, kind="stable")
        counts = np.bincount(key, minlength=frame.size_x * frame.size_y)
        start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        return cls(np.ascontiguousarray(pts[order]), start)


# ------------------------------------------------------------------------------- the mapper
def beam_directions(angles_rad: np.ndarray, rotation_xyzw: np.ndarray) -> np.ndarray:
    """Each beam's direction in the robot's plane (B×2): the laser's unit vector (cos, sin, 0)
    rotated by its mounting and projected; a return at range r lies at mount + r · direction
    (as `vagn.ingest.Demo.scan_points` places it; a level mount gives unit vectors)."""
    from vagn.ingest.tf import quat_to_matrix

    a = np.asarray(angles_rad, dtype=np.float64)
    local = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1)
    rot = quat_to_matrix(np.asarray(rotation_xyzw, dtype=np.float64))
    return np.ascontiguousarray((local @ rot.T)[:, :2])


def laser_origins(poses: np.ndarray, mount_xy: tuple[float, float]) -> np.ndarray:
    """The laser's position (N×2) for robot poses (N×3 x, y, yaw)."""
    p = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    c, s = np.cos(p[:, 2]), np.sin(p[:, 2])
    mx, my = mount_xy
    return np.column_stack([p[:, 0] + c * mx - s * my, p[:, 1] + s * mx + c * my])


def hit_points(poses: np.ndarray, ranges: np.ndarray, directions: np.ndarray,
               mount_xy: tuple[float, float], max_range_m: float) -> np.ndarray:
    """The returns within `max_range_m` (the ones the mapper counts as hits) as world points
    (K×2, float64)."""
    p = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    r = np.asarray(ranges, dtype=np.float64)
    n, b = np.nonzero(np.isfinite(r) & (r <= max_range_m))
    origin = laser_origins(p, mount_xy)
    c, s = np.cos(p[n, 2]), np.sin(p[n, 2])
    dx, dy = directions[b, 0], directions[b, 1]
    rr = r[n, b]
    return np.column_stack([origin[n, 0] + rr * (c * dx - s * dy),
                            origin[n, 1] + rr * (s * dx + c * dy)])


def accumulate_scans(frame: GridFrame, poses: np.ndarray, ranges: np.ndarray,
                     directions: np.ndarray, mount_xy: tuple[float, float],
                     max_range_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Per cell, the returns that ended in it (hits) and the rays that passed through it
    (passes), over every beam of every scan (see the module docstring). int32, size_y×size_x."""
    hits = np.zeros(frame.shape, dtype=np.int32)
    passes = np.zeros(frame.shape, dtype=np.int32)
    p = np.ascontiguousarray(np.asarray(poses, dtype=np.float64).reshape(-1, 3))
    origin = np.ascontiguousarray(laser_origins(p, mount_xy))
    _accumulate(hits, passes, frame.origin_x_m, frame.origin_y_m, frame.resolution_m,
                origin, np.ascontiguousarray(p[:, 2]),
                np.ascontiguousarray(directions, dtype=np.float64),
                np.ascontiguousarray(ranges, dtype=np.float32), float(max_range_m))
    return hits, passes


@numba.njit(cache=True, nogil=True)
def _accumulate(hits: np.ndarray, passes: np.ndarray, gx: float, gy: float, res: float,
                origin: np.ndarray, yaw: np.ndarray, dirs: np.ndarray, ranges: np.ndarray,
                max_range: float) -> None:  # pragma: no cover (compiled)
    ny, nx = hits.shape
    for n in range(origin.shape[0]):
        c, s = math.cos(yaw[n]), math.sin(yaw[n])
        ox, oy = origin[n, 0], origin[n, 1]
        for b in range(dirs.shape[0]):
            dx = c * dirs[b, 0] - s * dirs[b, 1]
            dy = s * dirs[b, 0] + c * dirs[b, 1]
            r = float(ranges[n, b])
            hit = math.isfinite(r) and r <= max_range
            end = r if hit else max_range
            ix = int(math.floor((ox - gx) / res))
            iy = int(math.floor((oy - gy) / res))
            if ix < 0 or iy < 0 or ix >= nx or iy >= ny:
                continue
            step_x = 1 if dx > 0.0 else (-1 if dx < 0.0 else 0)
            step_y = 1 if dy > 0.0 else (-1 if dy < 0.0 else 0)
            t_max_x = (((ix + (1 if step_x > 0 else 0)) * res + gx - ox) / dx
                       if step_x != 0 else math.inf)
            t_max_y = (((iy + (1 if step_y > 0 else 0)) * res + gy - oy) / dy
                       if step_y != 0 else math.inf)
            t_dx = res / abs(dx) if step_x != 0 else math.inf
            t_dy = res / abs(dy) if step_y != 0 else math.inf
            inside = True
            while min(t_max_x, t_max_y) < end:
                passes[iy, ix] += 1
                if t_max_x < t_max_y:
                    ix += step_x
                    t_max_x += t_dx
                else:
                    iy += step_y
                    t_max_y += t_dy
                if ix < 0 or iy < 0 or ix >= nx or iy >= ny:
                    inside = False
                    break
            if inside:
                if hit:
                    hits[iy, ix] += 1
                else:
                    passes[iy, ix] += 1


def classify(hits: np.ndarray, passes: np.ndarray, occupied_ratio: float,
             min_hits: int) -> np.ndarray:
    """int8 occupancy: OCCUPIED where hits / (hits + passes) > occupied_ratio and hits ≥
    min_hits; FREE where observed otherwise; UNKNOWN where no ray reached the cell, or where it
    was hit more often than passed through but fewer than min_hits times (too little seen)."""
    h = np.asarray(hits, dtype=np.int64)
    seen = h + np.asarray(passes, dtype=np.int64)
    ratio_high = h > occupied_ratio * seen
    out = np.full(h.shape, UNKNOWN, dtype=np.int8)
    out[(seen > 0) & ~ratio_high] = FREE
    out[ratio_high & (h >= min_hits)] = OCCUPIED
    return out


def point_squares(frame: GridFrame, spacing_m: float) -> int:
    """k: each cell is split into k × k squares (k = round(resolution / spacing) ≥ 1, so
    that no square straddles two cells)."""
    return max(1, round(frame.resolution_m / spacing_m))


def point_sums(points: np.ndarray, frame: GridFrame, k: int,
               occupancy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The returns of occupied cells summed per square: (square keys, in cell order first and
    square within the cell next; N×2 coordinate sums; counts)."""
    side = frame.resolution_m / k
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    sx = np.floor((pts[:, 0] - frame.origin_x_m) / side).astype(np.int64)
    sy = np.floor((pts[:, 1] - frame.origin_y_m) / side).astype(np.int64)
    ok = (sx >= 0) & (sy >= 0) & (sx < frame.size_x * k) & (sy < frame.size_y * k)
    sx, sy, pts = sx[ok], sy[ok], pts[ok]
    ok = occupancy[sy // k, sx // k] == OCCUPIED
    sx, sy, pts = sx[ok], sy[ok], pts[ok]
    cell = (sy // k) * frame.size_x + sx // k
    key = cell * (k * k) + (sy % k) * k + sx % k
    return merge_point_sums([(key, pts, np.ones(len(key), dtype=np.int64))])


def merge_point_sums(parts: list[tuple[np.ndarray, np.ndarray, np.ndarray]]
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Several `point_sums` results as one (keys sorted)."""
    if not parts:
        return np.zeros(0, dtype=np.int64), np.zeros((0, 2)), np.zeros(0, dtype=np.int64)
    key = np.concatenate([p[0] for p in parts])
    sums = np.concatenate([p[1] for p in parts])
    counts = np.concatenate([p[2] for p in parts])
    uniq, inverse = np.unique(key, return_inverse=True)
    total = np.column_stack([np.bincount(inverse, sums[:, 0], len(uniq)),
                             np.bincount(inverse, sums[:, 1], len(uniq))])
    return uniq, total, np.bincount(inverse, counts, len(uniq)).astype(np.int64)


def dedup_points(points: np.ndarray, frame: GridFrame, spacing_m: float,
                 occupancy: np.ndarray) -> np.ndarray:
    """The returns of occupied cells averaged per square (`point_squares`): K×2 float32, in
    row-major cell order."""
    _, sums, counts = point_sums(points, frame, point_squares(frame, spacing_m), occupancy)
    return (sums / np.maximum(counts, 1)[:, None]).astype(np.float32)


# ------------------------------------------------------------------------------- the cast
MODES = {"points": 0, "cells": 1}


def cast_scan(laser_x: float, laser_y: float, yaw: float, directions: np.ndarray,
              occupancy: np.ndarray, cells: CellPoints, frame: GridFrame,
              range_min_m: float, range_max_m: float, radius_m: float,
              mode: str = "points", exact_within_m: float = math.inf) -> np.ndarray:
    """One scan (float32 ranges, +inf for no return: nothing hit within range_max, or a
    return nearer than range_min) from the laser at (x, y) with heading `yaw` (see the module
    docstring). `directions` B×2 as `beam_directions` gives them. In "points" mode a beam
    that meets its first occupied cell farther than `exact_within_m` (in the plane) takes
    that cell's middle, as "cells" does: 8× cheaper, for readers to whom a far return's exact
    range does not matter (a local costmap beyond its obstacle and raytrace ranges)."""
    out = np.empty(directions.shape[0], dtype=np.float32)
    _cast(out, float(laser_x), float(laser_y), math.cos(yaw), math.sin(yaw),
          directions, occupancy, cells.start, cells.points, frame.origin_x_m,
          frame.origin_y_m, frame.resolution_m, float(range_min_m), float(range_max_m),
          float(radius_m), MODES[mode], float(exact_within_m))
    return out


@numba.njit(cache=True, nogil=True)
def _cast(out: np.ndarray, lx: float, ly: float, c: float, s: float, dirs: np.ndarray,
          occ: np.ndarray, start: np.ndarray, pts: np.ndarray, gx: float, gy: float,
          res: float, range_min: float, range_max: float, radius: float,
          mode: int, exact_within: float) -> None:  # pragma: no cover (compiled)
    ny, nx = occ.shape
    for b in range(dirs.shape[0]):
        dx = c * dirs[b, 0] - s * dirs[b, 1]
        dy = s * dirs[b, 0] + c * dirs[b, 1]
        norm = math.sqrt(dx * dx + dy * dy)
        out[b] = np.inf
        if norm == 0.0:
            continue
        dd = norm * norm
        ix = int(math.floor((lx - gx) / res))
        iy = int(math.floor((ly - gy) / res))
        step_x = 1 if dx > 0.0 else (-1 if dx < 0.0 else 0)
        step_y = 1 if dy > 0.0 else (-1 if dy < 0.0 else 0)
        t_max_x = (((ix + (1 if step_x > 0 else 0)) * res + gx - lx) / dx
                   if step_x != 0 else math.inf)
        t_max_y = (((iy + (1 if step_y > 0 else 0)) * res + gy - ly) / dy
                   if step_y != 0 else math.inf)
        t_dx = res / abs(dx) if step_x != 0 else math.inf
        t_dy = res / abs(dy) if step_y != 0 else math.inf
        t_in = 0.0
        found = math.inf
        coarse = mode == 1
        # over a run of consecutive occupied cells, from the returns in and around them that
        # lie within a cell of the beam: the nearest on either side (distance, range), the
        # nearest within `radius`, the nearest at all
        run = False
        run_in, run_out = 0.0, 0.0
        e_pos, t_pos, e_neg, t_neg = math.inf, 0.0, math.inf, 0.0
        t_near, e_any, t_any = math.inf, math.inf, math.inf
        while t_in < range_max:
            t_out = min(t_max_x, t_max_y)
            inside = 0 <= ix < nx and 0 <= iy < ny
            if inside and occ[iy, ix] == 100:
                if mode == 1 or (not run and t_in * norm > exact_within):
                    found = 0.5 * (t_in + min(t_out, range_max))
                    coarse = True
                    break
                if not run:
                    run, run_in = True, t_in
                run_out = t_out
                for i in range(max(iy - 1, 0), min(iy + 2, ny)):
                    for j in range(max(ix - 1, 0), min(ix + 2, nx)):
                        if occ[i, j] != 100:
                            continue
                        k = i * nx + j
                        for q in range(start[k], start[k + 1]):
                            vx, vy = pts[q, 0] - lx, pts[q, 1] - ly
                            t = (vx * dx + vy * dy) / dd
                            if t < 0.0:
                                continue
                            e = (dx * vy - dy * vx) / norm  # signed distance from the beam
                            ae = abs(e)
                            if ae > res:
                                continue
                            if e >= 0.0:
                                if e < e_pos:
                                    e_pos, t_pos = e, t
                            elif ae < e_neg:
                                e_neg, t_neg = ae, t
                            if ae < e_any:
                                e_any, t_any = ae, t
                                if ae <= radius:
                                    t_near = t
                if e_pos < math.inf and e_neg < math.inf:  # the surface crosses the beam
                    found = (t_pos * e_neg + t_neg * e_pos) / (e_pos + e_neg)
                    break
            else:
                if run:
                    if t_near < math.inf:  # the beam meets a surface's edge
                        found = t_near
                        break
                    if not inside or occ[iy, ix] == -1:
                        # out of the run into space nobody saw (behind the surface): it was
                        # crossed between sparse returns
                        found = t_any if t_any < math.inf else 0.5 * (run_in + run_out)
                        break
                    # into observed free space: it passed the cells' corners, not the surface
                    run = False
                    e_pos, e_neg, t_near = math.inf, math.inf, math.inf
                    e_any, t_any = math.inf, math.inf
                if not inside and ((ix < 0 and step_x <= 0) or (ix >= nx and step_x >= 0) or (
                        iy < 0 and step_y <= 0) or (iy >= ny and step_y >= 0)):
                    break  # outside the grid and moving away from it: nothing more to hit
            if t_max_x < t_max_y:
                ix += step_x
                t_max_x += t_dx
            else:
                iy += step_y
                t_max_y += t_dy
            t_in = t_out
        if found == math.inf and run:
            found = t_near if t_near < math.inf else (
                t_any if t_any < math.inf else 0.5 * (run_in + run_out))
        if found < math.inf and not coarse:
            for _ in range(2):  # once more from the better estimate: a disc around it
                found = _surface_crossing(found, lx, ly, dx, dy, occ, start, pts, gx, gy,
                                          res, res)
        if range_min <= found < range_max:
            out[b] = found


@numba.njit(cache=True, nogil=True)
def _surface_crossing(t0: float, lx: float, ly: float, dx: float, dy: float, occ: np.ndarray,
                      start: np.ndarray, pts: np.ndarray, gx: float, gy: float, res: float,
                      reach: float) -> float:  # pragma: no cover (compiled)
    """Where the beam crosses the surface the returns within `reach` of its first estimate
    (range t0) lie on: their mean and principal direction (a line through them), so that
    the returns' spread in depth (the demo's range noise) and the beam's incidence do not pull
    the range towards the laser. t0 itself when too few returns are near, or the beam runs
    along the line."""
    ny, nx = occ.shape
    px, py = lx + t0 * dx, ly + t0 * dy
    cj = int(math.floor((px - gx) / res))
    ci = int(math.floor((py - gy) / res))
    n = 0
    sx = sy = sxx = syy = sxy = 0.0
    reach2 = reach * reach
    for i in range(ci - 1, ci + 2):
        for j in range(cj - 1, cj + 2):
            if i < 0 or j < 0 or i >= ny or j >= nx or occ[i, j] != 100:
                continue
            k = i * nx + j
            for q in range(start[k], start[k + 1]):
                ux, uy = pts[q, 0] - px, pts[q, 1] - py
                if ux * ux + uy * uy <= reach2:
                    n += 1
                    sx += ux
                    sy += uy
                    sxx += ux * ux
                    syy += uy * uy
                    sxy += ux * uy
    if n < 3:
        return t0
    mx, my = sx / n, sy / n
    cxx, cyy, cxy = sxx / n - mx * mx, syy / n - my * my, sxy / n - mx * my
    # the principal direction of the 2×2 covariance
    angle = 0.5 * math.atan2(2.0 * cxy, cxx - cyy)
    ux, uy = math.cos(angle), math.sin(angle)
    # beam (t0 + t)·d from p, line m + s·u: t (d × u) = m × u
    den = dx * uy - dy * ux
    norm = math.sqrt(dx * dx + dy * dy)
    if abs(den) < 0.2 * norm:  # within 12° of running along the line: keep the estimate
        return t0
    t = (mx * uy - my * ux) / den
    if abs(t) * norm > reach:
        return t0
    return t0 + t


# ------------------------------------------------------------------------------- the footprint
def footprint_contact(x: float, y: float, yaw: float, polygon: np.ndarray,
                      occupancy: np.ndarray, cells: CellPoints,
                      frame: GridFrame) -> tuple[bool, bool]:
    """(collided, unknown) for the footprint polygon (P×2, robot frame) at (x, y, yaw):
    collided when it holds a return of an occupied cell (or the centre of an occupied cell
    without one), unknown when it holds the centre of an unknown cell or reaches off the grid."""
    flags = _contact(float(x), float(y), math.cos(yaw), math.sin(yaw),
                     np.ascontiguousarray(polygon, dtype=np.float64), occupancy, cells.start,
                     cells.points, frame.origin_x_m, frame.origin_y_m, frame.resolution_m)
    return bool(flags & 1), bool(flags & 2)


@numba.njit(cache=True, nogil=True, inline="always")
def _inside(px: float, py: float, poly: np.ndarray) -> bool:  # pragma: no cover (compiled)
    """Crossing-number test (as `vagn.sim.geometry._inside`)."""
    n = poly.shape[0]
    inside = False
    for i in range(n):
        x0, y0 = poly[i, 0], poly[i, 1]
        x1, y1 = poly[(i + 1) % n, 0], poly[(i + 1) % n, 1]
        if (y0 > py) != (y1 > py):
            x_at = x0 + (py - y0) * (x1 - x0) / (y1 - y0)
            if px < x_at:
                inside = not inside
    return inside


@numba.njit(cache=True, nogil=True)
def _contact(x: float, y: float, c: float, s: float, polygon: np.ndarray, occ: np.ndarray,
             start: np.ndarray, pts: np.ndarray, gx: float, gy: float,
             res: float) -> int:  # pragma: no cover (compiled)
    ny, nx = occ.shape
    n = polygon.shape[0]
    placed = np.empty((n, 2))
    for i in range(n):
        placed[i, 0] = x + c * polygon[i, 0] - s * polygon[i, 1]
        placed[i, 1] = y + s * polygon[i, 0] + c * polygon[i, 1]
    j0 = int(math.floor((placed[:, 0].min() - gx) / res))
    j1 = int(math.floor((placed[:, 0].max() - gx) / res))
    i0 = int(math.floor((placed[:, 1].min() - gy) / res))
    i1 = int(math.floor((placed[:, 1].max() - gy) / res))
    flags = 0
    if j0 < 0 or i0 < 0 or j1 >= nx or i1 >= ny:
        flags |= 2
    for i in range(max(i0, 0), min(i1, ny - 1) + 1):
        for j in range(max(j0, 0), min(j1, nx - 1) + 1):
            v = occ[i, j]
            if v == 0:
                continue
            centre_in = _inside(gx + (j + 0.5) * res, gy + (i + 0.5) * res, placed)
            if v == -1:
                if centre_in:
                    flags |= 2
                continue
            k = i * nx + j
            if start[k] == start[k + 1]:
                if centre_in:
                    flags |= 1
                continue
            for q in range(start[k], start[k + 1]):
                if _inside(pts[q, 0], pts[q, 1], placed):
                    flags |= 1
                    break
    return flags


# ------------------------------------------------------------------------------- clearance
def footprint_clearances(poses: np.ndarray, polygon: np.ndarray, occupancy: np.ndarray,
                         cells: CellPoints, frame: GridFrame, cap_m: float) -> np.ndarray:
    """N: the distance from the footprint polygon (P×2, robot frame) at each pose (N×3) to
    the nearest return of an occupied cell, capped at `cap_m` (negative, the depth, when a
    return lies inside it). `vagn.sim.geometry.circle_clearance` against every return is the
    slow reference."""
    poses = np.ascontiguousarray(np.asarray(poses, dtype=np.float64).reshape(-1, 3))
    out = np.empty(len(poses))
    _clearances(out, poses, np.ascontiguousarray(polygon, dtype=np.float64), occupancy,
                cells.start, cells.points, frame.origin_x_m, frame.origin_y_m,
                frame.resolution_m, float(cap_m))
    return out


@numba.njit(cache=True, nogil=True)
def _clearances(out: np.ndarray, poses: np.ndarray, polygon: np.ndarray, occ: np.ndarray,
                start: np.ndarray, pts: np.ndarray, gx: float, gy: float, res: float,
                cap: float) -> None:  # pragma: no cover (compiled)
    ny, nx = occ.shape
    n = polygon.shape[0]
    placed = np.empty((n, 2))
    for p in range(poses.shape[0]):
        x, y = poses[p, 0], poses[p, 1]
        c, s = math.cos(poses[p, 2]), math.sin(poses[p, 2])
        for i in range(n):
            placed[i, 0] = x + c * polygon[i, 0] - s * polygon[i, 1]
            placed[i, 1] = y + s * polygon[i, 0] + c * polygon[i, 1]
        j0 = int(math.floor((placed[:, 0].min() - cap - gx) / res))
        j1 = int(math.floor((placed[:, 0].max() + cap - gx) / res))
        i0 = int(math.floor((placed[:, 1].min() - cap - gy) / res))
        i1 = int(math.floor((placed[:, 1].max() + cap - gy) / res))
        best = cap
        for i in range(max(i0, 0), min(i1, ny - 1) + 1):
            for j in range(max(j0, 0), min(j1, nx - 1) + 1):
                if occ[i, j] != 100:
                    continue
                k = i * nx + j
                for q in range(start[k], start[k + 1]):
                    px, py = pts[q, 0], pts[q, 1]
                    d = math.inf
                    for e in range(n):
                        ax, ay = placed[e, 0], placed[e, 1]
                        bx, by = placed[(e + 1) % n, 0], placed[(e + 1) % n, 1]
                        abx, aby = bx - ax, by - ay
                        t = ((px - ax) * abx + (py - ay) * aby) / max(abx * abx + aby * aby,
                                                                       1e-18)
                        t = min(max(t, 0.0), 1.0)
                        ex, ey = px - (ax + t * abx), py - (ay + t * aby)
                        d = min(d, math.sqrt(ex * ex + ey * ey))
                    if _inside(px, py, placed):
                        d = -d
                    if d < best:
                        best = d
        out[p] = best
