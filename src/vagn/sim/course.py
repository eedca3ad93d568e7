"""The obstacle course (`configs/courses/*.yaml`): walls, ground terrain, bins, the ground-truth
visual contexts, start and goal.

A course is a 2-D world in the `map` frame (x, y in metres). Walls are polylines (vertical
planes of `wall_height_m`); bins are vertical cylinders whose *class* (hostile: orange,
nonhostile: blue) only their colour tells apart. Terrain and contexts are given by polygons;
where polygons overlap the later one wins, and a point in no context polygon is in the *open*
context of its terrain (e.g. grass → GO). Every later stage and the evaluation take the ground
truth from `Course.context_at`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.path import Path as MplPath

from vagn.config import read_yaml
from vagn.errors import VagnError

FORMAT_VERSION = 1
COURSES_DIR = Path(__file__).resolve().parents[3] / "configs" / "courses"
DEFAULT_COURSE = COURSES_DIR / "jackal_course.yaml"
TERRAIN_TYPES = ("grass", "cement")  #: the terrains the camera can render
OBSTACLE_CLASSES = ("hostile", "nonhostile")


@dataclass(frozen=True)
class Obstacle:
    """A bin: a vertical cylinder standing on the ground."""

    x_m: float
    y_m: float
    radius_m: float
    height_m: float
    cls: str  #: "hostile" (orange) or "nonhostile" (blue)


@dataclass(frozen=True)
class Region:
    """A polygon (map frame, m) carrying a value: a terrain type or a context name."""

    polygon: tuple[tuple[float, float], ...]
    value: str


@dataclass(frozen=True, eq=False)
class Course:
    name: str
    bounds: tuple[float, float, float, float]  #: x_min, y_min, x_max, y_max (m)
    walls: tuple[tuple[tuple[float, float], ...], ...]  #: polylines (m)
    wall_height_m: float
    default_terrain: str
    terrain_regions: tuple[Region, ...]
    obstacles: tuple[Obstacle, ...]
    context_names: tuple[str, ...]  #: in class-index order
    open_contexts: dict[str, str]  #: terrain → the context of open ground on it
    context_regions: tuple[Region, ...]
    start: tuple[float, float, float]  #: x, y, yaw (m, m, rad)
    goal: tuple[float, float]
    source: str = "<course>"

    # ------------------------------------------------------------------ loading
    @classmethod
    def from_yaml(cls, path: str | Path | None = None) -> Course:
        """Load and validate a course file (the default course when `path` is None)."""
        path = Path(path) if path is not None else DEFAULT_COURSE
        data = read_yaml(path, "course")
        return cls.from_dict(data, where=str(path))

    @classmethod
    def from_dict(cls, data: Any, where: str = "<course>") -> Course:
        r = _Reader(where)
        r.mapping(data, "course")
        r.keys(
            data,
            "course",
            required=("format_version", "name", "bounds", "walls", "terrain", "obstacles",
                      "contexts", "start", "goal"),
            optional=("description", "wall_height_m"),
        )
        if data["format_version"] != FORMAT_VERSION:
            raise VagnError(
                f"{where}: format_version {data['format_version']!r} is not supported "
                f"(this vagn reads {FORMAT_VERSION})"
            )
        bounds = r.numbers(data["bounds"], "bounds", 4)
        if bounds[2] <= bounds[0] or bounds[3] <= bounds[1]:
            raise VagnError(f"{where}: 'bounds' must be [x_min, y_min, x_max, y_max]")
        walls = tuple(
            r.points(w, f"walls[{i}]", minimum=2) for i, w in enumerate(r.seq(data["walls"], "walls"))
        )
        terrain = data["terrain"]
        r.mapping(terrain, "terrain")
        r.keys(terrain, "terrain", required=("default",), optional=("regions",))
        default_terrain = r.choice(terrain["default"], "terrain.default", TERRAIN_TYPES)
        terrain_regions = tuple(
            r.region(item, f"terrain.regions[{i}]", "terrain", TERRAIN_TYPES)
            for i, item in enumerate(r.seq(terrain.get("regions", []), "terrain.regions"))
        )
        obstacles = tuple(
            r.obstacle(item, f"obstacles[{i}]")
            for i, item in enumerate(r.seq(data["obstacles"], "obstacles"))
        )
        contexts = data["contexts"]
        r.mapping(contexts, "contexts")
        r.keys(contexts, "contexts", required=("names", "open"), optional=("regions",))
        names = tuple(r.string(n, f"contexts.names[{i}]")
                      for i, n in enumerate(r.seq(contexts["names"], "contexts.names")))
        if not names or len(set(names)) != len(names):
            raise VagnError(f"{where}: 'contexts.names' must list distinct context names")
        open_map = contexts["open"]
        r.mapping(open_map, "contexts.open")
        open_contexts: dict[str, str] = {}
        for terrain_name, ctx in open_map.items():
            r.choice(terrain_name, "contexts.open", TERRAIN_TYPES)
            open_contexts[terrain_name] = r.choice(ctx, f"contexts.open.{terrain_name}", names)
        used_terrains = {default_terrain, *(reg.value for reg in terrain_regions)}
        missing = sorted(used_terrains - set(open_contexts))
        if missing:
            raise VagnError(f"{where}: 'contexts.open' gives no context for terrain '{missing[0]}'")
        context_regions = tuple(
            r.region(item, f"contexts.regions[{i}]", "context", names)
            for i, item in enumerate(r.seq(contexts.get("regions", []), "contexts.regions"))
        )
        start = r.numbers(data["start"], "start", 3)
        goal = r.numbers(data["goal"], "goal", 2)
        wall_height = float(data.get("wall_height_m", 1.0))
        course = cls(
            name=r.string(data["name"], "name"),
            bounds=(bounds[0], bounds[1], bounds[2], bounds[3]),
            walls=walls,
            wall_height_m=wall_height,
            default_terrain=default_terrain,
            terrain_regions=terrain_regions,
            obstacles=obstacles,
            context_names=names,
            open_contexts=open_contexts,
            context_regions=context_regions,
            start=(start[0], start[1], start[2]),
            goal=(goal[0], goal[1]),
            source=where,
        )
        course._check_inside(where)
        return course

    def _check_inside(self, where: str) -> None:
        x0, y0, x1, y1 = self.bounds
        for label, (x, y) in (("start", self.start[:2]), ("goal", self.goal)):
            if not (x0 <= x <= x1 and y0 <= y <= y1):
                raise VagnError(f"{where}: '{label}' ({x}, {y}) lies outside the course bounds")
        for i, ob in enumerate(self.obstacles):
            if not (x0 <= ob.x_m <= x1 and y0 <= ob.y_m <= y1):
                raise VagnError(f"{where}: 'obstacles[{i}]' lies outside the course bounds")
        if len(self.context_names) != len(set(self.context_names)):
            raise VagnError(f"{where}: context names must be distinct")

    # ------------------------------------------------------------------ geometry as arrays
    @cached_property
    def wall_segments(self) -> np.ndarray:
        """W×4 (x0, y0, x1, y1) of every wall segment."""
        segs = [(*a, *b) for line in self.walls for a, b in itertools.pairwise(line)]
        return np.asarray(segs, dtype=np.float64).reshape(-1, 4)

    @cached_property
    def circles(self) -> np.ndarray:
        """K×3 (x, y, radius) of the bins."""
        return np.asarray(
            [(o.x_m, o.y_m, o.radius_m) for o in self.obstacles], dtype=np.float64
        ).reshape(-1, 3)

    @cached_property
    def obstacle_heights_m(self) -> np.ndarray:
        return np.asarray([o.height_m for o in self.obstacles], dtype=np.float64)

    @cached_property
    def hostile(self) -> np.ndarray:
        """K bools: which bins are hostile."""
        return np.asarray([o.cls == "hostile" for o in self.obstacles], dtype=bool)

    # ------------------------------------------------------------------ lookups
    def terrain_at(self, xy: np.ndarray) -> np.ndarray:
        """Index into `TERRAIN_TYPES` of the terrain under each of the N×2 points."""
        xy = np.atleast_2d(np.asarray(xy, dtype=np.float64))
        out = np.full(len(xy), TERRAIN_TYPES.index(self.default_terrain), dtype=np.int64)
        for region, path in zip(self.terrain_regions, self._terrain_paths):
            out[path.contains_points(xy)] = TERRAIN_TYPES.index(region.value)
        return out

    def context_at(self, xy: np.ndarray) -> np.ndarray:
        """Index into `context_names` of the ground-truth context at each of the N×2 points."""
        xy = np.atleast_2d(np.asarray(xy, dtype=np.float64))
        terrain = self.terrain_at(xy)
        open_index = {
            TERRAIN_TYPES.index(t): self.context_names.index(c)
            for t, c in self.open_contexts.items()
        }
        out = np.asarray([open_index[int(t)] for t in terrain], dtype=np.int64)
        for region, path in zip(self.context_regions, self._context_paths):
            out[path.contains_points(xy)] = self.context_names.index(region.value)
        return out

    def terrain_raster(self, resolution_m: float) -> tuple[np.ndarray, tuple[float, float]]:
        """The terrain index on a grid over `bounds` (row = y, col = x) and the grid's origin
        (x, y of cell [0, 0]'s lower-left corner)."""
        x0, y0, x1, y1 = self.bounds
        nx = max(1, math.ceil((x1 - x0) / resolution_m))
        ny = max(1, math.ceil((y1 - y0) / resolution_m))
        xs = x0 + (np.arange(nx) + 0.5) * resolution_m
        ys = y0 + (np.arange(ny) + 0.5) * resolution_m
        gx, gy = np.meshgrid(xs, ys)
        grid = self.terrain_at(np.stack([gx.ravel(), gy.ravel()], axis=1)).reshape(ny, nx)
        return grid, (x0, y0)

    @cached_property
    def _terrain_paths(self) -> list[MplPath]:
        return [MplPath(np.asarray(r.polygon)) for r in self.terrain_regions]

    @cached_property
    def _context_paths(self) -> list[MplPath]:
        return [MplPath(np.asarray(r.polygon)) for r in self.context_regions]


class _Reader:
    """Validation helpers that name the file and the key at fault."""

    def __init__(self, where: str) -> None:
        self.where = where

    def fail(self, message: str) -> VagnError:
        return VagnError(f"{self.where}: {message}")

    def mapping(self, value: Any, key: str) -> None:
        if not isinstance(value, dict):
            raise self.fail(f"'{key}' must be a mapping")

    def keys(
        self, value: dict[str, Any], key: str, required: tuple[str, ...], optional: tuple[str, ...]
    ) -> None:
        known = set(required) | set(optional)
        unknown = sorted(set(value) - known)
        if unknown:
            raise self.fail(f"unknown key '{key}.{unknown[0]}' (known: {', '.join(sorted(known))})"
                            if key != "course" else
                            f"unknown key '{unknown[0]}' (known: {', '.join(sorted(known))})")
        missing = [k for k in required if k not in value]
        if missing:
            prefix = "" if key == "course" else f"{key}."
            raise self.fail(f"missing key '{prefix}{missing[0]}'")

    def seq(self, value: Any, key: str) -> list[Any]:
        if not isinstance(value, list):
            raise self.fail(f"'{key}' must be a list")
        return value

    def number(self, value: Any, key: str) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise self.fail(f"'{key}' must be a finite number, got {value!r}")
        return float(value)

    def numbers(self, value: Any, key: str, n: int) -> list[float]:
        items = self.seq(value, key)
        if len(items) != n:
            raise self.fail(f"'{key}' must have {n} numbers, got {len(items)}")
        return [self.number(v, f"{key}[{i}]") for i, v in enumerate(items)]

    def points(self, value: Any, key: str, minimum: int) -> tuple[tuple[float, float], ...]:
        items = self.seq(value, key)
        if len(items) < minimum:
            raise self.fail(f"'{key}' needs at least {minimum} points")
        pts = [self.numbers(p, f"{key}[{i}]", 2) for i, p in enumerate(items)]
        return tuple((p[0], p[1]) for p in pts)

    def string(self, value: Any, key: str) -> str:
        if not isinstance(value, str) or not value:
            raise self.fail(f"'{key}' must be a non-empty string, got {value!r}")
        return value

    def choice(self, value: Any, key: str, allowed: tuple[str, ...]) -> str:
        text = self.string(value, key)
        if text not in allowed:
            raise self.fail(f"'{key}': unknown value '{text}' (known: {', '.join(allowed)})")
        return text

    def region(self, item: Any, key: str, field: str, allowed: tuple[str, ...]) -> Region:
        self.mapping(item, key)
        self.keys(item, key, required=(field, "polygon"), optional=())
        return Region(self.points(item["polygon"], f"{key}.polygon", 3),
                      self.choice(item[field], f"{key}.{field}", allowed))

    def obstacle(self, item: Any, key: str) -> Obstacle:
        self.mapping(item, key)
        self.keys(item, key, required=("x", "y", "radius_m", "class"), optional=("height_m",))
        radius = self.number(item["radius_m"], f"{key}.radius_m")
        height = self.number(item.get("height_m", 0.5), f"{key}.height_m")
        if radius <= 0 or height <= 0:
            raise self.fail(f"'{key}': radius_m and height_m must be positive")
        return Obstacle(
            self.number(item["x"], f"{key}.x"),
            self.number(item["y"], f"{key}.y"),
            radius,
            height,
            self.choice(item["class"], f"{key}.class", OBSTACLE_CLASSES),
        )


def course_sha256(course: Course) -> str:
    """The digest that identifies a course: sha256 of every parsed field but where it was read
    from (`source`), as sorted JSON. Formatting, comments, key order, the description and the
    file's path do not change it; any wall, terrain, bin or its class, context region, start or
    goal does, and so does the name. `vagn simulate` records it in the bag and `vagn evaluate`
    compares it with the course it is given."""
    data = dataclasses.asdict(course)  # nested bins and regions too
    del data["source"]
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()
