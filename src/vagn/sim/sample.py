"""A scripted sample recording: a Jackal-like robot driving laps of a stadium-shaped track past
bins, written to a real bag with every topic a Jackal demonstration has.

This is the small generated bag that `make demo`, the ingest tests and the ingest benchmark use
until the full simulator (`vagn simulate`) replaces it as the default demonstration. Its
"demonstrator" is a pure-pursuit follower of the track that drives slower on grass and near bins.

Topics: /front/scan (LaserScan, laser mounted 0.12 m ahead of base_link), /camera/image_raw
(Image rgb8, or /camera/image_raw/compressed), /joy_teleop/cmd_vel (Twist, the human's command),
/odom (Odometry), /move_base/NavfnROS/plan (Path in `map`, republished every 5 s),
/tf (map→odom from a localizer, odom→base_link), /tf_static (base_link→front_laser, →camera).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vagn.sim import messages as m
from vagn.sim.bagwrite import BagWriter, Storage

T0_NS = 1_700_000_000_000_000_000
LASER_OFFSET = (0.12, 0.0, 0.2)
MAP_TO_ODOM = (0.5, -0.3, 0.05)  # x, y, yaw: where the odometry frame sits in the map
WALLS = (-12.0, 12.0, -7.0, 7.0)  # x_min, x_max, y_min, y_max


@dataclass(frozen=True)
class SampleSpec:
    duration_s: float = 60.0
    scan_rate_hz: float = 10.0
    camera_rate_hz: float = 10.0
    image_size: tuple[int, int] = (120, 160)  #: raw camera resolution (H, W)
    compressed: bool = False
    num_beams: int = 720
    range_max_m: float = 8.0
    seed: int = 0


def track(spacing_m: float = 0.05) -> np.ndarray:
    """The closed stadium track (straights of 12 m, bends of radius 4 m), M×3 (x, y, yaw)."""
    half, radius = 6.0, 4.0
    length = 4 * half + 2 * math.pi * radius
    s = np.arange(0.0, length, spacing_m)
    pts = np.empty((len(s), 3))
    for i, si in enumerate(s):
        if si < 2 * half:  # bottom straight, heading +x
            pts[i] = (-half + si, -radius, 0.0)
        elif si < 2 * half + math.pi * radius:  # right bend
            a = (si - 2 * half) / radius - math.pi / 2
            pts[i] = (half + radius * math.cos(a), radius * math.sin(a), a + math.pi / 2)
        elif si < 4 * half + math.pi * radius:  # top straight, heading -x
            pts[i] = (half - (si - 2 * half - math.pi * radius), radius, math.pi)
        else:  # left bend
            a = (si - 4 * half - math.pi * radius) / radius + math.pi / 2
            pts[i] = (-half + radius * math.cos(a), radius * math.sin(a), a + math.pi / 2)
    pts[:, 2] = np.arctan2(np.sin(pts[:, 2]), np.cos(pts[:, 2]))
    return pts


def bins(path: np.ndarray) -> np.ndarray:
    """Bins beside the track: K×4 (x, y, radius, hostile 0/1), alternating sides every ~4 m."""
    out = []
    for k, i in enumerate(range(40, len(path), 80)):
        x, y, yaw = path[i]
        side = 1.0 if k % 2 else -1.0
        off = 1.1 + 0.2 * (k % 3)
        out.append((x - side * off * math.sin(yaw), y + side * off * math.cos(yaw), 0.25, k % 2))
    return np.asarray(out)


def cast_rays(
    origin: np.ndarray, angles: np.ndarray, circles: np.ndarray, range_max: float
) -> np.ndarray:
    """Distance along each ray to the nearest circle or wall (inf beyond range_max)."""
    d = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    oc = origin[None, :] - circles[:, :2]  # K×2
    b = d @ oc.T  # B×K
    cc = (oc**2).sum(1) - circles[:, 2] ** 2
    disc = b**2 - cc[None, :]
    with np.errstate(invalid="ignore"):
        t = -b - np.sqrt(disc)
    t = np.where((disc >= 0) & (t > 0), t, np.inf).min(axis=1, initial=np.inf)
    x0, x1, y0, y1 = WALLS
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = np.where(d[:, 0] > 0, (x1 - origin[0]) / d[:, 0], (x0 - origin[0]) / d[:, 0])
        ty = np.where(d[:, 1] > 0, (y1 - origin[1]) / d[:, 1], (y0 - origin[1]) / d[:, 1])
    walls = np.minimum(np.where(tx > 0, tx, np.inf), np.where(ty > 0, ty, np.inf))
    r = np.minimum(t, walls)
    return np.where(r <= range_max, r, np.inf)


def render(
    pose: np.ndarray, circles: np.ndarray, size: tuple[int, int], rng: np.random.Generator
) -> np.ndarray:
    """A cheap forward view: sky, the ground's terrain (grass left of x=0, cement right), and
    bins as coloured boxes (orange hostile, blue nonhostile) scaled by distance."""
    h, w = size
    img = np.empty((h, w, 3), dtype=np.float32)
    horizon = h // 3
    img[:horizon] = np.linspace(170, 230, horizon)[:, None, None] * np.array([0.55, 0.75, 1.0])
    grass = pose[0] < 0
    ground = np.array([60, 140, 50]) if grass else np.array([150, 150, 145])
    texture = rng.normal(0.0, 25.0 if grass else 8.0, (h - horizon, w, 1))
    img[horizon:] = ground + texture
    focal = w / 2.0 / math.tan(math.radians(45))
    rel = circles[:, :2] - pose[:2]
    dist = np.hypot(rel[:, 0], rel[:, 1])
    bearing = np.arctan2(rel[:, 1], rel[:, 0]) - pose[2]
    bearing = np.arctan2(np.sin(bearing), np.cos(bearing))
    for k in np.argsort(-dist):  # far to near: near bins occlude far ones
        if abs(bearing[k]) > math.radians(50) or dist[k] < 0.3:
            continue
        u = w / 2.0 - focal * math.tan(bearing[k])
        half_w = focal * circles[k, 2] / dist[k]
        top = horizon - focal * 0.3 / dist[k]
        bottom = horizon + focal * 0.3 / dist[k]
        c0, c1 = int(max(0, u - half_w)), int(min(w, u + half_w))
        r0, r1 = int(max(0, top)), int(min(h, bottom))
        colour = (240, 120, 20) if circles[k, 3] else (30, 70, 220)
        img[r0:r1, c0:c1] = colour
    img *= rng.uniform(0.85, 1.15)
    return np.clip(img, 0, 255).astype(np.uint8)


def write_sample_bag(
    path: str | Path, storage: Storage = "ros1", spec: SampleSpec | None = None
) -> Path:
    spec = spec or SampleSpec()
    path = Path(path)
    rng = np.random.default_rng(spec.seed)
    plan = track()
    circles = bins(plan)
    angles_laser = -math.pi + (2 * math.pi / spec.num_beams) * np.arange(spec.num_beams)
    ox, oy, oyaw = MAP_TO_ODOM
    co, so = math.cos(oyaw), math.sin(oyaw)

    def map_to_odom(x: float, y: float, yaw: float) -> tuple[float, float, float]:
        dx, dy = x - ox, y - oy
        return co * dx + so * dy, -so * dx + co * dy, yaw - oyaw

    dt = 0.02
    state = np.array([plan[0, 0], plan[0, 1], plan[0, 2], 0.0, 0.0])  # x, y, yaw (map), v, w
    cmd = (0.0, 0.0)
    with BagWriter(path, storage) as bag:
        ts = bag.typestore
        statics = [
            m.transform_stamped(ts, T0_NS, "base_link", "front_laser", LASER_OFFSET),
            m.transform_stamped(ts, T0_NS, "base_link", "camera", (0.2, 0.0, 0.35)),
        ]
        bag.write("/tf_static", T0_NS, m.tf_message(ts, statics))
        steps = int(spec.duration_s / dt)
        scan_every = max(1, round(1 / (spec.scan_rate_hz * dt)))
        cam_every = max(1, round(1 / (spec.camera_rate_hz * dt)))
        for k in range(steps):
            t = T0_NS + k * 20_000_000
            x, y, yaw, v, w = state
            if k % 2 == 0:  # the teleop joystick at 25 Hz
                cmd = _demonstrator(state, plan, circles, rng)
                bag.write("/joy_teleop/cmd_vel", t, m.twist(ts, *cmd))
            # acceleration-limited response, then integrate
            v += float(np.clip(cmd[0] - v, -2.0 * dt, 2.0 * dt))
            w += float(np.clip(cmd[1] - w, -6.0 * dt, 6.0 * dt))
            x += v * math.cos(yaw) * dt
            y += v * math.sin(yaw) * dt
            yaw = math.atan2(math.sin(yaw + w * dt), math.cos(yaw + w * dt))
            state = np.array([x, y, yaw, v, w])
            odom_pose = map_to_odom(x, y, yaw)
            bag.write("/odom", t, m.odometry(ts, t, "odom", "base_link", odom_pose, (v, 0.0, w)))
            tfs = [
                m.transform_stamped(
                    ts,
                    t,
                    "odom",
                    "base_link",
                    (odom_pose[0], odom_pose[1], 0.0),
                    (0, 0, math.sin(odom_pose[2] / 2), math.cos(odom_pose[2] / 2)),
                )
            ]
            if k % 5 == 0:
                tfs.append(
                    m.transform_stamped(
                        ts,
                        t,
                        "map",
                        "odom",
                        (ox, oy, 0.0),
                        (0, 0, math.sin(oyaw / 2), math.cos(oyaw / 2)),
                    )
                )
            bag.write("/tf", t, m.tf_message(ts, tfs))
            if k % 250 == 0:  # move_base republishes the global plan
                start = int(np.argmin(np.hypot(plan[:, 0] - x, plan[:, 1] - y)))
                lap = np.roll(plan, -start, axis=0)
                bag.write("/move_base/NavfnROS/plan", t, m.path(ts, t, "map", lap))
            if k % scan_every == 0:
                lx = x + LASER_OFFSET[0] * math.cos(yaw)
                ly = y + LASER_OFFSET[0] * math.sin(yaw)
                r = cast_rays(np.array([lx, ly]), angles_laser + yaw, circles, spec.range_max_m)
                r = r + rng.normal(0.0, 0.01, r.shape)
                bag.write(
                    "/front/scan",
                    t,
                    m.laser_scan(
                        ts,
                        t,
                        "front_laser",
                        r,
                        -math.pi,
                        2 * math.pi / spec.num_beams,
                        0.1,
                        spec.range_max_m,
                    ),
                )
            if k % cam_every == 1 % cam_every:
                img = render(np.array([x, y, yaw]), circles, spec.image_size, rng)
                if spec.compressed:
                    bag.write(
                        "/camera/image_raw/compressed", t, m.compressed_image(ts, t, "camera", img)
                    )
                else:
                    bag.write("/camera/image_raw", t, m.image(ts, t, "camera", img))
    return path


def _demonstrator(
    state: np.ndarray, plan: np.ndarray, circles: np.ndarray, rng: np.random.Generator
) -> tuple[float, float]:
    """Pure pursuit at 1 m lookahead; 0.8 m/s on grass, 1.4 m/s on cement, slower near bins."""
    x, y, yaw = state[:3]
    i = int(np.argmin(np.hypot(plan[:, 0] - x, plan[:, 1] - y)))
    gx, gy = plan[(i + 20) % len(plan), :2]
    alpha = math.atan2(gy - y, gx - x) - yaw
    alpha = math.atan2(math.sin(alpha), math.cos(alpha))
    speed = 0.8 if x < 0 else 1.4
    clearance = float(np.min(np.hypot(circles[:, 0] - x, circles[:, 1] - y) - circles[:, 2]))
    speed *= float(np.clip(clearance / 1.5, 0.5, 1.0))
    speed += float(rng.normal(0.0, 0.03))
    return speed, 2.0 * speed * math.sin(alpha) / 1.0 + float(rng.normal(0.0, 0.02))


def main() -> None:
    import argparse

    parser = argparse.ArgumentParser(description="write the scripted sample bag")
    parser.add_argument("out", type=Path)
    parser.add_argument(
        "--storage",
        default="ros1",
        choices=["ros1", "ros2-sqlite3", "ros2-mcap", "mcap-ros1", "mcap-ros2"],
    )
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--compressed", action="store_true")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if args.out.exists():
        parser.error(f"{args.out} exists")
    write_sample_bag(
        args.out,
        args.storage,
        SampleSpec(duration_s=args.duration, compressed=args.compressed, seed=args.seed),
    )
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
