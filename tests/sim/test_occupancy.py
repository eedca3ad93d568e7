"""The rebuilt world's compiled pieces against slow, obvious references: the mapper's grid
traversal (every cell a ray's segment crosses, found by clipping the segment to each cell),
the cast (the same traversal, the same stopping rules written out plainly), the footprint check
(every return and every unknown cell tested), and what the mapper makes of a transient."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.ndimage import binary_dilation

from vagn.sim import occupancy as oc
from vagn.sim.geometry import _inside
from vagn.sim.lidar import cast_rays


# ------------------------------------------------------------------------------- references
def crossed_cells(frame: oc.GridFrame, o: np.ndarray, d: np.ndarray,
                  t_end: float) -> list[tuple[float, float, int, int]]:
    """(t_in, t_out, row, col) of every cell the segment o + t·d, 0 ≤ t ≤ t_end, crosses
    with positive length, in order: each cell of the bounding box clipped (slab test)."""
    res = frame.resolution_m
    p1 = o + t_end * d
    c0 = math.floor((min(o[0], p1[0]) - frame.origin_x_m) / res)
    c1 = math.floor((max(o[0], p1[0]) - frame.origin_x_m) / res)
    r0 = math.floor((min(o[1], p1[1]) - frame.origin_y_m) / res)
    r1 = math.floor((max(o[1], p1[1]) - frame.origin_y_m) / res)
    out = []
    for row in range(max(r0, 0), min(r1, frame.size_y - 1) + 1):
        for col in range(max(c0, 0), min(c1, frame.size_x - 1) + 1):
            lo, hi = 0.0, t_end
            for axis, idx, origin in ((0, col, frame.origin_x_m), (1, row, frame.origin_y_m)):
                a, b = origin + idx * res, origin + (idx + 1) * res
                if d[axis] == 0.0:
                    if not a <= o[axis] < b:
                        lo, hi = 1.0, 0.0
                    continue
                ta, tb = sorted(((a - o[axis]) / d[axis], (b - o[axis]) / d[axis]))
                lo, hi = max(lo, ta), min(hi, tb)
            if hi > lo:
                out.append((lo, hi, row, col))
    return sorted(out)


def reference_counts(frame: oc.GridFrame, poses: np.ndarray, ranges: np.ndarray,
                     dirs: np.ndarray, mount: tuple[float, float],
                     max_range: float) -> tuple[np.ndarray, np.ndarray]:
    hits = np.zeros(frame.shape, dtype=np.int64)
    passes = np.zeros(frame.shape, dtype=np.int64)
    origins = oc.laser_origins(poses, mount)
    for n, (_, _, yaw) in enumerate(poses):
        c, s = math.cos(yaw), math.sin(yaw)
        for b, (dx, dy) in enumerate(dirs):
            d = np.array([c * dx - s * dy, s * dx + c * dy])
            r = float(ranges[n, b])
            hit = math.isfinite(r) and r <= max_range
            cells = crossed_cells(frame, origins[n], d, r if hit else max_range)
            for k, (_, _, row, col) in enumerate(cells):
                last = k == len(cells) - 1
                if last and hit:
                    hits[row, col] += 1
                else:
                    passes[row, col] += 1
    return hits, passes


def reference_cast(laser: np.ndarray, yaw: float, dirs: np.ndarray, occ: np.ndarray,
                   cells: oc.CellPoints, frame: oc.GridFrame, rmin: float, rmax: float,
                   radius: float) -> np.ndarray:
    """The cast's rules written out: walk the crossed cells; over a run of occupied cells
    take the returns of each one's 3×3 occupied neighbourhood within a cell of the beam;
    returns on both sides: the crossing between the nearest ones; the run ends with one within
    `radius`: that one; it ends into unknown space or off the grid: the nearest, or the run's
    middle; into free space: go on. Then the surface line through the returns within one cell,
    twice."""
    res = frame.resolution_m
    c, s = math.cos(yaw), math.sin(yaw)
    out = np.full(len(dirs), np.inf)
    for b, (dx0, dy0) in enumerate(dirs):
        d = np.array([c * dx0 - s * dy0, s * dx0 + c * dy0])
        norm = float(np.hypot(*d))
        found = math.inf
        run: list[tuple[float, float]] = []  # the run's cells' (t_in, t_out)
        near: list[tuple[float, float, float]] = []  # (e, t) of the returns near the beam

        def stop_in_run(run: list[tuple[float, float]],
                        near: list[tuple[float, float, float]]) -> float:
            within = [(abs(e), t) for e, t, _ in near if abs(e) <= radius]
            if within:
                return min(within)[1]
            if near:
                return min((abs(e), t) for e, t, _ in near)[1]
            return 0.5 * (run[0][0] + run[-1][1])

        for t_in, t_out, row, col in crossed_cells(frame, laser, d, rmax):
            if occ[row, col] == oc.OCCUPIED:
                run.append((t_in, t_out))
                for i in range(row - 1, row + 2):
                    for j in range(col - 1, col + 2):
                        if not (0 <= i < frame.size_y and 0 <= j < frame.size_x):
                            continue
                        if occ[i, j] != oc.OCCUPIED:
                            continue
                        k = i * frame.size_x + j
                        for p in cells.points[cells.start[k]:cells.start[k + 1]]:
                            v = p - laser
                            t = float(v @ d) / norm**2
                            e = float(d[0] * v[1] - d[1] * v[0]) / norm
                            if t >= 0 and abs(e) <= res:
                                near.append((e, t, 0.0))
                pos = [(e, t) for e, t, _ in near if e >= 0]
                neg = [(-e, t) for e, t, _ in near if e < 0]
                if pos and neg:
                    (ep, tp), (en, tn) = min(pos), min(neg)
                    found = (tp * en + tn * ep) / (ep + en)
                    break
                continue
            if run:
                if any(abs(e) <= radius for e, _, _ in near) or occ[row, col] == oc.UNKNOWN:
                    found = stop_in_run(run, near)
                    break
                run, near = [], []
        else:
            if run:  # the beam left the grid, or reached range_max, inside the run
                found = stop_in_run(run, near)
        if math.isfinite(found):
            for _ in range(2):
                found = reference_line(found, laser, d, occ, cells, frame)
        if rmin <= found < rmax:
            out[b] = found
    return out.astype(np.float32)


def reference_line(t0: float, laser: np.ndarray, d: np.ndarray, occ: np.ndarray,
                   cells: oc.CellPoints, frame: oc.GridFrame) -> float:
    res = frame.resolution_m
    p = laser + t0 * d
    row0, col0 = (int(v[0]) for v in frame.cell_of(p[None]))
    near = []
    for row in range(row0 - 1, row0 + 2):
        for col in range(col0 - 1, col0 + 2):
            if 0 <= row < frame.size_y and 0 <= col < frame.size_x and occ[row, col] == 100:
                k = row * frame.size_x + col
                near += [q - p for q in cells.points[cells.start[k]:cells.start[k + 1]]
                         if np.hypot(*(q - p)) <= res]
    if len(near) < 3:
        return t0
    pts = np.asarray(near)
    m = pts.mean(axis=0)
    w, v = np.linalg.eigh(np.cov(pts.T, bias=True))
    u = v[:, np.argmax(w)]
    den = d[0] * u[1] - d[1] * u[0]
    if abs(den) < 0.2 * np.hypot(*d):
        return t0
    t = (m[0] * u[1] - m[1] * u[0]) / den
    return t0 if abs(t) * np.hypot(*d) > res else t0 + t


# ------------------------------------------------------------------------------- a room
def room(rng: np.random.Generator, n_scans: int = 60, beams: int = 360, noise: float = 0.01,
         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A 6 m × 4 m room with a round pillar, scanned from a robot driving through it:
    (poses, ranges, directions, wall segments, circles)."""
    walls = np.array([[0, 0, 6, 0], [6, 0, 6, 4], [6, 4, 0, 4], [0, 4, 0, 0]], dtype=float)
    circles = np.array([[3.3, 2.7, 0.25]])
    xs = np.linspace(1.0, 5.0, n_scans)
    poses = np.column_stack([xs, 1.2 + 0.3 * np.sin(xs), 0.2 * np.cos(xs)])
    angles = -math.pi + np.arange(beams) * (2 * math.pi / beams) + 0.0123
    dirs = oc.beam_directions(angles, np.array([0.0, 0.0, 0.0, 1.0]))
    mount = (0.1, 0.0)
    origins = oc.laser_origins(poses, mount)
    ranges = np.stack([cast_rays(o, angles + yaw, walls, circles, 30.0)
                       for o, (_, _, yaw) in zip(origins, poses)])
    ranges = (ranges + rng.normal(0, noise, ranges.shape)).astype(np.float32)
    return poses, ranges, dirs, walls, circles


