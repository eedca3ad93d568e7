"""ROS message → numpy, one function per message type.

Conventions: times in integer nanoseconds, poses as (x, y, yaw), images as RGB uint8 H×W×3.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from vagn.errors import VagnError

SUPPORTED_ENCODINGS = ("rgb8", "bgr8", "rgba8", "bgra8", "mono8")

SCAN_TYPE = "sensor_msgs/msg/LaserScan"
CLOUD_TYPE = "sensor_msgs/msg/PointCloud2"
IMAGE_TYPE = "sensor_msgs/msg/Image"
COMPRESSED_TYPE = "sensor_msgs/msg/CompressedImage"
TWIST_TYPE = "geometry_msgs/msg/Twist"
TWIST_STAMPED_TYPE = "geometry_msgs/msg/TwistStamped"
ODOM_TYPE = "nav_msgs/msg/Odometry"
PATH_TYPE = "nav_msgs/msg/Path"
TF_TYPES = ("tf2_msgs/msg/TFMessage", "tf/msg/tfMessage")


def header_stamp_ns(msg: Any) -> int:
    """The header stamp in ns (0 when the publisher left it unset)."""
    st = msg.header.stamp
    return int(st.sec) * 1_000_000_000 + int(st.nanosec)


def yaw_of(qx: float, qy: float, qz: float, qw: float) -> float:
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


@dataclass(frozen=True)
class ScanGeometry:
    """The fixed geometry of a laser stream (ROS's LaserScan fields)."""

    frame_id: str
    num_beams: int
    angle_min_rad: float
    angle_increment_rad: float
    range_min_m: float
    range_max_m: float

    def matches(self, other: ScanGeometry) -> bool:
        return (
            self.num_beams == other.num_beams
            and abs(self.angle_min_rad - other.angle_min_rad) < 1e-6
            and abs(self.angle_increment_rad - other.angle_increment_rad) < 1e-9
        )


def scan_ranges(msg: Any) -> tuple[np.ndarray, ScanGeometry]:
    """Ranges with every reading costmap_2d would not mark set to +inf.

    costmap_2d projects a scan with laser_geometry, which drops NaN, ±inf and readings outside
    [range_min, range_max): no obstacle is marked there (and with the default
    `inf_is_valid: false`, no clearing ray is cast either). We keep those beams as +inf.
    """
    ranges = np.array(msg.ranges, dtype=np.float32)
    geometry = ScanGeometry(
        frame_id=msg.header.frame_id,
        num_beams=len(ranges),
        angle_min_rad=float(msg.angle_min),
        angle_increment_rad=float(msg.angle_increment),
        range_min_m=float(msg.range_min),
        range_max_m=float(msg.range_max),
    )
    with np.errstate(invalid="ignore"):
        invalid = ~np.isfinite(ranges) | (ranges < msg.range_min) | (ranges >= msg.range_max)
    ranges[invalid] = np.inf
    return ranges, geometry


def image_rgb(msg: Any, size_hw: tuple[int, int], topic: str) -> np.ndarray:
    """A sensor_msgs/Image as RGB uint8 resized to `size_hw` (cv2's area interpolation)."""
    enc = msg.encoding.lower()
    channels = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4, "mono8": 1}.get(enc)
    if channels is None:
        raise VagnError(
            f"{topic}: unsupported image encoding '{msg.encoding}' "
            f"(supported: {', '.join(SUPPORTED_ENCODINGS)}, or CompressedImage jpeg/png)"
        )
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.asarray(msg.data, dtype=np.uint8)
    if h == 0 or w == 0 or step < w * channels or len(data) < h * step:
        raise VagnError(f"{topic}: malformed image ({w}×{h}, step {step}, {len(data)} bytes)")
    pixels = data[: h * step].reshape(h, step)[:, : w * channels].reshape(h, w, channels)
    code = {
        "rgb8": None,
        "bgr8": cv2.COLOR_BGR2RGB,
        "rgba8": cv2.COLOR_RGBA2RGB,
        "bgra8": cv2.COLOR_BGRA2RGB,
        "mono8": cv2.COLOR_GRAY2RGB,
    }[enc]
    return _resize(pixels if code is None else cv2.cvtColor(pixels, code), size_hw)


