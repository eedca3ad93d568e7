"""The world rebuilt from a demo's own scans: an artifact (`WorldMap`, `DEMO/world/`) and a
world that steps a robot in it (`RebuiltWorld`, the `Simulator`'s protocol).

`rebuild_world(demo_dir, config)` reads nothing but the demo directory. From the demo's scans
and poses (`demo_poses`: the map frame when the demo has `map_pose`, map→odom applied; else its
odometry) and the laser's mounting from the manifest (tf), the occupancy mapper
(`vagn.sim.occupancy`) counts per cell the returns that ended in it and the rays that passed
through it; a cell is occupied, free or unknown as gmapping decides it (`config.world`). The
returns of occupied cells are kept too (K×2, one per 1 cm square): the grid's 5 cm are coarse
for clearances of 0.09 m. The world's plan is the demo's own (the plans it recorded, stitched
into one from each step on) or, when the demo has none (ingest then uses the driven path, which
must never be the plan rollouts are scored against), a navfn plan on the rebuilt grid from the
demo's first pose to its last (`vagn.sim.global_planner.GridPlanner`).

The artifact (format_version 1), a directory written atomically:

| file            | dtype   | shape   | meaning                                                   |
|-----------------|---------|---------|-----------------------------------------------------------|
| manifest.json   |         |         | grid, thresholds, the source demo's identity, counts      |
| occupancy.npy   | int8    | H×W     | −1 unknown, 0 free, 100 occupied (nav_msgs/OccupancyGrid) |
| hits.npy        | int32   | H×W     | returns that ended in the cell                            |
| passes.npy      | int32   | H×W     | rays that passed through it                               |
| points.npy      | float32 | K×2     | the returns of occupied cells (x, y), one per square      |
| plan.npy        | float64 | M×3     | the plan from the demo's first step (x, y, yaw)           |
| world.png       |         |         | the picture                                               |

Row i of the grids is y = origin_y + (i + ½)·resolution, column j is x likewise, in the frame
of the demo's poses (`manifest["frame"]`: "map" or "odom").

`RebuiltWorld` steps the robot there as `vagn.sim.world.Simulator` does on a course: reset at a
demonstrated state (a step's pose and velocity, or a given one), step(v, ω) through the
DiffDrive at the physics rate, a collision when the footprint holds a return of an occupied cell,
`entered_unknown` when it covers an unknown cell (a rollout that leaves what the demonstrator
saw is penalised, never rewarded), a scan cast in the grid with the demo's own scan geometry
(`vagn.sim.occupancy.cast_scan`). One step is one cycle of move_base's controller
(`move_base.controller_frequency`), whatever the demo's scan rate. `global_planner` is navfn on
the rebuilt grid (move_base's replanning), `laser_geometry` and `laser_mount` the demo's scan as
the local costmap takes it; `vagn.eval.closed_loop.PlannerController.attach` reads all three.
"""

from __future__ import annotations

import hashlib
import json
import math
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from vagn.atomic import replace_path, temporary_sibling
from vagn.config import Config
from vagn.errors import VagnError
from vagn.planners.laser import LaserGeometry
from vagn.sim import occupancy as oc
from vagn.sim.global_planner import GridPlanner
from vagn.sim.robot import DiffDrive, RobotState
from vagn.sim.world import Observation, StepResult

if TYPE_CHECKING:  # a demo's arrays only: sim/ reads the demo through its public fields
    from vagn.ingest.dataset import Demo

FORMAT_VERSION = 1
WORLD_DIR = "world"  #: the artifact's default place: DEMO/world/
MANIFEST = "manifest.json"
PICTURE = "world.png"
ARRAYS: dict[str, tuple[str, int | None]] = {  # name → (dtype, trailing width; None: a grid)
    "occupancy": ("int8", None),
    "hits": ("int32", None),
    "passes": ("int32", None),
    "points": ("float32", 2),
    "plan": ("float64", 3),
}
REQUIRED_KEYS = ("format_version", "frame", "grid", "mapper", "scan", "source_demo", "plan",
                 "counts")
MAX_CELLS = 100_000_000  #: 0.4 GB of counts per grid: a 500 m × 500 m area at 0.05 m
SCAN_CHUNK = 2000  #: scans whose returns are reduced at a time (bounded memory on long bags)
START_SNAP_M = 0.5  #: a start closer to a return than the footprint fits joins the plan so far