def build(poses: np.ndarray, ranges: np.ndarray, dirs: np.ndarray, max_range: float = 5.0,
          ) -> tuple[oc.GridFrame, np.ndarray, np.ndarray, np.ndarray, oc.CellPoints]:
    frame = oc.GridFrame.covering(-0.5, -0.5, 6.5, 4.5, 0.05)
    hits, passes = oc.accumulate_scans(frame, poses, ranges, dirs, (0.1, 0.0), max_range)
    occ = oc.classify(hits, passes, 0.25, 2)
    pts = oc.dedup_points(oc.hit_points(poses, ranges, dirs, (0.1, 0.0), max_range), frame,
                          0.01, occ)
    return frame, hits, passes, occ, oc.CellPoints.of(pts, frame)


# ------------------------------------------------------------------------------- tests
def test_grid_frame_lies_on_the_costmap_lattice() -> None:
    f = oc.GridFrame.covering(-1.03, 2.51, 3.0, 4.0, 0.05)
    assert round(f.origin_x_m / 0.05) * 0.05 == pytest.approx(f.origin_x_m)
    assert round(f.origin_y_m / 0.05) * 0.05 == pytest.approx(f.origin_y_m)
    assert f.origin_x_m < -1.03 and f.origin_x_m + f.size_x * 0.05 > 3.0
    row, col = f.cell_of(np.array([[-1.03, 2.51], [3.0, 4.0]]))
    assert (row >= 0).all() and (row < f.size_y).all() and (col < f.size_x).all()