def compressed_rgb(msg: Any, size_hw: tuple[int, int], topic: str) -> np.ndarray:
    """A sensor_msgs/CompressedImage (jpeg/png) decoded with cv2, as RGB uint8 of `size_hw`."""
    data = np.asarray(msg.data, dtype=np.uint8)
    bgr = cv2.imdecode(data, cv2.IMREAD_COLOR) if len(data) else None
    if bgr is None:
        raise VagnError(
            f"{topic}: cannot decode compressed image (format '{msg.format}'; jpeg and png "
            "are supported)"
        )
    return _resize(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), size_hw)


def _resize(rgb: np.ndarray, size_hw: tuple[int, int]) -> np.ndarray:
    h, w = size_hw
    if rgb.shape[:2] == (h, w):
        return np.ascontiguousarray(rgb)
    interp = cv2.INTER_AREA if rgb.shape[0] >= h else cv2.INTER_LINEAR
    return cv2.resize(rgb, (w, h), interpolation=interp)


def twist_command(msg: Any, msgtype: str) -> tuple[float, float]:
    """(v_mps, w_radps) of a Twist or TwistStamped."""
    tw = msg.twist if msgtype == TWIST_STAMPED_TYPE else msg
    return float(tw.linear.x), float(tw.angular.z)


def odometry(msg: Any) -> tuple[float, float, float, float, float, float]:
    """(x, y, yaw) in the odometry frame and (vx, vy, vth) in the child (robot) frame."""
    p = msg.pose.pose.position
    q = msg.pose.pose.orientation
    t = msg.twist.twist
    return (
        float(p.x),
        float(p.y),
        yaw_of(q.x, q.y, q.z, q.w),
        float(t.linear.x),
        float(t.linear.y),
        float(t.angular.z),
    )


def path_poses(msg: Any) -> np.ndarray:
    """M×3 (x, y, yaw) of a nav_msgs/Path."""
    out = np.empty((len(msg.poses), 3), dtype=np.float64)
    for i, ps in enumerate(msg.poses):
        p, q = ps.pose.position, ps.pose.orientation
        out[i] = (p.x, p.y, yaw_of(q.x, q.y, q.z, q.w))
    return out


def transforms(
    msg: Any,
) -> list[tuple[str, str, int, tuple[float, float, float], tuple[float, float, float, float]]]:
    """(parent, child, stamp_ns, translation xyz, quaternion xyzw) of a TF message."""
    out = []
    for tf in msg.transforms:
        t, q = tf.transform.translation, tf.transform.rotation
        out.append(
            (
                tf.header.frame_id.lstrip("/"),
                tf.child_frame_id.lstrip("/"),
                header_stamp_ns(tf),
                (t.x, t.y, t.z),
                (q.x, q.y, q.z, q.w),
            )
        )
    return out


_POINTFIELD_DTYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}


def cloud_xyz(msg: Any, topic: str) -> np.ndarray:
    """N×3 float64 points of a PointCloud2 (NaN points removed)."""
    fields = {f.name: f for f in msg.fields}
    if not all(k in fields for k in "xyz"):
        raise VagnError(f"{topic}: PointCloud2 without x, y, z fields")
    order = ">" if msg.is_bigendian else "<"
    dtype = np.dtype(
        {
            "names": list("xyz"),
            "formats": [order + _POINTFIELD_DTYPES[fields[k].datatype] for k in "xyz"],
            "offsets": [fields[k].offset for k in "xyz"],
            "itemsize": msg.point_step,
        }
    )
    n = int(msg.width) * int(msg.height)
    data = np.asarray(msg.data, dtype=np.uint8)
    rows = data.reshape(int(msg.height), int(msg.row_step))[:, : int(msg.width) * msg.point_step]
    pts = np.frombuffer(np.ascontiguousarray(rows).tobytes(), dtype=dtype, count=n)
    xyz = np.stack([pts["x"], pts["y"], pts["z"]], axis=1).astype(np.float64)
    return xyz[np.isfinite(xyz).all(axis=1)]
