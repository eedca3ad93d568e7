from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from tests.conftest import T0
from vagn.errors import VagnError
from vagn.ingest import convert
from vagn.sim import messages as m
from vagn.sim.bagwrite import ros1_typestore, ros2_typestore

TS = ros2_typestore()
RGB = np.random.default_rng(0).integers(0, 256, (12, 16, 3), dtype=np.uint8)


@pytest.mark.parametrize("encoding", ["rgb8", "bgr8", "rgba8", "bgra8"])
def test_colour_encodings_give_the_same_rgb(encoding: str) -> None:
    msg = m.image(TS, T0, "cam", RGB, encoding)
    np.testing.assert_array_equal(convert.image_rgb(msg, (12, 16), "/cam"), RGB)


def test_mono_and_row_padding_and_resize() -> None:
    msg = m.image(TS, T0, "cam", RGB, "mono8")
    grey = convert.image_rgb(msg, (12, 16), "/cam")
    assert grey.shape == (12, 16, 3) and np.all(grey[..., 0] == grey[..., 2])
    # a row stride larger than width*channels (as some drivers publish)
    padded = np.zeros((12, 16 * 3 + 4), dtype=np.uint8)
    padded[:, : 16 * 3] = RGB.reshape(12, -1)
    msg = m.image(TS, T0, "cam", RGB)
    msg.step = padded.shape[1]
    msg.data = padded.ravel()
    np.testing.assert_array_equal(convert.image_rgb(msg, (12, 16), "/cam"), RGB)
    small = convert.image_rgb(msg, (6, 8), "/cam")
    np.testing.assert_array_equal(small, cv2.resize(RGB, (8, 6), interpolation=cv2.INTER_AREA))


def test_unsupported_encoding_is_a_clear_error() -> None:
    msg = m.image(TS, T0, "cam", RGB)
    msg.encoding = "16UC1"
    with pytest.raises(VagnError, match="unsupported image encoding '16UC1'"):
        convert.image_rgb(msg, (12, 16), "/depth")


def test_compressed_png_is_lossless_and_garbage_fails() -> None:
    msg = m.compressed_image(TS, T0, "cam", RGB, "png")
    np.testing.assert_array_equal(convert.compressed_rgb(msg, (12, 16), "/c"), RGB)
    msg.data = np.frombuffer(b"not an image", dtype=np.uint8)
    with pytest.raises(VagnError, match="cannot decode"):
        convert.compressed_rgb(msg, (12, 16), "/c")


def test_scan_invalid_readings_become_inf() -> None:
    ranges = np.array([1.0, np.nan, np.inf, -np.inf, 0.05, 10.0, 30.0, 9.99], dtype=np.float32)
    msg = m.laser_scan(ros1_typestore(), T0, "laser", ranges, -1.0, 0.1, 0.1, 10.0)
    out, geometry = convert.scan_ranges(msg)
    assert out.tolist()[0] == pytest.approx(1.0)
    assert np.isinf(out[1:7]).all() and out[7] == pytest.approx(9.99)
    assert geometry.num_beams == 8 and geometry.frame_id == "laser"


def test_odometry_and_path_and_transforms() -> None:
    odom = m.odometry(TS, T0, "odom", "base_link", (1.0, 2.0, 0.3), (0.4, 0.0, -0.2))
    assert convert.odometry(odom) == pytest.approx((1.0, 2.0, 0.3, 0.4, 0.0, -0.2))
    path = m.path(TS, T0, "map", np.array([[0.0, 0.0, 0.1], [1.0, 1.0, -2.5]]))
    assert convert.path_poses(path) == pytest.approx(np.array([[0.0, 0.0, 0.1], [1.0, 1.0, -2.5]]))
    tf = m.tf_message(TS, [m.transform_stamped(TS, T0 + 5, "/odom", "base_link", (1, 2, 3))])
    parent, child, stamp, t, _ = convert.transforms(tf)[0]
    assert (parent, child, stamp) == ("odom", "base_link", T0 + 5) and t == (1, 2, 3)
    assert convert.header_stamp_ns(odom) == T0
    assert convert.yaw_of(0, 0, math.sin(0.4), math.cos(0.4)) == pytest.approx(0.8)


def test_cloud_xyz_reads_fields_and_drops_nan() -> None:
    pts = np.array([[1.0, 2.0, 3.0], [np.nan, 0.0, 0.0], [-1.0, 0.5, 0.1]])
    msg = m.point_cloud(TS, T0, "velodyne", pts)
    assert convert.cloud_xyz(msg, "/points") == pytest.approx(pts[[0, 2]])