# ------------------------------------------------------------------------------- the demo
def demo_poses(demo: Demo) -> np.ndarray:
    """The demo's robot poses (N×3 x, y, yaw) in the world's frame: `map_pose` (map→odom
    applied; the odometry `pose` itself when the demo has no map→odom). Every pose the world
    takes from a demo comes through here."""
    return np.asarray(demo.map_pose, dtype=np.float64)


def demo_frame(demo: Demo) -> str:
    """"map" when the demo has map→odom (its poses are corrected with it), else "odom"."""
    return "odom" if getattr(demo, "map_to_odom", None) is None else "map"


def odom_in_world(demo: Demo) -> np.ndarray:
    """Per step, the odometry frame's pose in the world's frame (N×3): the identity without
    map→odom; else map_pose ∘ pose⁻¹ (the localiser's correction at the step)."""
    odom = np.asarray(demo.pose, dtype=np.float64)
    world = demo_poses(demo)
    theta = world[:, 2] - odom[:, 2]
    c, s = np.cos(theta), np.sin(theta)
    tx = world[:, 0] - (c * odom[:, 0] - s * odom[:, 1])
    ty = world[:, 1] - (s * odom[:, 0] + c * odom[:, 1])
    return np.column_stack([tx, ty, np.arctan2(np.sin(theta), np.cos(theta))])


def has_recorded_plan(demo: Demo) -> bool:
    """Whether the demo's plans are a planner's (a Path topic), not its own driven path."""
    return not str(demo.manifest.get("plan_source", "")).startswith("demonstrated_trajectory")


def _apply(transform: np.ndarray, poses: np.ndarray) -> np.ndarray:
    tx, ty, th = (float(v) for v in transform)
    c, s = math.cos(th), math.sin(th)
    p = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    yaw = p[:, 2] + th
    return np.column_stack([tx + c * p[:, 0] - s * p[:, 1], ty + s * p[:, 0] + c * p[:, 1],
                            np.arctan2(np.sin(yaw), np.cos(yaw))])


def stitch_plans(windows: list[np.ndarray]) -> np.ndarray:
    """One plan from the clipped plans of consecutive steps (each a window of the plan the
    robot had then, starting near the robot): every window replaces the plan so far from the
    point nearest its first one on (never before the previous junction), so a republished
    plan continues it and a new one takes over from where it starts. M×3."""
    path: np.ndarray | None = None
    previous: np.ndarray | None = None
    floor = 0
    for w in windows:
        if len(w) == 0 or (previous is not None and np.array_equal(w, previous)):
            continue
        previous = w
        if path is None:
            path = np.array(w, dtype=np.float64)
            continue
        d = np.hypot(path[floor:, 0] - w[0, 0], path[floor:, 1] - w[0, 1])
        k = floor + int(np.argmin(d))
        path = np.concatenate([path[:k], w])
        floor = k
    return np.zeros((0, 3)) if path is None else path


def demo_plan_from(demo: Demo, step: int) -> np.ndarray:
    """The demo's recorded plan as it stood from step `step` on, in the world's frame: its
    clipped plans from that step to the end, stitched (`stitch_plans`)."""
    transforms = odom_in_world(demo)
    windows = [_apply(transforms[i], demo.plan(i)) for i in range(step, demo.num_steps)]
    return stitch_plans(windows)


