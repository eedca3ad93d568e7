"""Footprint geometry in the simulator: where the robot's polygon is, whether it touches a bin or
a wall, and how far it is from each bin's surface (the clearance the demonstrator keeps and the
evaluation measures). Vectorized over poses and obstacles.
"""

from __future__ import annotations

import numpy as np


def footprint_at(poses: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """The polygon (P×2, robot frame) placed at poses (N×3 x, y, yaw): N×P×2 in the map frame."""
    poses = np.atleast_2d(np.asarray(poses, dtype=np.float64))
    polygon = np.asarray(polygon, dtype=np.float64)
    c, s = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
    x = poses[:, 0:1] + c * polygon[None, :, 0] - s * polygon[None, :, 1]
    y = poses[:, 1:2] + s * polygon[None, :, 0] + c * polygon[None, :, 1]
    return np.stack([x, y], axis=-1)


def point_segment_distance(points: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Distance from points (...×2) to segments (S×4): ...×S."""
    p = np.asarray(points, dtype=np.float64)[..., None, :]
    a, b = segments[:, 0:2], segments[:, 2:4]
    ab = b - a
    denom = np.maximum((ab * ab).sum(-1), 1e-18)
    t = np.clip(((p - a) * ab).sum(-1) / denom, 0.0, 1.0)
    closest = a + t[..., None] * ab
    return np.asarray(np.linalg.norm(p - closest, axis=-1))


def _edges(polygons: np.ndarray) -> np.ndarray:
    """N×P×2 polygons → N×P×4 edges (x0, y0, x1, y1)."""
    return np.concatenate([polygons, np.roll(polygons, -1, axis=1)], axis=-1)


def _inside(points: np.ndarray, polygons: np.ndarray) -> np.ndarray:
    """Crossing-number test: points (N×M×2) against one polygon per row (N×P×2) → N×M bools."""
    px, py = points[..., 0][..., None], points[..., 1][..., None]  # N×M×1
    x0, y0 = polygons[:, None, :, 0], polygons[:, None, :, 1]  # N×1×P
    x1, y1 = np.roll(x0, -1, axis=-1), np.roll(y0, -1, axis=-1)
    crosses = (y0 > py) != (y1 > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_at = x0 + (py - y0) * (x1 - x0) / (y1 - y0)
    return np.asarray((crosses & (px < x_at)).sum(-1) % 2 == 1)


def circle_clearance(poses: np.ndarray, polygon: np.ndarray, circles: np.ndarray) -> np.ndarray:
    """Distance from the footprint at each pose to each circle's surface (N×K, m); negative
    when they overlap (a circle centre inside the footprint counts as overlap)."""
    feet = footprint_at(poses, polygon)  # N×P×2
    n, k = len(feet), len(circles)
    if k == 0:
        return np.zeros((n, 0))
    centres = np.broadcast_to(circles[None, :, :2], (n, k, 2))
    edges = _edges(feet)  # N×P×4
    # distance from every centre to every edge of its row's polygon
    p = centres[:, :, None, :]  # N×K×1×2
    a, b = edges[:, None, :, 0:2], edges[:, None, :, 2:4]  # N×1×P×2
    ab = b - a
    t = np.clip(((p - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-18), 0.0, 1.0)
    dist = np.linalg.norm(p - (a + t[..., None] * ab), axis=-1).min(-1)  # N×K
    dist = np.where(_inside(centres, feet), -dist, dist)
    return np.asarray(dist - circles[None, :, 2])


def segments_cross(s: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Whether segments s (...×4) and t (...×4), broadcast, intersect (touching counts)."""

    def orient(ax: np.ndarray, ay: np.ndarray, bx: np.ndarray, by: np.ndarray,
               cx: np.ndarray, cy: np.ndarray) -> np.ndarray:
        return np.sign((bx - ax) * (cy - ay) - (by - ay) * (cx - ax))

    o1 = orient(s[..., 0], s[..., 1], s[..., 2], s[..., 3], t[..., 0], t[..., 1])
    o2 = orient(s[..., 0], s[..., 1], s[..., 2], s[..., 3], t[..., 2], t[..., 3])
    o3 = orient(t[..., 0], t[..., 1], t[..., 2], t[..., 3], s[..., 0], s[..., 1])
    o4 = orient(t[..., 0], t[..., 1], t[..., 2], t[..., 3], s[..., 2], s[..., 3])
    proper = (o1 * o2 <= 0) & (o3 * o4 <= 0)
    # collinear pieces only touch when their boxes overlap
    collinear = (o1 == 0) & (o2 == 0)
    boxes = (
        (np.minimum(s[..., 0], s[..., 2]) <= np.maximum(t[..., 0], t[..., 2]))
        & (np.minimum(t[..., 0], t[..., 2]) <= np.maximum(s[..., 0], s[..., 2]))
        & (np.minimum(s[..., 1], s[..., 3]) <= np.maximum(t[..., 1], t[..., 3]))
        & (np.minimum(t[..., 1], t[..., 3]) <= np.maximum(s[..., 1], s[..., 3]))
    )
    return np.asarray(np.where(collinear, boxes, proper))


def wall_clearance(poses: np.ndarray, polygon: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Distance from the footprint at each pose to the nearest wall (N, m); 0 when touching."""
    feet = footprint_at(poses, polygon)
    n = len(feet)
    if len(segments) == 0:
        return np.full(n, np.inf)
    edges = _edges(feet)  # N×P×4
    crossing = segments_cross(edges[:, :, None, :], segments[None, None, :, :]).any(axis=(1, 2))
    wall_ends = np.concatenate([segments[:, 0:2], segments[:, 2:4]])  # 2S×2
    d_vertices = point_segment_distance(feet, segments).min(axis=(1, 2))
    d_ends = point_segment_distance(wall_ends, edges.reshape(-1, 4)).reshape(
        len(wall_ends), n, -1
    ).min(axis=(0, 2))
    ends_inside = _inside(np.broadcast_to(wall_ends, (n, *wall_ends.shape)), feet).any(-1)
    return np.asarray(np.where(crossing | ends_inside, 0.0, np.minimum(d_vertices, d_ends)))


def collides(pose: np.ndarray, polygon: np.ndarray, circles: np.ndarray,
             segments: np.ndarray) -> bool:
    """Any overlap of the footprint at `pose` with a bin or a wall."""
    pose = np.asarray(pose, dtype=np.float64)[None, :]
    if len(circles) and bool((circle_clearance(pose, polygon, circles) <= 0.0).any()):
        return True
    return bool(len(segments) and wall_clearance(pose, polygon, segments)[0] <= 0.0)
