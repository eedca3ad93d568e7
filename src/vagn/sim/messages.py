"""Build ROS messages (rosbags typestore objects) from numpy data, for either ROS version.

ROS1 and ROS2 differ here only in `std_msgs/Header` (ROS1 has `seq`), so every builder takes the
typestore of the bag being written.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import cv2
import numpy as np
from rosbags.typesys.store import Typestore


def _is_ros1(ts: Typestore) -> bool:
    return any(name == "seq" for name, _ in ts.fielddefs["std_msgs/msg/Header"][1])


def stamp(ts: Typestore, stamp_ns: int) -> Any:
    return ts.types["builtin_interfaces/msg/Time"](
        sec=int(stamp_ns // 1_000_000_000), nanosec=int(stamp_ns % 1_000_000_000)
    )


def header(ts: Typestore, stamp_ns: int, frame_id: str, seq: int = 0) -> Any:
    cls = ts.types["std_msgs/msg/Header"]
    if _is_ros1(ts):
        return cls(seq=seq, stamp=stamp(ts, stamp_ns), frame_id=frame_id)
    return cls(stamp=stamp(ts, stamp_ns), frame_id=frame_id)


def _vec3(ts: Typestore, x: float = 0.0, y: float = 0.0, z: float = 0.0) -> Any:
    return ts.types["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z))


def _quat_yaw(ts: Typestore, yaw: float) -> Any:
    return ts.types["geometry_msgs/msg/Quaternion"](
        x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0)
    )


def _pose(ts: Typestore, x: float, y: float, yaw: float) -> Any:
    point = ts.types["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0)
    return ts.types["geometry_msgs/msg/Pose"](position=point, orientation=_quat_yaw(ts, yaw))


def laser_scan(
    ts: Typestore,
    stamp_ns: int,
    frame_id: str,
    ranges: np.ndarray,
    angle_min: float,
    angle_increment: float,
    range_min: float,
    range_max: float,
) -> Any:
    ranges = np.asarray(ranges, dtype=np.float32)
    return ts.types["sensor_msgs/msg/LaserScan"](
        header=header(ts, stamp_ns, frame_id),
        angle_min=float(angle_min),
        angle_max=float(angle_min + angle_increment * (len(ranges) - 1)),
        angle_increment=float(angle_increment),
        time_increment=0.0,
        scan_time=0.0,
        range_min=float(range_min),
        range_max=float(range_max),
        ranges=ranges,
        intensities=np.zeros(0, dtype=np.float32),
    )


def image(
    ts: Typestore, stamp_ns: int, frame_id: str, rgb: np.ndarray, encoding: str = "rgb8"
) -> Any:
    """A sensor_msgs/Image from an H×W×3 RGB uint8 array, converted to `encoding`."""
    conversions = {
        "rgb8": lambda a: a,
        "bgr8": lambda a: a[..., ::-1],
        "rgba8": lambda a: np.concatenate([a, np.full(a.shape[:2] + (1,), 255, np.uint8)], -1),
        "bgra8": lambda a: np.concatenate(
            [a[..., ::-1], np.full(a.shape[:2] + (1,), 255, np.uint8)], -1
        ),
        "mono8": lambda a: cv2.cvtColor(np.ascontiguousarray(a), cv2.COLOR_RGB2GRAY)[..., None],
    }
    pixels = np.ascontiguousarray(conversions[encoding](rgb)) if encoding in conversions else rgb
    h, w = rgb.shape[:2]
    channels = pixels.shape[2] if pixels.ndim == 3 else 1
    return ts.types["sensor_msgs/msg/Image"](
        header=header(ts, stamp_ns, frame_id),
        height=h,
        width=w,
        encoding=encoding,
        is_bigendian=0,
        step=w * channels * pixels.itemsize,
        data=np.frombuffer(pixels.tobytes(), dtype=np.uint8),
    )


def compressed_image(
    ts: Typestore, stamp_ns: int, frame_id: str, rgb: np.ndarray, fmt: str = "jpeg"
) -> Any:
    ok, buf = cv2.imencode(
        ".jpg" if fmt == "jpeg" else ".png", np.ascontiguousarray(rgb[..., ::-1])
    )
    assert ok
    return ts.types["sensor_msgs/msg/CompressedImage"](
        header=header(ts, stamp_ns, frame_id),
        format=fmt,
        data=np.frombuffer(buf.tobytes(), dtype=np.uint8),
    )


def twist(ts: Typestore, v_mps: float, w_radps: float) -> Any:
    return ts.types["geometry_msgs/msg/Twist"](
        linear=_vec3(ts, v_mps), angular=_vec3(ts, z=w_radps)
    )


def twist_stamped(ts: Typestore, stamp_ns: int, frame_id: str, v_mps: float, w_radps: float) -> Any:
    return ts.types["geometry_msgs/msg/TwistStamped"](
        header=header(ts, stamp_ns, frame_id), twist=twist(ts, v_mps, w_radps)
    )


def odometry(
    ts: Typestore,
    stamp_ns: int,
    frame_id: str,
    child_frame_id: str,
    pose_xyyaw: Sequence[float],
    twist_vx_vy_vth: Sequence[float],
) -> Any:
    x, y, yaw = pose_xyyaw
    vx, vy, vth = twist_vx_vy_vth
    cov = np.zeros(36, dtype=np.float64)
    pose = ts.types["geometry_msgs/msg/PoseWithCovariance"](
        pose=_pose(ts, x, y, yaw), covariance=cov
    )
    tw = ts.types["geometry_msgs/msg/Twist"](linear=_vec3(ts, vx, vy), angular=_vec3(ts, z=vth))
    twc = ts.types["geometry_msgs/msg/TwistWithCovariance"](twist=tw, covariance=cov.copy())
    return ts.types["nav_msgs/msg/Odometry"](
        header=header(ts, stamp_ns, frame_id), child_frame_id=child_frame_id, pose=pose, twist=twc
    )


def path(ts: Typestore, stamp_ns: int, frame_id: str, poses_xyyaw: np.ndarray) -> Any:
    poses = [
        ts.types["geometry_msgs/msg/PoseStamped"](
            header=header(ts, stamp_ns, frame_id), pose=_pose(ts, x, y, yaw)
        )
        for x, y, yaw in np.asarray(poses_xyyaw, dtype=np.float64)
    ]
    return ts.types["nav_msgs/msg/Path"](header=header(ts, stamp_ns, frame_id), poses=poses)


def transform_stamped(
    ts: Typestore,
    stamp_ns: int,
    parent: str,
    child: str,
    translation: Sequence[float],
    quaternion_xyzw: Sequence[float] = (0.0, 0.0, 0.0, 1.0),
) -> Any:
    qx, qy, qz, qw = quaternion_xyzw
    q = ts.types["geometry_msgs/msg/Quaternion"](x=float(qx), y=float(qy), z=float(qz), w=float(qw))
    tf = ts.types["geometry_msgs/msg/Transform"](translation=_vec3(ts, *translation), rotation=q)
    return ts.types["geometry_msgs/msg/TransformStamped"](
        header=header(ts, stamp_ns, parent), child_frame_id=child, transform=tf
    )


def tf_message(
    ts: Typestore, transforms: list[Any], msgtype: str = "tf2_msgs/msg/TFMessage"
) -> Any:
    return ts.types[msgtype](transforms=transforms)


def point_cloud(ts: Typestore, stamp_ns: int, frame_id: str, xyz: np.ndarray) -> Any:
    """An unorganised PointCloud2 with float32 x, y, z fields (and a padding float)."""
    xyz = np.asarray(xyz, dtype=np.float32)
    points = np.zeros((len(xyz), 4), dtype=np.float32)
    points[:, :3] = xyz
    field_cls = ts.types["sensor_msgs/msg/PointField"]
    fields = [field_cls(name=n, offset=4 * i, datatype=7, count=1) for i, n in enumerate("xyz")]
    return ts.types["sensor_msgs/msg/PointCloud2"](
        header=header(ts, stamp_ns, frame_id),
        height=1,
        width=len(xyz),
        fields=fields,
        is_bigendian=False,
        point_step=16,
        row_step=16 * len(xyz),
        data=np.frombuffer(points.tobytes(), dtype=np.uint8),
        is_dense=True,
    )


def pose_stamped(ts: Typestore, stamp_ns: int, frame_id: str, x: float, y: float,
                 yaw: float) -> Any:
    return ts.types["geometry_msgs/msg/PoseStamped"](
        header=header(ts, stamp_ns, frame_id), pose=_pose(ts, x, y, yaw)
    )


def string(ts: Typestore, text: str) -> Any:
    return ts.types["std_msgs/msg/String"](data=text)
