from __future__ import annotations

import cv2
import numpy as np
import pytest

from vagn.errors import VagnError
from vagn.runtime.preprocess import image_to_input, images_to_input, scan_to_input


def _image(h: int = 96, w: int = 120, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (h, w, 3), dtype=np.uint8)


def test_rgb_and_bgr_of_the_same_frame_give_the_same_input() -> None:
    rgb = _image()
    bgr = np.ascontiguousarray(rgb[:, :, ::-1])
    a, b = image_to_input(rgb, "rgb8", (96, 120)), image_to_input(bgr, "bgr8", (96, 120))
    assert a.shape == (3, 96, 120) and a.dtype == np.float32
    np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(a[0], rgb[:, :, 0] / 255.0, atol=1e-7)
    bgra = np.concatenate([bgr, np.full((96, 120, 1), 255, np.uint8)], axis=2)
    np.testing.assert_array_equal(image_to_input(bgra, "bgra8", (96, 120)), a)


def test_a_raw_camera_frame_is_area_resized_to_the_model_input() -> None:
    big = np.kron(_image(24, 30), np.ones((4, 4, 1), dtype=np.uint8))  # 96×120 of 4×4 blocks
    small = image_to_input(big, "rgb8", (24, 30))
    np.testing.assert_allclose(small, np.transpose(_image(24, 30), (2, 0, 1)) / 255.0,
                               atol=1e-6)
    paper = cv2.resize(_image(), (320, 256), interpolation=cv2.INTER_NEAREST)
    assert image_to_input(paper, "rgb8", (96, 120)).shape == (3, 96, 120)


def test_single_and_batch_calls_agree() -> None:
    batch = np.stack([_image(seed=s) for s in range(3)])
    out = images_to_input(batch, "rgb8", (48, 60))
    for i in range(3):
        np.testing.assert_array_equal(out[i], image_to_input(batch[i], "rgb8", (48, 60)))


@pytest.mark.parametrize(
    ("image", "encoding"),
    [
        (np.zeros((96, 200, 3), np.uint8), "rgb8"),  # another aspect ratio
        (np.zeros((96, 120), np.uint8), "mono8"),  # no colour
        (np.zeros((96, 120, 3), np.uint8), "yuv422"),
        (np.zeros((96, 120, 4), np.uint8), "rgb8"),  # channels do not match the encoding
        (np.zeros((96, 120, 3), np.float32), "rgb8"),
    ],
)
def test_wrong_images_are_clear_errors(image: np.ndarray, encoding: str) -> None:
    with pytest.raises(VagnError):
        image_to_input(image, encoding, (96, 120))


def _slow_scan(ranges: np.ndarray, beams: int, clip_m: float) -> np.ndarray:
    out = []
    width = len(ranges)
    for j in range(beams):
        lo, hi = int(np.floor(j * width / beams)), int(np.floor((j + 1) * width / beams))
        part = [min(max(r, 0.0), clip_m) if np.isfinite(r) else clip_m for r in ranges[lo:hi]]
        out.append(min(part) / clip_m)
    return np.asarray(out, dtype=np.float32)


@pytest.mark.parametrize(("width", "beams"), [(720, 180), (360, 180), (1081, 180), (90, 7)])
def test_scan_pooling_keeps_the_nearest_return(width: int, beams: int) -> None:
    rng = np.random.default_rng(width)
    ranges = rng.uniform(0.05, 12.0, width).astype(np.float32)
    ranges[rng.integers(0, width, 20)] = np.inf
    ranges[rng.integers(0, width, 5)] = np.nan
    got = scan_to_input(ranges, beams, 5.0)
    np.testing.assert_allclose(got, _slow_scan(ranges, beams, 5.0), atol=1e-6)
    assert got.min() >= 0.0 and got.max() <= 1.0
    np.testing.assert_array_equal(scan_to_input(np.stack([ranges, ranges]), beams, 5.0)[1], got)


def test_a_scan_from_another_laser_is_refused() -> None:
    with pytest.raises(VagnError, match="720"):
        scan_to_input(np.ones(1081), 180, 5.0, expected_beams=720)
    with pytest.raises(VagnError):
        scan_to_input(np.ones(100), 180, 5.0)