def test_mapper_counts_equal_the_clipping_reference() -> None:
    rng = np.random.default_rng(4)
    poses, ranges, dirs, _, _ = room(rng, n_scans=6, beams=45)
    ranges[0, :5] = np.inf  # no return: passes up to max_range
    ranges[1, 3] = 7.5  # beyond max_range: passes only
    frame = oc.GridFrame.covering(-0.5, -0.5, 6.5, 4.5, 0.05)
    hits, passes = oc.accumulate_scans(frame, poses, ranges, dirs, (0.1, 0.0), 5.0)
    ref_hits, ref_passes = reference_counts(frame, poses, ranges, dirs, (0.1, 0.0), 5.0)
    assert np.array_equal(hits, ref_hits)
    assert np.array_equal(passes, ref_passes)
    assert hits.sum() == np.count_nonzero(np.isfinite(ranges) & (ranges <= 5.0))


def test_classify_follows_the_ratio_and_count_rule() -> None:
    hits = np.array([[0, 1, 3, 3, 1, 0]])
    passes = np.array([[0, 0, 9, 8, 9, 5]])
    occ = oc.classify(hits, passes, 0.25, 2)
    # unseen; hit once only (too little seen); 3/12 = 0.25 not above; 3/11 > 0.25; mostly
    # passed; passed only
    assert occ.tolist() == [[oc.UNKNOWN, oc.UNKNOWN, oc.FREE, oc.OCCUPIED, oc.FREE, oc.FREE]]


def test_returns_are_averaged_per_square_and_kept_in_occupied_cells() -> None:
    frame = oc.GridFrame(0.0, 0.0, 0.05, 4, 4)
    occ = np.full(frame.shape, oc.FREE, dtype=np.int8)
    occ[1, 2] = oc.OCCUPIED
    pts = np.array([[0.101, 0.051], [0.103, 0.053], [0.118, 0.052], [0.149, 0.099],
                    [0.01, 0.01]])  # the last in a free cell
    out = oc.dedup_points(pts, frame, 0.01, occ)
    assert out.dtype == np.float32
    np.testing.assert_allclose(out, [[0.102, 0.052], [0.118, 0.052], [0.149, 0.099]],
                               atol=1e-6)
    cells = oc.CellPoints.of(out, frame)
    k = 1 * frame.size_x + 2
    assert cells.start[k + 1] - cells.start[k] == 3 and cells.start[-1] == 3