def demo_sha256(demo: Demo) -> str:
    """What a rebuilt world depends on in its demo: the poses it was built from, the scans,
    their geometry and mounting, and the recorded plans."""
    h = hashlib.sha256()
    h.update(json.dumps(demo.manifest.get("scan"), sort_keys=True).encode())
    h.update(demo_frame(demo).encode())
    h.update(str(demo.manifest.get("plan_source", "")).encode())
    for arr in (demo_poses(demo), demo.scan_ranges, demo.plan_offsets, demo.plan_points):
        a = np.ascontiguousarray(arr)
        h.update(f"{a.dtype}{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


@dataclass(frozen=True)
class ScanGeometry:
    """The demo's LaserScan geometry and the laser's mounting on the robot (from tf)."""

    angle_min_rad: float
    angle_increment_rad: float
    num_beams: int
    range_min_m: float
    range_max_m: float
    mount_xyz_m: tuple[float, float, float]
    mount_xyzw: tuple[float, float, float, float]

    @classmethod
    def from_manifest(cls, scan: dict[str, Any], where: str) -> ScanGeometry:
        try:
            mount = scan["mounting"]
            out = cls(float(scan["angle_min_rad"]), float(scan["angle_increment_rad"]),
                      int(scan["num_beams"]), float(scan["range_min_m"]),
                      float(scan["range_max_m"]),
                      tuple(float(v) for v in mount["translation"]),  # type: ignore[arg-type]
                      tuple(float(v) for v in mount["rotation_xyzw"]))  # type: ignore[arg-type]
        except (KeyError, TypeError, ValueError) as err:
            raise VagnError(f"{where}: the scan geometry is incomplete ({err})") from None
        if len(out.mount_xyz_m) != 3 or len(out.mount_xyzw) != 4:
            raise VagnError(f"{where}: the laser mounting needs a translation (3) and a "
                            "rotation (4)")
        return out

    def to_dict(self) -> dict[str, Any]:
        return {"angle_min_rad": self.angle_min_rad,
                "angle_increment_rad": self.angle_increment_rad, "num_beams": self.num_beams,
                "range_min_m": self.range_min_m, "range_max_m": self.range_max_m,
                "mounting": {"translation": list(self.mount_xyz_m),
                             "rotation_xyzw": list(self.mount_xyzw)}}

    @property
    def angles_rad(self) -> np.ndarray:
        return self.angle_min_rad + self.angle_increment_rad * np.arange(self.num_beams)

    @cached_property
    def directions(self) -> np.ndarray:
        """B×2 beam directions in the robot's plane (`vagn.sim.occupancy.beam_directions`)."""
        return oc.beam_directions(self.angles_rad, np.asarray(self.mount_xyzw))

    @property
    def mount_xy(self) -> tuple[float, float]:
        return self.mount_xyz_m[0], self.mount_xyz_m[1]

    @property
    def laser(self) -> LaserGeometry:
        return LaserGeometry(self.angle_min_rad, self.angle_increment_rad, self.num_beams,
                             self.range_min_m, self.range_max_m)


# ------------------------------------------------------------------------------- the artifact
@dataclass(frozen=True, eq=False)
class WorldMap:
    """A rebuilt world as stored (see the module docstring); `load` validates one."""

    manifest: dict[str, Any]
    occupancy: np.ndarray
    hits: np.ndarray
    passes: np.ndarray
    points: np.ndarray
    plan: np.ndarray
    path: Path | None = None

    @property
    def frame(self) -> oc.GridFrame:
        g = self.manifest["grid"]
        return oc.GridFrame(float(g["origin_xy_m"][0]), float(g["origin_xy_m"][1]),
                            float(g["resolution_m"]), int(g["size_xy"][0]), int(g["size_xy"][1]))

    @property
    def scan(self) -> ScanGeometry:
        return ScanGeometry.from_manifest(self.manifest["scan"], self._where)

    @property
    def goal_xy(self) -> tuple[float, float]:
        x, y = self.manifest["plan"]["goal_xy_m"]
        return float(x), float(y)

    @property
    def plan_source(self) -> str:
        """"demo" (the demo's recorded plans) or "grid" (navfn on the rebuilt grid)."""
        return str(self.manifest["plan"]["source"])

    @cached_property
    def cells(self) -> oc.CellPoints:
        return oc.CellPoints.of(self.points, self.frame)

    @property
    def _where(self) -> str:
        return str(self.path) if self.path is not None else "rebuilt world"

    def check_demo(self, demo: Demo) -> None:
        """Refuse a demo this world was not rebuilt from (or that changed since)."""
        want = self.manifest["source_demo"]["sha256"]
        if demo_sha256(demo) != want:
            raise VagnError(f"{self._where}: rebuilt from another demo than {demo.path} (or the "
                            "demo changed since): rebuild it (vagn world --force)")

    # -- files ---------------------------------------------------------------------------
    def save(self, out: str | Path, *, force: bool = False, picture: bool = True,
             trajectory_xy: np.ndarray | None = None) -> Path:
        """Write the artifact to the directory `out`, atomically (into a temporary sibling,
        renamed into place); an existing non-empty `out` only with `force`."""
        out = Path(out)
        if out.exists() and not out.is_dir():
            raise VagnError(f"{out}: exists and is not a directory")
        if out.is_dir() and any(out.iterdir()) and not force:
            raise VagnError(f"{out}: exists and is not empty (use --force to replace it)")
        tmp = temporary_sibling(out, directory=True)
        try:
            for name, (dtype, _) in ARRAYS.items():
                np.save(tmp / f"{name}.npy", np.ascontiguousarray(getattr(self, name), dtype))
            (tmp / MANIFEST).write_text(json.dumps(self.manifest, indent=2) + "\n")
            if picture:
                from vagn.sim.plot import plot_world

                plot_world(self, tmp / PICTURE, trajectory_xy=trajectory_xy)
            replace_path(tmp, out)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        return out

    @classmethod
    def load(cls, path: str | Path) -> WorldMap:
        """Read and validate a rebuilt world directory."""
        path = Path(path)
        mpath = path / MANIFEST
        if not path.is_dir():
            raise VagnError(f"rebuilt world not found: {path} (vagn world DEMO builds it)")
        if not mpath.is_file():
            raise VagnError(f"{path}: not a rebuilt world (no {MANIFEST})")
        try:
            manifest = json.loads(mpath.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
            raise VagnError(f"{mpath}: not valid JSON ({err})") from None
        if not isinstance(manifest, dict):
            raise VagnError(f"{mpath}: not a rebuilt world manifest")
        missing = [k for k in REQUIRED_KEYS if k not in manifest]
        if missing:
            raise VagnError(f"{mpath}: missing key '{missing[0]}'")
        if manifest["format_version"] != FORMAT_VERSION:
            raise VagnError(f"{mpath}: format_version {manifest['format_version']!r} is not "
                            f"supported (this vagn reads {FORMAT_VERSION}); rebuild it")
        if manifest["frame"] not in ("map", "odom"):
            raise VagnError(f"{mpath}: frame must be 'map' or 'odom', got {manifest['frame']!r}")
        try:
            g = manifest["grid"]
            res = float(g["resolution_m"])
            nx, ny = (int(v) for v in g["size_xy"])
            ox, oy = (float(v) for v in g["origin_xy_m"])
            goal = [float(v) for v in manifest["plan"]["goal_xy_m"]]
            source = manifest["plan"]["source"]
        except (KeyError, TypeError, ValueError) as err:
            raise VagnError(f"{mpath}: grid or plan entry malformed ({err})") from None
        if not (res > 0 and nx > 0 and ny > 0 and math.isfinite(ox) and math.isfinite(oy)):
            raise VagnError(f"{mpath}: grid needs a positive resolution and size")
        if len(goal) != 2 or not all(math.isfinite(v) for v in goal) or source not in (
                "demo", "grid"):
            raise VagnError(f"{mpath}: plan needs goal_xy_m (2 numbers) and source demo|grid")
        arrays: dict[str, np.ndarray] = {}
        for name, (dtype, width) in ARRAYS.items():
            file = path / f"{name}.npy"
            if not file.is_file():
                raise VagnError(f"{file}: missing")
            try:
                arr = np.load(file, allow_pickle=False)
            except (ValueError, OSError, EOFError) as err:
                raise VagnError(f"{file}: not a readable .npy array ({err})") from None
            if str(arr.dtype) != dtype:
                raise VagnError(f"{file}: dtype {arr.dtype}, expected {dtype}")
            want = (ny, nx) if width is None else (None, width)
            if arr.ndim != 2 or any(w is not None and w != a for w, a in zip(want, arr.shape)):
                shape = "×".join("K" if w is None else str(w) for w in want)
                raise VagnError(f"{file}: shape {arr.shape}, expected {shape}")
            arrays[name] = arr
        occ = arrays["occupancy"]
        if not np.isin(occ, (oc.UNKNOWN, oc.FREE, oc.OCCUPIED)).all():
            raise VagnError(f"{path / 'occupancy.npy'}: values must be -1, 0 or 100")
        if (arrays["hits"] < 0).any() or (arrays["passes"] < 0).any():
            raise VagnError(f"{path}: negative hit or pass counts")
        for name in ("points", "plan"):
            if not np.isfinite(arrays[name]).all():
                raise VagnError(f"{path / (name + '.npy')}: contains NaN or inf")
        if len(arrays["plan"]) < 2:
            raise VagnError(f"{path / 'plan.npy'}: a plan needs at least 2 points")
        world = cls(manifest=manifest, path=path, **arrays)
        world.scan  # noqa: B018 - validates the scan entry
        return world


def world_dir_of(demo_dir: str | Path) -> Path:
    return Path(demo_dir) / WORLD_DIR


def build_world(demo: Demo, config: Config) -> WorldMap:
    """The rebuilt world of a loaded demo, in memory (see the module docstring)."""
    wc = config.world
    where = str(demo.path)
    poses = demo_poses(demo)
    ranges = demo.scan_ranges
    if len(poses) == 0 or poses.ndim != 2 or poses.shape[1] != 3:
        raise VagnError(f"{where}: the demo has no poses; a world cannot be rebuilt")
    if ranges.ndim != 2 or ranges.shape[1] == 0 or len(ranges) != len(poses):
        raise VagnError(f"{where}: the demo has no scans; a world cannot be rebuilt")
    scan = ScanGeometry.from_manifest(demo.manifest.get("scan") or {}, f"{where}/{MANIFEST}")
    if scan.num_beams != ranges.shape[1]:
        raise VagnError(f"{where}: {ranges.shape[1]} beams in the scans, {scan.num_beams} in "
                        "the manifest")
    started = time.perf_counter()
    seeing = np.zeros(len(ranges), dtype=bool)
    for a in range(0, len(ranges), SCAN_CHUNK):
        r = np.asarray(ranges[a:a + SCAN_CHUNK], dtype=np.float32)
        seeing[a:a + SCAN_CHUNK] = (np.isfinite(r) & (r <= wc.max_range_m)).any(axis=1)
    if int(seeing.sum()) < wc.min_scans:
        raise VagnError(f"{where}: too few scans to rebuild a world: {int(seeing.sum())} of "
                        f"{len(ranges)} have a return within world.max_range_m = "
                        f"{wc.max_range_m:g} m (world.min_scans = {wc.min_scans})")
    res = config.local_costmap.resolution_m
    origins = oc.laser_origins(poses, scan.mount_xy)
    lo, hi = origins.min(axis=0) - wc.max_range_m, origins.max(axis=0) + wc.max_range_m
    frame = oc.GridFrame.covering(lo[0], lo[1], hi[0], hi[1], res)
    if frame.size_x * frame.size_y > MAX_CELLS:
        raise VagnError(f"{where}: the demo covers {hi[0] - lo[0]:.0f} m × {hi[1] - lo[1]:.0f} m"
                        f", {frame.size_x * frame.size_y} cells at {res:g} m: more than "
                        f"{MAX_CELLS} (split the recording)")
    hits = np.zeros(frame.shape, dtype=np.int32)
    passes = np.zeros(frame.shape, dtype=np.int32)
    for a in range(0, len(ranges), SCAN_CHUNK):
        h, p = oc.accumulate_scans(frame, poses[a:a + SCAN_CHUNK], ranges[a:a + SCAN_CHUNK],
                                   scan.directions, scan.mount_xy, wc.max_range_m)
        hits += h
        passes += p
    occupancy = oc.classify(hits, passes, wc.occupied_ratio, wc.min_hits)
    k = oc.point_squares(frame, wc.point_spacing_m)
    parts = [oc.point_sums(oc.hit_points(poses[a:a + SCAN_CHUNK], ranges[a:a + SCAN_CHUNK],
                                         scan.directions, scan.mount_xy, wc.max_range_m),
                           frame, k, occupancy)
             for a in range(0, len(ranges), SCAN_CHUNK)]
    _, sums, counts = oc.merge_point_sums(parts)
    points = (sums / np.maximum(counts, 1)[:, None]).astype(np.float32)
    if has_recorded_plan(demo):
        plan = demo_plan_from(demo, 0)
        if len(plan) < 2:
            raise VagnError(f"{where}: the demo's recorded plans are empty")
        source, goal = "demo", (float(plan[-1, 0]), float(plan[-1, 1]))
    else:
        goal = (float(poses[-1, 0]), float(poses[-1, 1]))
        planner = GridPlanner(occupancy, (frame.origin_x_m, frame.origin_y_m), res, points,
                              goal, config.robot, config.sim.global_planner, where=where)
        found = planner.plan_from(float(poses[0, 0]), float(poses[0, 1]), snap_m=START_SNAP_M)
        if found is None:
            raise VagnError(f"{where}: no path on the rebuilt grid from the demo's first pose "
                            "to its last for the robot's footprint")
        source, goal, plan = "grid", planner.goal_xy, found
    counts_of = {name: int(np.count_nonzero(occupancy == v))
                 for name, v in (("occupied", oc.OCCUPIED), ("free", oc.FREE),
                                 ("unknown", oc.UNKNOWN))}
    manifest: dict[str, Any] = {
        "format_version": FORMAT_VERSION,
        "kind": "vagn rebuilt world",
        "frame": demo_frame(demo),
        "grid": {"resolution_m": res, "origin_xy_m": [frame.origin_x_m, frame.origin_y_m],
                 "size_xy": [frame.size_x, frame.size_y],
                 "values": {"unknown": oc.UNKNOWN, "free": oc.FREE, "occupied": oc.OCCUPIED}},
        "mapper": {"max_range_m": wc.max_range_m, "occupied_ratio": wc.occupied_ratio,
                   "min_hits": wc.min_hits, "point_spacing_m": res / k,
                   "traversal": "exact (Amanatides & Woo), from the laser"},
        "scan": scan.to_dict(),
        "source_demo": {
            "path": str(Path(demo.path).resolve()), "sha256": demo_sha256(demo),
            "num_steps": int(demo.num_steps),
            "bags": [{"path": s.get("path"), "sha256": s.get("sha256")}
                     for s in demo.manifest.get("sources", [])],
            "rate_hz": demo.manifest.get("rate_hz"),
        },
        "plan": {"source": source, "goal_xy_m": list(goal), "points": int(len(plan)),
                 "why": "the demo's recorded plans, stitched" if source == "demo" else
                 "navfn on the rebuilt grid (the demo has no plan; its driven path is not one)"},
        "counts": {**counts_of, "points": int(len(points)), "scans": int(len(ranges)),
                   "scans_with_returns": int(seeing.sum()),
                   "returns": int(counts.sum())},
        "build_s": round(time.perf_counter() - started, 3),
        "config": {"world": config.to_dict()["world"],
                   "global_planner": config.to_dict()["sim"]["global_planner"]},
    }
    return WorldMap(manifest, occupancy, hits, passes, points, plan.astype(np.float64))


def rebuild_world(demo_dir: str | Path, config: Config, out: str | Path | None = None, *,
                  force: bool = False) -> WorldMap:
    """Rebuild the world of the demo in `demo_dir` and write it to `out` (default
    `demo_dir/world/`); reads nothing but the demo directory. Bad input (no demo, no poses or
    scans, too few scans, a world too large) is a VagnError and writes nothing."""
    from vagn.ingest.dataset import Demo

    demo = Demo.load(demo_dir)
    target = Path(out) if out is not None else world_dir_of(demo_dir)
    if target.exists() and not target.is_dir():
        raise VagnError(f"{target}: exists and is not a directory")
    if target.is_dir() and any(target.iterdir()) and not force:
        raise VagnError(f"{target}: exists and is not empty (use --force to replace it)")
    world = build_world(demo, config)
    world.save(target, force=force, trajectory_xy=demo_poses(demo)[:, :2])
    return WorldMap.load(target)


# ------------------------------------------------------------------------------- the world
class _Controller(Protocol):
    def reset(self, trial_seed: int) -> None: ...

    def command(self, observation: Observation, sim_time_s: float,
                plan: np.ndarray) -> tuple[float, float]: ...


class RebuiltWorld:
    """The robot in a rebuilt world (see the module docstring); the `Simulator`'s protocol.

    `cast_mode` "points" (the returns refine where a beam stops) or "cells" (the first
    occupied cell's middle). `scan_noise_std_m` adds Gaussian range noise drawn from the
    reset's seed (none by default: the returns the world is made of carry the demo's noise)."""

    plan: np.ndarray  #: the plan the world publishes now (M×3, the world's frame)

    def __init__(self, world: WorldMap, demo: Demo, config: Config, *,
                 cast_mode: str = "points", scan_noise_std_m: float = 0.0) -> None:
        world.check_demo(demo)
        if cast_mode not in oc.MODES:
            raise VagnError(f"cast_mode must be one of {', '.join(oc.MODES)}, got '{cast_mode}'")
        self.world, self.demo, self.config = world, demo, config
        self.cast_mode = cast_mode
        #: returns farther than this (in the plane) from the laser take their cell's middle
        #: (`vagn.sim.occupancy.cast_scan`); inf: every return refined
        self.exact_within_m = math.inf
        self.scan_noise_std_m = float(scan_noise_std_m)
        self.frame = world.frame
        self.scan = world.scan
        self.cells = world.cells
        self.occupancy = np.ascontiguousarray(world.occupancy)
        self.poses = demo_poses(demo)
        self.has_demo_plan = world.plan_source == "demo"
        rate = config.move_base.controller_frequency
        self.step_dt_s = 1.0 / rate
        self.ticks_per_step = max(1, round(config.sim.physics_rate_hz / rate))
        self.physics_dt_s = self.step_dt_s / self.ticks_per_step
        self._tick_ns = round(1e9 * self.physics_dt_s)
        self.drive = DiffDrive(config.robot, self.physics_dt_s)
        self.footprint = np.asarray(config.robot.footprint, dtype=np.float64)
        self.goal_xy = world.goal_xy
        self._plans: dict[int, np.ndarray] = {}
        self._reset_done = False
        self.plan = world.plan

    @classmethod
    def open(cls, demo_dir: str | Path, config: Config, world_dir: str | Path | None = None,
             **kw: Any) -> RebuiltWorld:
        """The demo in `demo_dir` and its rebuilt world (default `demo_dir/world/`)."""
        from vagn.ingest.dataset import Demo

        demo = Demo.load(demo_dir)
        world = WorldMap.load(world_dir if world_dir is not None else world_dir_of(demo_dir))
        return cls(world, demo, config, **kw)

    # -- what move_base's loop reads of the world ---------------------------------------
    @cached_property
    def global_planner(self) -> GridPlanner:
        """navfn on the rebuilt grid to the goal (move_base's replanning)."""
        f = self.frame
        return GridPlanner(self.occupancy, (f.origin_x_m, f.origin_y_m), f.resolution_m,
                           self.world.points, self.goal_xy, self.config.robot,
                           self.config.sim.global_planner, where=self.world._where)

    @property
    def laser_geometry(self) -> LaserGeometry:
        return self.scan.laser

    @property
    def laser_mount(self) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
        return self.scan.mount_xyz_m, self.scan.mount_xyzw

    def plan_for(self, step: int) -> np.ndarray:
        """The plan a start at demo step `step` gets: the demo's recorded plan from that step
        on, or (no recorded plan) navfn on the grid from that step's pose."""
        if step not in self._plans:
            plan: np.ndarray | None
            if self.has_demo_plan:
                plan = demo_plan_from(self.demo, step)
            else:
                x, y = self.poses[step, :2]
                plan = self.global_planner.plan_from(float(x), float(y), snap_m=START_SNAP_M)
            self._plans[step] = self.world.plan if plan is None or len(plan) < 2 else plan
        return self._plans[step]

    # -- the episode ------------------------------------------------------------------
    def reset(self, seed: int = 0, *, step: int = 0,
              pose: tuple[float, float, float] | None = None,
              velocity: tuple[float, float] | None = None) -> Observation:
        """Start at demo step `step`: its pose and measured (v, ω), its plan, its time;
        `pose` / `velocity` replace the step's. `seed` draws the scan noise (if any)."""
        if not 0 <= step < self.demo.num_steps:
            raise VagnError(f"reset: step {step} is outside the demo's {self.demo.num_steps}")
        x, y, yaw = (float(v) for v in (self.poses[step] if pose is None else pose))
        if velocity is None:
            vel = self.demo.velocity[step]
            velocity = (float(vel[0]), float(vel[2]))
        self.state = RobotState(x, y, yaw, float(velocity[0]), float(velocity[1]))
        self.plan = self.plan_for(step)
        self.start_step = step
        self.t0_ns = int(self.demo.stamp_ns[step])
        self.step_index = 0
        self.collided = False
        self.entered_unknown = False
        self.unknown_ticks = 0
        self._rng = np.random.default_rng(np.random.SeedSequence(seed))
        self._reset_done = True
        self._contact()
        return self._observe()

    def step(self, v_mps: float, w_radps: float) -> StepResult:
        """Apply (v, ω) for one control cycle; collided and entered_unknown are sticky."""
        if not self._reset_done:
            raise RuntimeError("call reset() before step()")
        ticks = []
        t_ns = self.stamp_ns(self.step_index)
        for k in range(1, self.ticks_per_step + 1):
            self.state = self.drive.step(self.state, v_mps, w_radps)
            ticks.append((t_ns + k * self._tick_ns, self.state))
            self._contact()
        self.step_index += 1
        return StepResult(self._observe(), self.collided, self.reached_goal, ticks,
                          self.entered_unknown)

    def _contact(self) -> None:
        s = self.state
        hit, unknown = oc.footprint_contact(s.x_m, s.y_m, s.yaw_rad, self.footprint,
                                            self.occupancy, self.cells, self.frame)
        self.collided |= hit
        if unknown:
            self.entered_unknown = True
            self.unknown_ticks += 1

    # -- state ------------------------------------------------------------------------
    @property
    def pose(self) -> np.ndarray:
        s = self.state
        return np.array([s.x_m, s.y_m, s.yaw_rad])

    @property
    def reached_goal(self) -> bool:
        gx, gy = self.goal_xy
        return math.hypot(self.state.x_m - gx, self.state.y_m - gy) <= (
            self.config.sim.goal_tolerance_m)

    def stamp_ns(self, step: int) -> int:
        return self.t0_ns + step * self.ticks_per_step * self._tick_ns

    def cast(self, pose: np.ndarray | tuple[float, float, float]) -> np.ndarray:
        """The scan (float32 ranges) from the robot at `pose`, without noise."""
        x, y, yaw = (float(v) for v in np.asarray(pose, dtype=np.float64).reshape(3))
        (lx, ly), = oc.laser_origins(np.array([[x, y, yaw]]), self.scan.mount_xy)
        return oc.cast_scan(lx, ly, yaw, self.scan.directions, self.occupancy, self.cells,
                            self.frame, self.scan.range_min_m, self.scan.range_max_m,
                            self.world.manifest["mapper"]["point_spacing_m"], self.cast_mode,
                            self.exact_within_m)

    def _observe(self) -> Observation:
        ranges = self.cast(self.pose)
        if self.scan_noise_std_m > 0:
            noisy = ranges + self._rng.normal(0.0, self.scan_noise_std_m, ranges.shape)
            bad = (noisy < self.scan.range_min_m) | (noisy >= self.scan.range_max_m)
            ranges = np.where(bad, np.inf, noisy).astype(np.float32)
        return Observation(step=self.step_index, stamp_ns=self.stamp_ns(self.step_index),
                           state=self.state, scan_ranges_m=ranges, image=None, context=-1,
                           terrain=-1)


@dataclass(frozen=True, eq=False)
class Rollout:
    """One drive in a rebuilt world, step by step (the world's frame); the last row is the
    state it ended in, with command (0, 0)."""

    outcome: str  #: "goal" | "collision" | "timeout" | "aborted" | "stalled"
    times_s: np.ndarray  #: N, since the start
    poses: np.ndarray  #: N×3
    velocities: np.ndarray  #: N×2 measured (v, ω)
    commands: np.ndarray  #: N×2
    entered_unknown: bool
    unknown_ticks: int
    meta: dict[str, Any] = field(default_factory=dict)


def drive(world: RebuiltWorld, controller: _Controller, seed: int = 0, *, step: int = 0,
          time_limit_s: float = 120.0, stall_timeout_s: float | None = None,
          stall_distance_m: float = 0.05,
          until: Callable[[Observation], bool] | None = None,
          pose: tuple[float, float, float] | None = None) -> Rollout:
    """Drive `controller` (the evaluation's controller protocol: reset, command, optionally
    attach and aborted) from demo step `step` (at `pose` instead of the step's, if given)
    until the goal, a collision, move_base's abort, `until(observation)`, a stall
    (`stall_timeout_s` within `stall_distance_m`) or the time limit — the loop of
    `vagn.eval.closed_loop.run_trial`, in a rebuilt world."""
    obs = world.reset(seed, step=step, pose=pose)
    attach = getattr(controller, "attach", None)
    if callable(attach):
        attach(world)
    controller.reset(seed)
    rows: list[tuple[Observation, tuple[float, float]]] = []
    outcome = "timeout"
    anchor, anchor_t = (obs.state.x_m, obs.state.y_m), 0.0
    t0 = obs.stamp_ns
    for _ in range(max(1, math.ceil(time_limit_s / world.step_dt_s - 1e-9))):
        t = (obs.stamp_ns - t0) / 1e9
        if stall_timeout_s is not None:
            if math.hypot(obs.state.x_m - anchor[0], obs.state.y_m - anchor[1]) > (
                    stall_distance_m):
                anchor, anchor_t = (obs.state.x_m, obs.state.y_m), t
            elif t - anchor_t >= stall_timeout_s:
                outcome = "stalled"
                break
        if until is not None and until(obs):
            outcome = "until"
            break
        v, w = (float(c) for c in controller.command(obs, t, world.plan))
        if getattr(controller, "aborted", False):
            outcome = "aborted"
            break
        rows.append((obs, (v, w)))
        result = world.step(v, w)
        obs = result.observation
        if result.collided:
            outcome = "collision"
            break
        if result.reached_goal:
            outcome = "goal"
            break
    rows.append((obs, (0.0, 0.0)))
    return Rollout(
        outcome=outcome,
        times_s=np.array([(o.stamp_ns - t0) / 1e9 for o, _ in rows]),
        poses=np.array([o.pose for o, _ in rows]).reshape(-1, 3),
        velocities=np.array([(o.state.v_mps, o.state.w_radps) for o, _ in rows]).reshape(-1, 2),
        commands=np.array([c for _, c in rows], dtype=np.float64).reshape(-1, 2),
        entered_unknown=world.entered_unknown, unknown_ticks=world.unknown_ticks,
        meta={"start_step": step, "seed": seed},
    )
