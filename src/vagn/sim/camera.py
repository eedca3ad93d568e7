"""The simulated forward camera: a numpy-vectorized pinhole renderer of a `Course`.

This module owns what the simulated world *looks like*: the sky, the textured ground (grass and
cement), the orange (hostile) and blue (nonhostile) bins, the walls, and the per-run lighting and
pixel noise. The world's appearance is a fixed function of world position (textures come from a
fixed seed), so every run sees the same world; only `Lighting` and the pixel noise vary.

How a frame is rendered, and why it is fast enough for a closed loop:

* The camera has no roll and a fixed height and pitch, so everything about a pixel's ray in the
  robot's frame (its azimuth, its rise per horizontal metre, where it meets the ground, how big
  its ground footprint is) is precomputed once. A pose only rotates and shifts that.
* Ground: the precomputed ground points are moved to the pose, the terrain is looked up in a
  padded 5 cm raster and the colour in a mip-mapped, tiling texture (1 cm texels at level 0); the
  mip level of each pixel follows its (pose-independent) footprint, so distant grass averages
  instead of sparkling.
* Bins and walls are vertical, so whether a ray meets one depends on its azimuth in the ground
  plane. Each frame casts `AZIMUTH_OVERSAMPLE` 2-D rays per image column against the circles
  and segments, sorts the hits by distance, and then each pixel only compares the heights of
  the nearest few hits on its azimuth with its own ray's height there: nearest-hit occlusion
  without a per-pixel loop over objects.

Colours (before lighting) are the module constants below, so other code can recognize bins:
`HOSTILE_RGB` (orange), `NONHOSTILE_RGB` (blue), `WALL_RGB`; sides are shaded by
`AMBIENT`…1.0 (Lambert against the sun's azimuth) and by `BASE_SHADE`…1.0 (darker at the foot),
tops by `TOP_SHADE`. The frame is then multiplied by `Lighting.gain` · `Lighting.tint` and gets
N(0, noise_std²) per channel when an rng is given. The sky is light blue too, but far less
saturated than a nonhostile bin (B/R about 1.16 at the horizon, 1.45 at the default camera's top
row, against 7 for the bin).

Conventions: the pose is (x_m, y_m, yaw_rad) of base_link in the map frame; the camera sits at
`mount_xyz_m` in base_link, looks along base_link +x pitched down by `pitch_rad`, has no roll;
image row 0 is the top and column 0 the robot's left; pixels are square, `hfov_rad` spans the
width.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple

import cv2
import numpy as np
from scipy.special import ndtri

from vagn.config import CameraConfig
from vagn.sim.course import TERRAIN_TYPES, Course

HOSTILE_RGB = (235.0, 120.0, 25.0)  #: hostile bins (orange)
NONHOSTILE_RGB = (30.0, 80.0, 210.0)  #: nonhostile bins (blue)
WALL_RGB = (150.0, 144.0, 134.0)  #: painted plywood walls (warm grey)
GRASS_RGB = (66.0, 124.0, 40.0)  #: the mean of the lush grass texture
GRASS_DRY_RGB = (122.0, 136.0, 58.0)  #: what dry patches of grass drift towards
CEMENT_RGB = (178.0, 176.0, 170.0)  #: the mean of the cement texture
SKY_HORIZON_RGB = (208.0, 225.0, 242.0)
SKY_ZENITH_RGB = (105.0, 155.0, 228.0)
SKY_GRADIENT_RAD = 0.9  #: elevation at which the sky reaches its zenith colour

AMBIENT = 0.6  #: the shade of a side facing away from the sun
BASE_SHADE = 0.82  #: the shade at the foot of a bin or wall (ambient occlusion), 1.0 at the top
TOP_SHADE = 0.55  #: a bin's top disc (seen only from above the bin), relative to its colour
NEUTRAL_SUN_AZIMUTH_RAD = 0.75 * math.pi  #: `Lighting.neutral`'s sun (map frame)

TEXTURE_SEED = 20_240_611  #: fixed: the world must look the same in every run
TEXEL_M = 0.01  #: ground texel at mip level 0
TILE_TEXELS = 256  #: a texture tile is 2.56 m square and tiles seamlessly
MIN_TILE_TEXELS = 4  #: the coarsest mip level (64 cm texels)
CEMENT_SLAB_TEXELS = 128  #: 1.28 m slabs with faint seams
TERRAIN_RESOLUTION_M = 0.05
WALL_PANEL_M = 1.22  #: plywood panels along a wall, each shaded a little differently
AZIMUTH_OVERSAMPLE = 2  #: 2-D rays per image column: bin/wall edges step at 1/2 pixel
MAX_LAYERS = 12  #: the most hits per azimuth a pixel looks through (short bins, then walls)
MAX_GROUND_M = 1.0e4  #: rays that meet the ground farther than this are clamped there
_NO_HIT_M = 1.0e6  #: "no hit" on an azimuth: farther than any ground point
#: keeps texel coordinates positive (so truncation is floor) down to x, y = -655 m; a multiple
#: of every tile size, so it does not shift the texture
_TEXEL_OFFSET = 65536


@dataclass(frozen=True)
class Lighting:
    """Per-run illumination: a brightness gain, a colour tint and the sun's azimuth."""

    gain: float  #: overall brightness multiplier
    tint: tuple[float, float, float]  #: per-channel RGB multipliers (colour temperature)
    sun_azimuth_rad: float  #: map-frame direction towards the sun, for shading bins and walls

    @classmethod
    def neutral(cls) -> Lighting:
        """Unit gain, no tint, the sun at `NEUTRAL_SUN_AZIMUTH_RAD`."""
        return cls(gain=1.0, tint=(1.0, 1.0, 1.0), sun_azimuth_rad=NEUTRAL_SUN_AZIMUTH_RAD)

    @classmethod
    def draw(cls, rng: np.random.Generator, variation: float) -> Lighting:
        """A random lighting: gain in 1 ± `variation`, each tint channel in 1 ± `variation`/3,
        the sun anywhere around."""
        if not 0.0 <= variation < 1.0:
            raise ValueError(f"lighting variation must be in [0, 1), got {variation}")
        gain = 1.0 + float(rng.uniform(-variation, variation))
        tint = 1.0 + rng.uniform(-variation / 3.0, variation / 3.0, size=3)
        sun = float(rng.uniform(0.0, 2.0 * math.pi))
        return cls(gain=gain, tint=(float(tint[0]), float(tint[1]), float(tint[2])),
                   sun_azimuth_rad=sun)


