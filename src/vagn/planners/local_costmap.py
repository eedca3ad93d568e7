"""move_base's local costmap, step by step, as the planner saw it during the demonstration.

costmap_2d with a rolling window in the odometry frame: the window follows the robot in whole
cells; an obstacle layer accumulates the scans (per update: every ray clears its cells up to
raytrace_range first, then every return nearer than obstacle_range marks its cell lethal; the
footprint's cells are cleared); the inflation layer then runs over the window. Inflation depends
on the tuned inflation_radius, so what is stored per step is what does not: the window, its
lethal cells and every cell's distance to the nearest one (scipy's exact Euclidean transform).
`single_scan=True` rebuilds the window from the latest scan alone (not what ROS does).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import distance_transform_edt

from vagn.planners.costmap import Grid, bresenham


@dataclass(frozen=True)
class ObstacleWindow:
    """The parameter-independent local costmap of one step."""

    grid: Grid
    lethal: np.ndarray  #: bool [my, mx]
    #: float32 [my, mx]: centre-to-centre distance to the nearest lethal cell (inf: none)
    distance_cells: np.ndarray


class RollingObstacleLayer:
    """costmap_2d's rolling window + obstacle layer, updated with one scan per step."""

    def __init__(
        self,
        width_m: float,
        height_m: float,
        resolution_m: float,
        obstacle_range_m: float = 2.5,
        raytrace_range_m: float = 3.0,
        min_obstacle_height_m: float = 0.0,
        max_obstacle_height_m: float = 2.0,
        single_scan: bool = False,
    ) -> None:
        self.res = resolution_m
        self.size_x = int(width_m / resolution_m)
        self.size_y = int(height_m / resolution_m)
        self.obstacle_range = obstacle_range_m
        self.raytrace_cells = max(0, math.ceil(raytrace_range_m / resolution_m))
        self.min_z, self.max_z = min_obstacle_height_m, max_obstacle_height_m
        self.single_scan = single_scan
        self.origin_x = 0.0  # costmap_2d starts at (0, 0) and then shifts in whole cells
        self.origin_y = 0.0
        self.cells = np.zeros((self.size_y, self.size_x), dtype=bool)

    @property
    def grid(self) -> Grid:
        return Grid(self.size_x, self.size_y, self.res, self.origin_x, self.origin_y)

    def _follow(self, robot_x: float, robot_y: float) -> None:
        """Costmap2D::updateOrigin: shift by whole cells toward robot − size/2, keeping the overlap."""
        target_x = robot_x - self.size_x * self.res / 2.0
        target_y = robot_y - self.size_y * self.res / 2.0
        sx = int((target_x - self.origin_x) / self.res)
        sy = int((target_y - self.origin_y) / self.res)
        if sx == 0 and sy == 0:
            return
        old = self.cells
        new = np.zeros_like(old)
        ys, yd = _overlap(sy, self.size_y)
        xs, xd = _overlap(sx, self.size_x)
        if ys is not None and xs is not None and yd is not None and xd is not None:
            new[yd, xd] = old[ys, xs]
        self.cells = new
        self.origin_x += sx * self.res
        self.origin_y += sy * self.res

    def update(
        self,
        robot_pose: tuple[float, float, float],
        sensor_xyz: tuple[float, float, float],
        points_xyz: np.ndarray,
        footprint: np.ndarray,
    ) -> ObstacleWindow:
        """One costmap update from a scan's points (K×3, odometry frame) seen from `sensor_xyz`."""
        self._follow(robot_pose[0], robot_pose[1])
        if self.single_scan:
            self.cells[:] = False
        grid = self.grid
        pts = points_xyz[(points_xyz[:, 2] >= self.min_z) & (points_xyz[:, 2] <= self.max_z)]
        self._clear_rays(grid, sensor_xyz, pts)
        self._mark(grid, sensor_xyz, pts)
        self._clear_footprint(grid, robot_pose, footprint)
        return self.window()

    def clear_area(self, x: float, y: float, reset_distance_m: float, invert: bool = False) -> int:
        """costmap_2d's CostmapLayer::clearArea as ClearCostmapRecovery::clearMap calls it: the
        square of side `reset_distance_m` centred on (x, y) is kept and every other cell of the
        window is cleared (`invert`: the square's inside is cleared instead). The square's
        corners go to cells with worldToMapNoBounds (truncation toward zero, no bounds) and a
        cell is inside when start < cell < end on both axes (strictly: the corner cells' rows
        and columns count as outside). A cleared cell becomes NO_INFORMATION in the layer, which
        the master grid (no unknown-space tracking, the Jackal's) takes as free: here, not
        lethal. The number of lethal cells cleared."""
        sx_w = x - reset_distance_m / 2.0
        sy_w = y - reset_distance_m / 2.0
        ex_w, ey_w = sx_w + reset_distance_m, sy_w + reset_distance_m
        start_x, start_y = (int((v - o) / self.res) for v, o in
                            ((sx_w, self.origin_x), (sy_w, self.origin_y)))
        end_x, end_y = (int((v - o) / self.res) for v, o in
                        ((ex_w, self.origin_x), (ey_w, self.origin_y)))
        cols = np.arange(self.size_x)
        rows = np.arange(self.size_y)
        inside = (((rows > start_y) & (rows < end_y))[:, None]
                  & ((cols > start_x) & (cols < end_x))[None, :])
        clear = inside if invert else ~inside
        cleared = int(np.count_nonzero(self.cells & clear))
        self.cells[clear] = False
        return cleared

    def window(self) -> ObstacleWindow:
        """The window as it stands (its lethal cells and their distances), e.g. after a clear;
        the inflation follows from the distances, so it is recomputed with them."""
        lethal = self.cells.copy()
        if lethal.any():
            distance = self._distance(lethal)
        else:
            distance = np.full(lethal.shape, np.inf, dtype=np.float32)
        return ObstacleWindow(self.grid, lethal, distance)

    def _distance(self, lethal: np.ndarray) -> np.ndarray:
        """float32 distance (cells) from every cell to the nearest lethal one."""
        return distance_transform_edt(~lethal).astype(np.float32)

    def _clear_rays(self, grid: Grid, sensor: tuple[float, float, float], pts: np.ndarray) -> None:
        """ObstacleLayer::raytraceFreespace: rays clipped to the window, cleared with
        Costmap2D::raytraceLine for at most ceil(raytrace_range/res) cells along the major axis."""
        ox, oy = sensor[0], sensor[1]
        start = grid.world_to_map(ox, oy)
        if start is None or len(pts) == 0:
            return
        x0, y0 = start
        end_x = grid.origin_x + grid.size_x * grid.resolution
        end_y = grid.origin_y + grid.size_y * grid.resolution
        for wx, wy in pts[:, :2]:
            wx, wy = float(wx), float(wy)
            a, b = wx - ox, wy - oy
            if wx < grid.origin_x:
                t = (grid.origin_x - ox) / a
                wx, wy = grid.origin_x, oy + b * t
            if wy < grid.origin_y:
                t = (grid.origin_y - oy) / b
                wx, wy = ox + a * t, grid.origin_y
            if wx > end_x:
                t = (end_x - ox) / a
                wx, wy = end_x - 0.001, oy + b * t
            if wy > end_y:
                t = (end_y - oy) / b
                wx, wy = ox + a * t, end_y - 0.001
            cell = grid.world_to_map(wx, wy)
            if cell is None:
                continue
            for cx, cy in _raytrace(x0, y0, cell[0], cell[1], self.raytrace_cells):
                self.cells[cy, cx] = False

    def _mark(self, grid: Grid, sensor: tuple[float, float, float], pts: np.ndarray) -> None:
        d2 = ((pts - np.asarray(sensor)) ** 2).sum(axis=1)
        near = pts[d2 < self.obstacle_range**2]
        mx, my, ok = grid.world_to_map_many(near[:, 0], near[:, 1])
        self.cells[my[ok], mx[ok]] = True

    def _clear_footprint(
        self, grid: Grid, pose: tuple[float, float, float], footprint: np.ndarray
    ) -> None:
        """Costmap2D::setConvexPolygonCost(footprint, FREE): outline plus full column fill."""
        c, s = math.cos(pose[2]), math.sin(pose[2])
        verts = []
        for fx, fy in footprint:
            cell = grid.world_to_map(pose[0] + fx * c - fy * s, pose[1] + fx * s + fy * c)
            if cell is None:
                return
            verts.append(cell)
        outline: list[tuple[int, int]] = []
        for i in range(len(verts)):
            (ax, ay), (bx, by) = verts[i], verts[(i + 1) % len(verts)]
            outline.extend(_raytrace(ax, ay, bx, by, 10**9))
        columns: dict[int, tuple[int, int]] = {}
        for cx, cy in outline:
            lo, hi = columns.get(cx, (cy, cy))
            columns[cx] = (min(lo, cy), max(hi, cy))
        for cx, (lo, hi) in columns.items():
            self.cells[lo : hi + 1, cx] = False


def _overlap(shift: int, size: int) -> tuple[slice | None, slice | None]:
    """Source and destination slices of the cells kept when the window moves by `shift`."""
    if abs(shift) >= size:
        return None, None
    if shift >= 0:
        return slice(shift, size), slice(0, size - shift)
    return slice(0, size + shift), slice(-shift, size)


def _raytrace(x0: int, y0: int, x1: int, y1: int, max_cells: int) -> list[tuple[int, int]]:
    """Costmap2D::raytraceLine's cells: the start cell, then along the major axis at most
    `max_cells` steps (scaled by the line's length), the last reached cell included."""
    dx, dy = x1 - x0, y1 - y0
    dist = math.hypot(dx, dy)
    scale = 1.0 if dist == 0.0 else min(1.0, max_cells / dist)
    major = max(abs(dx), abs(dy))
    steps = min(int(scale * major), major)
    if steps >= major:
        return bresenham(x0, y0, x1, y1)
    return bresenham(x0, y0, x1, y1)[: steps + 1]