def test_a_passer_by_is_not_a_wall_and_the_walls_are() -> None:
    rng = np.random.default_rng(1)
    poses, ranges, dirs, _, _ = room(rng, n_scans=60)
    # a person (0.3 m wide) stands beside the robot's way for 4 scans of 60
    origins = oc.laser_origins(poses, (0.1, 0.0))
    angles = np.arctan2(dirs[:, 1], dirs[:, 0])
    person = np.array([[4.6, 2.0, 0.15]])
    seen = []
    for n in range(10, 14):
        r = cast_rays(origins[n], angles + poses[n, 2], np.zeros((0, 4)), person, 30.0)
        ranges[n] = np.minimum(ranges[n], r.astype(np.float32))
        ok = np.isfinite(r)
        a = angles[ok] + poses[n, 2]
        seen.append(origins[n] + r[ok, None] * np.column_stack([np.cos(a), np.sin(a)]))
    frame, hits, _, occ, _ = build(poses, ranges, dirs)
    row, col = frame.cell_of(np.concatenate(seen))
    assert hits[row, col].min() > 0  # it was seen ...
    assert (occ[row, col] == oc.FREE).mean() > 0.95  # ... and passed through far more often
    row, col = frame.cell_of(np.array([[3.0, 0.01], [5.99, 2.0], [3.3, 2.7 - 0.26]]))
    assert (occ[row, col] == oc.OCCUPIED).all()
    row, col = frame.cell_of(np.array([[-0.3, 2.0], [3.3, 2.7]]))  # behind a wall, in the pillar
    assert (occ[row, col] == oc.UNKNOWN).all()


@pytest.mark.parametrize("seed", [0, 1])
def test_cast_equals_the_reference_and_the_true_geometry(seed: int) -> None:
    rng = np.random.default_rng(seed)
    poses, ranges, dirs, walls, circles = room(rng)
    frame, _, _, occ, cells = build(poses, ranges, dirs)
    dirs = dirs[::4]  # the cast need not use the mapping's beams
    for x, y, yaw in [(2.0, 1.5, 0.3), (4.2, 1.0, -2.0), (1.5, 2.5, 1.0)]:
        laser = oc.laser_origins(np.array([[x, y, yaw]]), (0.1, 0.0))[0]
        got = oc.cast_scan(laser[0], laser[1], yaw, dirs, occ, cells, frame, 0.1, 30.0, 0.01)
        want = reference_cast(laser, yaw, dirs, occ, cells, frame, 0.1, 30.0, 0.01)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-5)
        angles = np.arctan2(dirs[:, 1], dirs[:, 0])
        true = cast_rays(laser, angles + yaw, walls, circles, 30.0)
        a = angles + yaw
        row, col = frame.cell_of(laser + true[:, None] * np.column_stack([np.cos(a), np.sin(a)]))
        occupied = binary_dilation(occ == oc.OCCUPIED, np.ones((3, 3), dtype=bool))
        mapped = occupied[row, col]  # the true return lies in, or next to, an occupied cell
        err = np.abs(got - true)[mapped]
        assert mapped.mean() > 0.9 and np.isfinite(err).all()
        assert np.median(err) < 0.005 and np.mean(err < 0.02) > 0.95, np.sort(err)[-10:]


def test_cells_mode_stops_in_the_first_occupied_cell() -> None:
    frame = oc.GridFrame(0.0, 0.0, 0.05, 40, 3)
    occ = np.full(frame.shape, oc.FREE, dtype=np.int8)
    occ[1, 30] = oc.OCCUPIED
    occ[1, 10:15] = oc.UNKNOWN  # transparent
    cells = oc.CellPoints.of(np.zeros((0, 2)), frame)
    dirs = np.array([[1.0, 0.0], [-1.0, 0.0]])
    got = oc.cast_scan(0.025, 0.075, 0.0, dirs, occ, cells, frame, 0.01, 30.0, 0.01, "cells")
    assert got[0] == pytest.approx(30.5 * 0.05 - 0.025)
    assert got[1] == np.inf  # off the grid: no return
    # points mode: an occupied cell without returns does not stop the beam
    got = oc.cast_scan(0.025, 0.075, 0.0, dirs, occ, cells, frame, 0.01, 30.0, 0.01)
    assert got.tolist() == [np.inf, np.inf]