@dataclass(frozen=True)
class _Ground:
    """Per ground pixel (image rows below the horizon, in raster order), pose-independent."""

    start: int  #: flat index of the first ground pixel; every later pixel is ground
    gx_m: np.ndarray  #: ground point relative to the camera, robot axes (forward)
    gy_m: np.ndarray  #: (left)
    inv_texel: np.ndarray  #: 1 / texel size (1/m) of the pixel's mip level
    tile_mask: np.ndarray  #: tile size - 1 at that level (tiles are powers of two)
    tile_n: np.ndarray  #: tile size at that level
    level_base: np.ndarray  #: offset of that level (terrain 0) in the packed texture
    terrain_stride: np.ndarray  #: texels per terrain at that level (tile size squared)


class _Layers(NamedTuple):
    """The sorted hits of one frame's 2-D cast, layer-major: [l, a] is the l-th nearest hit on
    azimuth bin a (L × N_az; colours L × N_az × 4, RGB + pad)."""

    lo: np.ndarray  #: a pixel's ray hits iff lo < slope <= hi (lo: the ground is farther)
    hi: np.ndarray
    hi_side: np.ndarray  #: above this slope (and up to hi) the ray meets the bin's top disc
    col0: np.ndarray  #: side colour = col0 + slope·col1 (darker towards the foot)
    col1: np.ndarray
    top_col: np.ndarray | None  #: the top disc's colour; None when no top can be seen


