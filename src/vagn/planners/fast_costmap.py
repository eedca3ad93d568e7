"""The closed loop's local costmap: `RollingObstacleLayer` with its hot loops compiled (numba).

Every scan updates the window (per ray clearing, then marking, then the footprint cleared) and
the distance of every cell to the nearest lethal one, from which the inflation follows; the
compiled versions give the same cells and the same float32 distances as the Python layer
(the tests compare them), in well under a millisecond instead of tens.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from vagn.planners.costmap import Grid
from vagn.planners.local_costmap import RollingObstacleLayer


class FastObstacleLayer(RollingObstacleLayer):
    """`RollingObstacleLayer` with its per-ray clearing and its distance transform compiled:
    the same lethal cells and the same float32 distances (tests compare the two), in well
    under a millisecond instead of tens."""

    def _clear_rays(self, grid: Grid, sensor: tuple[float, float, float],
                    pts: np.ndarray) -> None:
        start = grid.world_to_map(sensor[0], sensor[1])
        if start is None or len(pts) == 0:
            return
        _clear_rays(
            self.cells, grid.origin_x, grid.origin_y, grid.resolution, grid.size_x,
            grid.size_y, float(sensor[0]), float(sensor[1]), start[0], start[1],
            np.ascontiguousarray(pts[:, :2], dtype=np.float64), self.raytrace_cells,
        )

    def _distance(self, lethal: np.ndarray) -> np.ndarray:
        return np.sqrt(_squared_edt(lethal)).astype(np.float32)


@numba.njit(cache=True, nogil=True)
def _clear_rays(
    cells: np.ndarray, origin_x: float, origin_y: float, res: float, size_x: int, size_y: int,
    ox: float, oy: float, x0: int, y0: int, pts: np.ndarray, max_cells: int,
) -> None:  # pragma: no cover (compiled)
    """RollingObstacleLayer._clear_rays, operation for operation: each ray clipped to the
    window, then cleared along its Bresenham cells for at most `max_cells` major-axis steps."""
    end_x = origin_x + size_x * res
    end_y = origin_y + size_y * res
    for k in range(pts.shape[0]):
        wx = pts[k, 0]
        wy = pts[k, 1]
        a = wx - ox
        b = wy - oy
        if wx < origin_x:
            t = (origin_x - ox) / a
            wx = origin_x
            wy = oy + b * t
        if wy < origin_y:
            t = (origin_y - oy) / b
            wx = ox + a * t
            wy = origin_y
        if wx > end_x:
            t = (end_x - ox) / a
            wx = end_x - 0.001
            wy = oy + b * t
        if wy > end_y:
            t = (end_y - oy) / b
            wx = ox + a * t
            wy = end_y - 0.001
        if wx < origin_x or wy < origin_y:
            continue
        x1 = int((wx - origin_x) / res)
        y1 = int((wy - origin_y) / res)
        if x1 >= size_x or y1 >= size_y:
            continue
        dx = x1 - x0
        dy = y1 - y0
        dist = math.sqrt(float(dx * dx + dy * dy))  # = math.hypot for integers
        scale = 1.0 if dist == 0.0 else min(1.0, max_cells / dist)
        adx = abs(dx)
        ady = abs(dy)
        major = adx if adx >= ady else ady
        steps = int(scale * major)
        if steps > major:
            steps = major
        # the Bresenham walk of costmap.bresenham, its first steps + 1 cells
        inc = 1 if x1 >= x0 else -1
        jnc = 1 if y1 >= y0 else -1
        if adx >= ady:
            xinc1, yinc1, xinc2, yinc2 = 0, jnc, inc, 0
            den, num, numadd = adx, adx // 2, ady
        else:
            xinc1, yinc1, xinc2, yinc2 = inc, 0, 0, jnc
            den, num, numadd = ady, ady // 2, adx
        x = x0
        y = y0
        for _ in range(steps + 1):
            cells[y, x] = False
            num += numadd
            if num >= den:
                num -= den
                x += xinc1
                y += yinc1
            x += xinc2
            y += yinc2


@numba.njit(cache=True, nogil=True)
def _squared_edt(lethal: np.ndarray) -> np.ndarray:  # pragma: no cover (compiled)
    """The exact squared Euclidean distance (cells², float64) from every cell's centre to the
    nearest True cell's (Felzenszwalb–Huttenlocher); its square root is scipy's
    distance_transform_edt(~lethal). At least one cell must be True."""
    ny, nx = lethal.shape
    big = np.inf
    g = np.empty((ny, nx))
    for x in range(nx):  # along each column: the distance to the nearest True cell
        last = -1
        for y in range(ny):
            if lethal[y, x]:
                last = y
            g[y, x] = big if last < 0 else float(y - last)
        last = -1
        for y in range(ny - 1, -1, -1):
            if lethal[y, x]:
                last = y
            if last >= 0:
                d = float(last - y)
                if d < g[y, x]:
                    g[y, x] = d
    out = np.empty((ny, nx))
    v = np.empty(nx, dtype=np.int64)
    z = np.empty(nx + 1)
    for y in range(ny):  # along each row: the lower envelope of the parabolas (q − v)² + g_v²
        k = -1
        for q in range(nx):
            gq = g[y, q]
            if gq == big:
                continue
            fq = gq * gq
            while k >= 0:
                p = v[k]
                gp = g[y, p]
                s = ((fq + q * q) - (gp * gp + p * p)) / (2.0 * (q - p))
                if s <= z[k]:
                    k -= 1
                else:
                    break
            k += 1
            v[k] = q
            z[k] = -np.inf if k == 0 else s
            z[k + 1] = np.inf
        j = 0
        for q in range(nx):
            while z[j + 1] < q:
                j += 1
            p = v[j]
            gp = g[y, p]
            out[y, q] = float((q - p) * (q - p)) + gp * gp
    return out


def sweep_blocked(cells: np.ndarray, grid: Grid, x: float, y: float, start_rad: float,
                  sweep_rad: float, granularity_rad: float, footprint: np.ndarray) -> bool:
    """Whether the footprint, turned in place at (x, y) from `start_rad` through `sweep_rad`
    in steps of `granularity_rad` (the angle accumulated as a running sum, checked while it is
    below `sweep_rad`), ever lies on a lethal cell or off the map: rotate_recovery's check,
    CostmapModel::footprintCost < 0 on the master grid (the outline only, as with zero
    inscribed and circumscribed radii: the centre or a vertex off the map, or an outline cell
    lethal; no unknown cells, since the Jackal's costmap does not track them)."""
    return bool(_sweep_blocked(
        cells, grid.origin_x, grid.origin_y, grid.resolution, grid.size_x, grid.size_y,
        float(x), float(y), float(start_rad), float(sweep_rad), float(granularity_rad),
        np.ascontiguousarray(footprint, dtype=np.float64),
    ))


@numba.njit(cache=True, nogil=True)
def _to_cell(wx: float, wy: float, ox: float, oy: float, res: float, nx: int,
             ny: int) -> tuple[int, int]:  # pragma: no cover (compiled)
    """Costmap2D::worldToMap; (-1, -1) off the map."""
    if wx < ox or wy < oy:
        return -1, -1
    mx = int((wx - ox) / res)
    my = int((wy - oy) / res)
    if mx < nx and my < ny:
        return mx, my
    return -1, -1


@numba.njit(cache=True, nogil=True)
def _line_blocked(cells: np.ndarray, x0: int, y0: int, x1: int,
                  y1: int) -> bool:  # pragma: no cover (compiled)
    """CostmapModel::lineCost < 0 along LineIterator's cells (costmap.bresenham)."""
    dx = abs(x1 - x0)
    dy = abs(y1 - y0)
    xinc1 = xinc2 = 1 if x1 >= x0 else -1
    yinc1 = yinc2 = 1 if y1 >= y0 else -1
    if dx >= dy:
        xinc1 = 0
        yinc2 = 0
        den, num, numadd, n = dx, dx // 2, dy, dx
    else:
        xinc2 = 0
        yinc1 = 0
        den, num, numadd, n = dy, dy // 2, dx, dy
    x = x0
    y = y0
    for _ in range(n + 1):
        if cells[y, x]:
            return True
        num += numadd
        if num >= den:
            num -= den
            x += xinc1
            y += yinc1
        x += xinc2
        y += yinc2
    return False


@numba.njit(cache=True, nogil=True)
def _sweep_blocked(cells: np.ndarray, ox: float, oy: float, res: float, nx: int, ny: int,
                   x: float, y: float, start: float, sweep: float, gran: float,
                   fp: np.ndarray) -> bool:  # pragma: no cover (compiled)
    if _to_cell(x, y, ox, oy, res, nx, ny)[0] < 0:
        return True
    n = fp.shape[0]
    vx = np.empty(n, dtype=np.int64)
    vy = np.empty(n, dtype=np.int64)
    angle = 0.0
    while angle < sweep:
        theta = start + angle
        c = math.cos(theta)
        s = math.sin(theta)
        for i in range(n):
            mx, my = _to_cell(x + (fp[i, 0] * c - fp[i, 1] * s),
                              y + (fp[i, 0] * s + fp[i, 1] * c), ox, oy, res, nx, ny)
            if mx < 0:
                return True
            vx[i] = mx
            vy[i] = my
        for i in range(n):
            j = (i + 1) % n
            if _line_blocked(cells, vx[i], vy[i], vx[j], vy[j]):
                return True
        angle += gran
    return False