def test_a_return_nearer_than_range_min_is_no_return() -> None:
    frame = oc.GridFrame(0.0, 0.0, 0.05, 10, 10)
    occ = np.full(frame.shape, oc.FREE, dtype=np.int8)
    occ[5, 6] = oc.OCCUPIED
    pts = np.array([[0.3 + 0.001 * i, 0.27 + 0.002 * i] for i in range(10)])
    cells = oc.CellPoints.of(pts, frame)
    dirs = np.array([[1.0, 0.0]])
    far = oc.cast_scan(0.1, 0.275, 0.0, dirs, occ, cells, frame, 0.1, 30.0, 0.01)
    assert 0.19 < far[0] < 0.22
    near = oc.cast_scan(0.25, 0.275, 0.0, dirs, occ, cells, frame, 0.1, 30.0, 0.01)
    assert near[0] == np.inf


def reference_contact(x: float, y: float, yaw: float, polygon: np.ndarray, occ: np.ndarray,
                      cells: oc.CellPoints, frame: oc.GridFrame) -> tuple[bool, bool]:
    c, s = math.cos(yaw), math.sin(yaw)
    placed = np.column_stack([x + c * polygon[:, 0] - s * polygon[:, 1],
                              y + s * polygon[:, 0] + c * polygon[:, 1]])[None]
    row, col = frame.cell_of(cells.points)
    held = _inside(cells.points[None], placed)[0] & (occ[row, col] == oc.OCCUPIED)
    xs, ys = frame.centres()
    gx, gy = np.meshgrid(xs, ys)
    centres = np.stack([gx.ravel(), gy.ravel()], axis=1)
    covered = _inside(centres[None], placed)[0].reshape(frame.shape)
    bare = occ == oc.OCCUPIED
    bare_rows = np.diff(cells.start).reshape(frame.shape) == 0
    off = (placed[0, :, 0].min() < frame.origin_x_m or placed[0, :, 1].min() < frame.origin_y_m
           or placed[0, :, 0].max() >= frame.origin_x_m + frame.size_x * frame.resolution_m
           or placed[0, :, 1].max() >= frame.origin_y_m + frame.size_y * frame.resolution_m)
    collided = bool(held.any() or (covered & bare & bare_rows).any())
    return collided, bool((covered & (occ == oc.UNKNOWN)).any() or off)


def test_footprint_contact_equals_the_reference() -> None:
    rng = np.random.default_rng(2)
    poses, ranges, dirs, _, _ = room(rng)
    frame, _, _, occ, cells = build(poses, ranges, dirs)
    polygon = np.array([[-0.21, -0.165], [-0.21, 0.165], [0.21, 0.165], [0.21, -0.165]])
    seen = set()
    for _ in range(300):
        x, y, yaw = rng.uniform(-0.2, 6.2), rng.uniform(-0.2, 4.2), rng.uniform(-3.2, 3.2)
        got = oc.footprint_contact(x, y, yaw, polygon, occ, cells, frame)
        assert got == reference_contact(x, y, yaw, polygon, occ, cells, frame), (x, y, yaw)
        seen.add(got)
    assert seen == {(False, False), (True, False), (False, True), (True, True)}


def test_footprint_clearances_match_the_polygon_against_every_return() -> None:
    from vagn.sim.geometry import circle_clearance

    rng = np.random.default_rng(3)
    points = rng.uniform(-3, 3, (400, 2))
    frame = oc.GridFrame.covering(-4.0, -4.0, 4.0, 4.0, 0.05)
    occ = np.zeros(frame.shape, dtype=np.int8)
    row, col = frame.cell_of(points)
    occ[row, col] = oc.OCCUPIED
    cells = oc.CellPoints.of(points, frame)
    footprint = np.array([[-0.25, -0.2], [0.25, -0.2], [0.25, 0.2], [-0.25, 0.2]])
    poses = np.column_stack([rng.uniform(-2, 2, (50, 2)), rng.uniform(-np.pi, np.pi, 50)])
    got = oc.footprint_clearances(poses, footprint, occ, cells, frame, 1.0)
    circles = np.column_stack([points, np.zeros(len(points))])
    want = np.minimum(circle_clearance(poses, footprint, circles).min(axis=1), 1.0)
    np.testing.assert_allclose(got, want, atol=1e-12)
    assert (got < 0).any()  # returns inside some footprints
    near = oc.footprint_clearances(poses, footprint, occ, cells, frame, 0.05)
    np.testing.assert_allclose(near, np.minimum(want, 0.05), atol=1e-12)
    assert (near == 0.05).any()
    empty = np.zeros(frame.shape, dtype=np.int8)
    assert (oc.footprint_clearances(poses, footprint, empty, cells, frame, 0.7) == 0.7).all()