class Camera:
    """Renders RGB frames of a course from a robot pose, as the camera in `CameraConfig` sees it."""

    def __init__(
        self, course: Course, camera: CameraConfig, image_size: tuple[int, int] | None = None
    ) -> None:
        h_px, w_px = image_size if image_size is not None else camera.image_size
        if h_px < 1 or w_px < 1:
            raise ValueError(f"image size must be positive, got {(h_px, w_px)}")
        if not 0.0 < camera.hfov_rad < math.pi:
            raise ValueError(f"hfov_rad must be in (0, pi), got {camera.hfov_rad}")
        self._size = (int(h_px), int(w_px))
        self._mount_xyz_m = tuple(float(v) for v in camera.mount_xyz_m)
        self._height_m = self._mount_xyz_m[2]
        if self._height_m <= 0.0:
            raise ValueError("the camera must be mounted above the ground (mount_xyz_m[2] > 0)")
        self._noise_std = float(camera.noise_std)

        # Pinhole rays through pixel centres; the image spans hfov across its width, square px.
        focal_px = (w_px / 2.0) / math.tan(camera.hfov_rad / 2.0)
        u = np.arange(w_px, dtype=np.float64)
        v = np.arange(h_px, dtype=np.float64)
        self._focal_px = focal_px
        self._pitch_rad = float(camera.pitch_rad)
        dx, dy, dz = self._rays(u[None, :], v[:, None])
        horiz = np.maximum(np.hypot(dx, dy), 1e-12)
        azimuth_rad = np.arctan2(dy, dx)
        slope = dz / horiz  # rise per horizontal metre along the ray
        n_px = h_px * w_px

        # Sky: a vertical gradient by the ray's elevation.
        elev = np.clip(np.arctan(slope) / SKY_GRADIENT_RAD, 0.0, 1.0)[..., None]
        sky = (1.0 - elev) * np.asarray(SKY_HORIZON_RGB) + elev * np.asarray(SKY_ZENITH_RGB)
        self._sky = np.zeros((n_px, 4), dtype=np.float32)
        self._sky[:, :3] = sky.reshape(n_px, 3)

        # Ground: rows whose rays point down (no roll, so that is a whole block of rows).
        down_rows = np.flatnonzero(dz[:, 0] < 0.0)
        first_row = int(down_rows[0]) if down_rows.size else h_px
        rho_ground_m = np.minimum(self._height_m / -slope[first_row:], MAX_GROUND_M)
        self._ground = self._ground_pixels(first_row, w_px, azimuth_rad[first_row:], rho_ground_m)

        # Azimuth bins for the 2-D cast against bins and walls.
        az_min, az_max = float(azimuth_rad.min()), float(azimuth_rad.max())
        n_az = AZIMUTH_OVERSAMPLE * w_px
        step = max(az_max - az_min, 1e-9) / n_az
        centres = az_min + (np.arange(n_az) + 0.5) * step
        self._az_dirs = np.stack([np.cos(centres), np.sin(centres)], axis=1)
        half_fov_rad = max(abs(az_min), abs(az_max))
        self._half_fov_cos_sin = (math.cos(half_fov_rad), math.sin(half_fov_rad))
        # The wedge test needs a convex wedge; a view this wide is culled only behind.
        self._cull_sides = half_fov_rad < 0.5 * math.pi - 1e-3
        az_bin = np.clip(((azimuth_rad - az_min) / step).astype(np.int64), 0, n_az - 1)
        self._az_bin = az_bin.reshape(n_px).astype(np.intp)
        self._slope = slope.reshape(n_px).astype(np.float32)
        self._pixel_index = np.arange(n_px, dtype=np.intp)

        # Course geometry, as arrays.
        self._circles = np.asarray(course.circles, dtype=np.float64).reshape(-1, 3)
        self._circles_xy = self._circles[:, :2].T  # 2 × K
        self._bin_heights_m = np.asarray(course.obstacle_heights_m, dtype=np.float64)
        hostile = np.asarray(course.hostile, dtype=bool)
        self._bin_rgb = np.where(
            hostile[:, None], (*HOSTILE_RGB, 0.0), (*NONHOSTILE_RGB, 0.0)
        ).reshape(-1, 4)
        self._segments = np.asarray(course.wall_segments, dtype=np.float64).reshape(-1, 4)
        self._wall_height_m = float(course.wall_height_m)
        seg_len = np.hypot(self._segments[:, 2] - self._segments[:, 0],
                           self._segments[:, 3] - self._segments[:, 1])
        keep = seg_len > 1e-9
        self._segments, self._seg_len_m = self._segments[keep], seg_len[keep]
        # A bin's top can only be seen from above it.
        self._tops_visible = bool(len(self._circles)) and self._height_m > float(
            self._bin_heights_m.min()
        )
        self._wall_rgb = np.asarray((*WALL_RGB, 0.0))
        self._panel_shade = 1.0 + 0.07 * np.random.default_rng(TEXTURE_SEED + 1).uniform(
            -1.0, 1.0, 257
        )
        self._wall_salt = 31 * np.arange(len(self._segments))  # panels differ between walls

        # Terrain: a raster padded with the default terrain, so that clipping an index that
        # falls outside the course lands on the default terrain.
        grid, (x0_m, y0_m) = course.terrain_raster(TERRAIN_RESOLUTION_M)
        default = TERRAIN_TYPES.index(course.default_terrain)
        padded = np.pad(grid.astype(np.intp), 1, constant_values=default)
        self._terrain = padded.ravel()
        self._terrain_shape = padded.shape
        self._terrain_origin_m = (x0_m - TERRAIN_RESOLUTION_M, y0_m - TERRAIN_RESOLUTION_M)
        self._texture = _ground_texture()

    # ------------------------------------------------------------------ public
    @property
    def image_size(self) -> tuple[int, int]:
        """(H, W) of the rendered frames."""
        return self._size

    def render(
        self,
        pose_xyyaw: np.ndarray | tuple[float, float, float],
        lighting: Lighting | None = None,
        rng: np.random.Generator | None = None,
    ) -> np.ndarray:
        """The H×W×3 uint8 RGB frame seen from robot pose (x_m, y_m, yaw_rad) in the map frame,
        under `lighting` (neutral when None), with Gaussian pixel noise of the configured std
        drawn from `rng` (none when `rng` is None)."""
        x_m, y_m, yaw_rad = (float(v) for v in np.asarray(pose_xyyaw, dtype=np.float64)[:3])
        light = lighting if lighting is not None else Lighting.neutral()
        cos_yaw, sin_yaw = math.cos(yaw_rad), math.sin(yaw_rad)
        mx, my, _ = self._mount_xyz_m
        cam_x = x_m + cos_yaw * mx - sin_yaw * my
        cam_y = y_m + sin_yaw * mx + cos_yaw * my

        h_px, w_px = self._size
        n_px = h_px * w_px
        # RGB plus a pad channel: 16-byte rows let bins and walls be scattered as one item.
        img = np.empty((n_px, 4), dtype=np.float32)
        start = self._ground.start
        img[:start] = self._sky[:start]
        self._ground_colours(img[start:], cam_x, cam_y, cos_yaw, sin_yaw)
        self._draw_objects(img, cam_x, cam_y, cos_yaw, sin_yaw, light.sun_azimuth_rad)

        # Whole image rows from here on: numpy is slow on 4-element inner loops and strided
        # views, so the per-channel gain is tiled along a row.
        rows = img.reshape(h_px, w_px * 4)
        gain = np.asarray((*light.tint, 0.0), dtype=np.float32) * np.float32(light.gain)
        rows *= np.tile(gain, w_px)
        if rng is not None and self._noise_std > 0.0:
            # Standard normals by inverse-CDF lookup of raw 16-bit uniforms (four per 64-bit
            # draw, one per channel incl. the pad): ~8× faster than rng.standard_normal, and
            # exact to far below one grey level.
            bits = rng.bit_generator.random_raw(n_px).view(np.uint16).reshape(h_px, w_px * 4)
            noise = _normal_table().take(bits)
            noise *= np.float32(self._noise_std)
            rows += noise
        np.clip(rows, 0.0, 255.0, out=rows)
        rgba = rows.astype(np.uint8).reshape(h_px, w_px, 4)
        return np.asarray(cv2.cvtColor(rgba, cv2.COLOR_RGBA2RGB))

    # ------------------------------------------------------------------ precomputation
    def _rays(self, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Ray directions (forward, left, up) in the robot's axes through image points (u, v),
        before normalization: the camera ray (1, left, up), pitched down by pitch_rad."""
        h_px, w_px = self._size
        cy_px, cx_px = (h_px - 1) / 2.0, (w_px - 1) / 2.0
        left = (cx_px - u) / self._focal_px
        up = (cy_px - v) / self._focal_px
        cp, sp = math.cos(self._pitch_rad), math.sin(self._pitch_rad)
        dx = cp + sp * up
        dz = -sp + cp * up
        shape = np.broadcast_shapes(np.shape(u), np.shape(v))
        return (np.broadcast_to(dx, shape), np.broadcast_to(left, shape),
                np.broadcast_to(dz, shape))

    def _ground_point(self, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Where rays through (u, v) meet the ground, relative to the camera (robot axes);
        far away (clamped) for rays that do not point down."""
        dx, dy, dz = self._rays(u, v)
        horiz = np.maximum(np.hypot(dx, dy), 1e-12)
        with np.errstate(divide="ignore"):
            rho_m = np.where(dz < 0.0, self._height_m * horiz / np.where(dz < 0.0, -dz, 1.0),
                             MAX_GROUND_M)
        scale = np.minimum(rho_m, MAX_GROUND_M) / horiz
        return scale * dx, scale * dy

    def _ground_pixels(
        self, first_row: int, w_px: int, azimuth_rad: np.ndarray, rho_ground_m: np.ndarray
    ) -> _Ground:
        """Pose-independent lookups for the ground rows (from `first_row` down), given each
        pixel's azimuth and ground distance there."""
        h_px = self._size[0]
        rows = np.arange(first_row, h_px, dtype=np.float64)[:, None]
        cols = np.arange(w_px, dtype=np.float64)[None, :]
        gx = rho_ground_m * np.cos(azimuth_rad)
        gy = rho_ground_m * np.sin(azimuth_rad)
        # The pixel's ground footprint picks the mip level. Far pixels are long and thin on the
        # ground; the geometric mean of the two sides trades a little aliasing along the view
        # for texels that are not many pixels wide.
        ax, ay = self._ground_point(cols - 0.5, rows)
        bx, by = self._ground_point(cols + 0.5, rows)
        cx, cy = self._ground_point(cols, rows - 0.5)
        ex, ey = self._ground_point(cols, rows + 0.5)
        footprint_m = np.sqrt(np.hypot(bx - ax, by - ay) * np.hypot(ex - cx, ey - cy))
        n_levels = int(math.log2(TILE_TEXELS // MIN_TILE_TEXELS)) + 1
        with np.errstate(divide="ignore", invalid="ignore"):
            level = np.rint(np.log2(np.maximum(footprint_m, 1e-9) / TEXEL_M))
        level = np.clip(np.nan_to_num(level, nan=n_levels - 1), 0, n_levels - 1).astype(np.int32)
        tile_n = (TILE_TEXELS >> level).astype(np.intp)
        n_terrains = len(TERRAIN_TYPES)
        sizes = [(TILE_TEXELS >> lv) ** 2 * n_terrains for lv in range(n_levels)]
        bases = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.intp)
        return _Ground(
            start=first_row * w_px,
            gx_m=gx.ravel().astype(np.float32),
            gy_m=gy.ravel().astype(np.float32),
            inv_texel=(1.0 / (TEXEL_M * 2.0 ** level)).ravel().astype(np.float32),
            tile_mask=(tile_n - 1).ravel(),
            tile_n=tile_n.ravel(),
            level_base=bases[level].ravel(),
            terrain_stride=(tile_n * tile_n).ravel(),
        )

    # ------------------------------------------------------------------ per frame
    def _ground_colours(
        self, out: np.ndarray, cam_x: float, cam_y: float, cos_yaw: float, sin_yaw: float
    ) -> None:
        """Write the ground's texture colour for every ground pixel into `out` (n × 4)."""
        g = self._ground
        wx = g.gx_m * np.float32(cos_yaw)
        wx -= g.gy_m * np.float32(sin_yaw)
        wx += np.float32(cam_x)
        wy = g.gx_m * np.float32(sin_yaw)
        wy += g.gy_m * np.float32(cos_yaw)
        wy += np.float32(cam_y)
        ox_m, oy_m = self._terrain_origin_m
        ny, nx = self._terrain_shape
        inv_res = np.float32(1.0 / TERRAIN_RESOLUTION_M)
        ix = ((wx - np.float32(ox_m)) * inv_res).astype(np.intp)
        iy = ((wy - np.float32(oy_m)) * inv_res).astype(np.intp)
        # Off the course: the padding, i.e. the default terrain.
        np.maximum(ix, 0, out=ix)
        np.minimum(ix, nx - 1, out=ix)
        np.maximum(iy, 0, out=iy)
        np.minimum(iy, ny - 1, out=iy)
        iy *= nx
        iy += ix
        terrain = self._terrain.take(iy)
        # Texel coordinates in world units: the texture is fixed to the world, not the robot.
        offset = np.float32(_TEXEL_OFFSET)
        tx = (wx * g.inv_texel + offset).astype(np.intp)
        tx &= g.tile_mask
        ty = (wy * g.inv_texel + offset).astype(np.intp)
        ty &= g.tile_mask
        ty *= g.tile_n
        ty += tx
        terrain *= g.terrain_stride
        ty += terrain
        ty += g.level_base
        np.take(self._texture, ty, axis=0, out=out)

    def _draw_objects(
        self,
        img: np.ndarray,
        cam_x: float,
        cam_y: float,
        cos_yaw: float,
        sin_yaw: float,
        sun_azimuth_rad: float,
    ) -> None:
        """Paint bins and walls over `img` wherever they are nearer than the ground.

        A pixel's ray rises `slope` per horizontal metre, so at a hit `rin` metres out on its
        azimuth it is at height h + slope·rin: it meets the object's side iff that lies in
        [0, H], i.e. iff -h/rin < slope <= (H - h)/rin (the lower bound is "the object is
        nearer than the ground"). Each hit is thus a slope interval, and hits are tried
        nearest first, so a pixel stops at its first interval or when the ground wins."""
        layers = self._cast(cam_x, cam_y, cos_yaw, sin_yaw, sun_azimuth_rad)
        if layers is None:
            return
        lo, hi, hi_side, col0, col1, top_col = layers
        pixels = img.view(np.complex128).reshape(-1)  # one 16-byte item per pixel
        idx = self._pixel_index
        az_bin = self._az_bin
        slope = self._slope
        for layer in range(lo.shape[0]):
            above = slope > lo[layer].take(az_bin)
            hit = above & (slope <= hi[layer].take(az_bin))
            sel = np.flatnonzero(hit)
            if sel.size:
                a, s = az_bin.take(sel), slope.take(sel)
                # Sides darken linearly towards their foot: colour = col0 + slope·col1.
                colour = np.take(col1[layer], a, axis=0)
                colour *= s[:, None]
                colour += np.take(col0[layer], a, axis=0)
                if top_col is not None:
                    top = np.flatnonzero(s > hi_side[layer].take(a))
                    if top.size:
                        colour[top] = np.take(top_col[layer], a.take(top), axis=0)
                pixels[idx.take(sel)] = colour.view(np.complex128).reshape(-1)
            going = np.flatnonzero(above ^ hit)  # missed this one; the ground is farther still
            if not going.size:
                break
            idx, az_bin, slope = idx.take(going), az_bin.take(going), slope.take(going)

    def _cast(
        self, cam_x: float, cam_y: float, cos_yaw: float, sin_yaw: float, sun_azimuth_rad: float
    ) -> _Layers | None:
        """Cast one 2-D ray per azimuth bin against the bins and walls in view and sort each
        bin's hits by distance; None if nothing is in view."""
        # Work in the robot's axes: rotating the few object vectors is cheaper than the rays.
        to_robot = np.array([[cos_yaw, sin_yaw], [-sin_yaw, cos_yaw]])
        dirs = self._az_dirs  # N_az × 2 unit rays (robot axes)
        sun = to_robot @ np.array([math.cos(sun_azimuth_rad), math.sin(sun_azimuth_rad)])
        dir_sun = dirs @ sun
        cam = np.array([[cam_x], [cam_y]])
        # Per candidate (columns): entry and exit distance, shade, RGB + pad, height.
        r_in, r_out, shades, rgbs, heights = [], [], [], [], []

        if len(self._circles):
            ox, oy = to_robot @ (self._circles_xy - cam)
            radius = self._circles[:, 2]
            keep = self._in_view(ox, oy, radius)
            if keep.any():
                ox, oy, radius = ox[keep], oy[keep], radius[keep]
                along = dirs @ np.stack([ox, oy])  # N_az × K: distance to the closest approach
                disc = along * along
                disc += radius**2 - (ox**2 + oy**2)
                half = np.sqrt(np.maximum(disc, 0.0))
                enter = along - half
                valid = (disc > 0.0) & (enter > -2.0 * half)  # the exit is ahead
                np.maximum(enter, 1e-6, out=enter)  # from inside a bin: it fills the view
                # Lambert on the outward normal (enter·d - o)/r where the ray enters.
                lambert = enter * dir_sun[:, None]
                lambert -= ox * sun[0] + oy * sun[1]
                lambert /= radius
                np.maximum(lambert, 0.0, out=lambert)
                r_in.append(np.where(valid, enter, _NO_HIT_M))
                r_out.append(np.where(valid, along + half, _NO_HIT_M))
                shades.append(AMBIENT + (1.0 - AMBIENT) * lambert)
                rgbs.append(self._bin_rgb[keep])
                heights.append(self._bin_heights_m[keep])

        if len(self._segments):
            p0x, p0y = to_robot @ (self._segments[:, :2].T - cam)
            p1x, p1y = to_robot @ (self._segments[:, 2:].T - cam)
            keep = self._in_view(p0x, p0y, 0.0, p1x, p1y)
            if keep.any():
                p0x, p0y, p1x, p1y = p0x[keep], p0y[keep], p1x[keep], p1y[keep]
                length = self._seg_len_m[keep]
                ex, ey = p1x - p0x, p1y - p0y
                # cam + dist·d = p0 + s·e: dist = (p0 × e)/(d × e), s = (p0 × d)/(d × e).
                denom = dirs @ np.stack([ey, -ex])
                with np.errstate(divide="ignore", invalid="ignore"):
                    dist = (p0x * ey - p0y * ex) / denom
                    s = (dirs @ np.stack([-p0y, p0x])) / denom
                valid = (dist > 1e-6) & (s >= 0.0) & (s <= 1.0)  # NaN compares False
                # Walls are two-sided: shade the side facing the camera.
                nx, ny = -ey / length, ex / length
                facing = np.where(nx * p0x + ny * p0y <= 0.0, 1.0, -1.0)
                lambert = np.maximum(facing * (nx * sun[0] + ny * sun[1]), 0.0)
                # Plywood panels fixed along each wall, each a little lighter or darker.
                along_m = np.where(valid, s, 0.0) * length
                panel = (along_m * (1.0 / WALL_PANEL_M)).astype(np.intp)
                shade = self._panel_shade.take((panel + self._wall_salt[keep]) % 257)
                shade *= AMBIENT + (1.0 - AMBIENT) * lambert
                r_hit = np.where(valid, dist, _NO_HIT_M)
                r_in.append(r_hit)
                r_out.append(r_hit)
                shades.append(shade)
                rgbs.append(np.broadcast_to(self._wall_rgb, (len(length), 4)))
                heights.append(np.full(len(length), self._wall_height_m))

        if not r_in:
            return None
        rin_all = np.concatenate(r_in, axis=1)
        n_az, n_cand = rin_all.shape
        # Only as many layers as some azimuth has hits (at most MAX_LAYERS).
        n_layers = min(int(np.count_nonzero(rin_all < _NO_HIT_M, axis=1).max()), MAX_LAYERS)
        if n_layers == 0:
            return None
        if n_cand > 2 * MAX_LAYERS:  # many candidates: select the nearest, then sort those
            order = np.argpartition(rin_all, n_layers - 1, axis=1)[:, :n_layers]
            order = np.take_along_axis(
                order, np.argsort(np.take_along_axis(rin_all, order, axis=1), axis=1), axis=1
            )
        else:
            order = np.argsort(rin_all, axis=1)[:, :n_layers]
        order = np.ascontiguousarray(order.T)  # layer-major
        flat = order + (np.arange(n_az) * n_cand)[None, :]
        rin = rin_all.take(flat)
        rout = np.concatenate(r_out, axis=1).take(flat)
        shade = np.concatenate(shades, axis=1).take(flat)
        rgb = np.take(np.concatenate(rgbs), order, axis=0)  # L × N_az × 4
        height = np.concatenate(heights).take(order)

        h_cam = self._height_m
        lo = np.where(rin >= _NO_HIT_M, np.inf, -h_cam / rin)
        hi_side = (height - h_cam) / rin
        hi = np.maximum(hi_side, (height - h_cam) / rout) if self._tops_visible else hi_side
        # Side colour at height z = h + slope·rin: rgb·shade·(BASE + (1 - BASE)·z/H).
        k = (1.0 - BASE_SHADE) / height
        lit = rgb * shade[..., None]
        col0 = lit * (BASE_SHADE + k * h_cam)[..., None]
        col1 = lit * (k * rin)[..., None]
        top_col = (rgb * TOP_SHADE).astype(np.float32) if self._tops_visible else None
        return _Layers(lo.astype(np.float32), hi.astype(np.float32), hi_side.astype(np.float32),
                       col0.astype(np.float32), col1.astype(np.float32), top_col)

    def _in_view(
        self,
        fwd0: np.ndarray,
        lat0: np.ndarray,
        margin_m: np.ndarray | float,
        fwd1: np.ndarray | None = None,
        lat1: np.ndarray | None = None,
    ) -> np.ndarray:
        """Which points (or segments, with second end points) in the robot's axes, relative to
        the camera, come within `margin_m` of the view wedge: conservative culling, which
        drops only what lies wholly beyond one of the wedge's (convex) edges."""
        ends = [(fwd0, lat0)] if fwd1 is None or lat1 is None else [(fwd0, lat0), (fwd1, lat1)]
        behind = np.ones(fwd0.shape, dtype=bool)
        left = np.ones(fwd0.shape, dtype=bool)
        right = np.ones(fwd0.shape, dtype=bool)
        cos_h, sin_h = self._half_fov_cos_sin
        for fwd, lat in ends:
            behind &= fwd < -margin_m
            if self._cull_sides:
                left &= lat * cos_h - fwd * sin_h > margin_m
                right &= -lat * cos_h - fwd * sin_h > margin_m
        if not self._cull_sides:
            return np.asarray(~behind)
        return np.asarray(~(behind | left | right))


@lru_cache(maxsize=1)
def _normal_table() -> np.ndarray:
    """Standard-normal quantiles at the 2^16 midpoints (k + 1/2) / 2^16 (tails cut at ±4.3σ)."""
    probs = (np.arange(1 << 16, dtype=np.float64) + 0.5) / float(1 << 16)
    table = ndtri(probs).astype(np.float32)
    table.setflags(write=False)
    return table


# ---------------------------------------------------------------------- textures
def _periodic_noise(rng: np.random.Generator, n: int, sigma_texels: float) -> np.ndarray:
    """n×n zero-mean, unit-std noise low-passed by a Gaussian of `sigma_texels`; filtering in
    the Fourier domain makes it periodic, so tiles repeat without seams."""
    white = rng.standard_normal((n, n))
    if sigma_texels > 0.0:
        f = np.fft.fftfreq(n)
        gain = np.exp(-2.0 * (math.pi * sigma_texels) ** 2 * (f[:, None] ** 2 + f[None, :] ** 2))
        white = np.fft.ifft2(np.fft.fft2(white) * gain).real
    white -= white.mean()
    return np.asarray(white / white.std())


def _grass_tile(rng: np.random.Generator, n: int) -> np.ndarray:
    # Blades (texel-scale), clumps (~5 cm) and lush/dry patches (~0.3 m): strong fine detail.
    blades = _periodic_noise(rng, n, 0.6)
    clumps = _periodic_noise(rng, n, 4.0)
    patches = _periodic_noise(rng, n, 30.0)
    dry = np.clip(0.5 * patches + 0.2, 0.0, 1.0)[..., None] * 0.5
    base = (1.0 - dry) * np.asarray(GRASS_RGB) + dry * np.asarray(GRASS_DRY_RGB)
    lum = 1.0 + 0.32 * blades + 0.16 * clumps + 0.06 * patches
    return base * np.clip(lum, 0.25, 1.9)[..., None]


def _cement_tile(rng: np.random.Generator, n: int) -> np.ndarray:
    # Fine grain and faint mottling, and slab seams: little variation.
    grain = _periodic_noise(rng, n, 0.0)
    mottle = _periodic_noise(rng, n, 12.0)
    lum = 1.0 + 0.015 * grain + 0.02 * mottle
    seam = np.zeros((n, n), dtype=bool)
    seam[::CEMENT_SLAB_TEXELS, :] = True
    seam[:, ::CEMENT_SLAB_TEXELS] = True
    lum = np.where(seam, lum * 0.9, lum)
    return np.asarray(CEMENT_RGB) * lum[..., None]


@lru_cache(maxsize=1)
def _ground_texture() -> np.ndarray:
    """Every mip level of every terrain's tile, packed as texel × (RGB + pad) float32: level
    by level (TILE_TEXELS, then halving down to MIN_TILE_TEXELS), within a level terrain by
    terrain in `TERRAIN_TYPES` order, within a terrain row (y) by row."""
    rng = np.random.default_rng(TEXTURE_SEED)
    makers = {"grass": _grass_tile, "cement": _cement_tile}
    tiles = np.stack([makers[name](rng, TILE_TEXELS) for name in TERRAIN_TYPES])
    tiles = np.clip(tiles, 0.0, 255.0)
    levels = []
    while True:
        levels.append(tiles.reshape(-1, 3))
        n = tiles.shape[1]
        if n <= MIN_TILE_TEXELS:
            break
        # A box filter halves each level; tiles stay periodic.
        tiles = tiles.reshape(len(TERRAIN_TYPES), n // 2, 2, n // 2, 2, 3).mean(axis=(2, 4))
    rgb = np.concatenate(levels)
    packed = np.zeros((len(rgb), 4), dtype=np.float32)  # RGB + pad: the image's row layout
    packed[:, :3] = rgb
    packed.setflags(write=False)
    return packed
