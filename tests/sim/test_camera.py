"""The simulated camera: bins in their colours, terrain looks, occlusion, walls and sky,
lighting and noise, determinism, image size."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest

from vagn.config import CameraConfig, Config
from vagn.sim.camera import NONHOSTILE_RGB, WALL_RGB, Camera, Lighting
from vagn.sim.course import Course

CAM = Config().sim.camera
AHEAD = (0.0, 0.0, 0.0)  # robot at the origin looking along +x; the camera sits 0.2 m ahead


def make_course(
    obstacles: tuple[tuple[float, float, str], ...] = (),
    walls: tuple[tuple[tuple[float, float], ...], ...] = (),
    default: str = "cement",
    cement_from_x: float | None = None,
    bounds: tuple[float, float, float, float] = (-10.0, -10.0, 30.0, 10.0),
    bin_height_m: float = 0.5,
) -> Course:
    """A small course: bins (x, y, class) of radius 0.2 m, wall polylines, one terrain (or
    grass up to `cement_from_x` and cement beyond)."""
    regions: list[dict[str, Any]] = []
    if cement_from_x is not None:
        _, y0, x1, y1 = bounds
        regions.append({"terrain": "cement", "polygon": [[cement_from_x, y0], [x1, y0],
                                                         [x1, y1], [cement_from_x, y1]]})
    return Course.from_dict({
        "format_version": 1,
        "name": "test",
        "bounds": list(bounds),
        "wall_height_m": 1.0,
        "walls": [[list(p) for p in line] for line in walls],
        "terrain": {"default": default, "regions": regions},
        "obstacles": [{"x": x, "y": y, "radius_m": 0.2, "height_m": bin_height_m, "class": cls}
                      for x, y, cls in obstacles],
        "contexts": {"names": ["GO", "CO"], "open": {"grass": "GO", "cement": "CO"}},
        "start": [0.0, 0.0, 0.0],
        "goal": [1.0, 0.0],
    })


def orange(img: np.ndarray) -> np.ndarray:
    r, g, b = (img[..., i].astype(int) for i in range(3))
    return (r > 100) & (r - g > 40) & (g - b > 30)


def blue(img: np.ndarray) -> np.ndarray:
    r, g, b = (img[..., i].astype(int) for i in range(3))
    return (b > 90) & (b - g > 60) & (g - r > 20)


def centre(img: np.ndarray, half: int = 3) -> np.ndarray:
    h, w = img.shape[:2]
    return img[h // 2 - half: h // 2 + half, w // 2 - half: w // 2 + half]


def mean_rgb(patch: np.ndarray) -> np.ndarray:
    return patch.reshape(-1, 3).astype(float).mean(axis=0)


@pytest.mark.parametrize("cls", ["hostile", "nonhostile"])
def test_a_bin_ahead_shows_its_colour_in_the_centre_and_not_when_turned_away(cls: str) -> None:
    cam = Camera(make_course(obstacles=((2.2, 0.0, cls),)), CAM)  # 2 m in front of the camera
    img = cam.render(AHEAD)
    r, g, b = mean_rgb(centre(img))
    if cls == "hostile":
        assert r > g + 40 and g > b + 40
        assert orange(centre(img)).all() and not blue(img).any()
    else:
        assert b > g + 60 and g > r + 20
        assert blue(centre(img)).all() and not orange(img).any()
    away = cam.render((0.0, 0.0, math.pi))
    assert not orange(away).any() and not blue(away).any()


def test_a_bin_is_shaded_by_the_sun() -> None:
    """The side facing the sun is brighter than the side away from it."""
    cam = Camera(make_course(obstacles=((1.2, 0.0, "nonhostile"),)), CAM)
    # Sun to the robot's left (+y): the bin's left half is lit, its right half in shade.
    img = cam.render(AHEAD, Lighting(1.0, (1.0, 1.0, 1.0), sun_azimuth_rad=math.pi / 2))
    h = img.shape[0]
    rows = img[h // 2 - 4: h // 2 + 4].astype(float)
    on_bin = blue(img[h // 2 - 4: h // 2 + 4])
    cols = np.flatnonzero(on_bin.all(axis=0))
    assert cols.size > 10
    left, right = rows[:, cols[:3], 2].mean(), rows[:, cols[-3:], 2].mean()
    assert left > right + 30


def test_grass_and_cement_differ_in_colour_and_texture() -> None:
    course = make_course(default="grass", cement_from_x=10.0)
    cam = Camera(course, CAM)
    h = cam.image_size[0]
    grass = cam.render(AHEAD)[2 * h // 3:].astype(float)  # the near ground only
    cement = cam.render((20.0, 0.0, 0.0))[2 * h // 3:].astype(float)

    def greenness(img: np.ndarray) -> float:
        return float((img[..., 1] - 0.5 * (img[..., 0] + img[..., 2])).mean())

    assert greenness(grass) > 30.0 and abs(greenness(cement)) < 10.0
    assert mean_rgb(cement).mean() > mean_rgb(grass).mean() + 50.0  # cement is light grey

    def high_pass_std(img: np.ndarray) -> float:
        lum = img.mean(axis=2)
        local = sum(np.roll(np.roll(lum, dy, 0), dx, 1) for dy in (-1, 0, 1) for dx in (-1, 0, 1))
        return float((lum - local / 9.0)[1:-1, 1:-1].std())

    assert high_pass_std(grass) > 4.0 * high_pass_std(cement)
    assert high_pass_std(grass) > 5.0


def test_ground_off_the_course_shows_the_default_terrain() -> None:
    course = make_course(default="grass", bounds=(-1.0, -1.0, 1.0, 1.0))
    cam = Camera(course, CAM)
    h = cam.image_size[0]
    img = cam.render(AHEAD)[2 * h // 3:].astype(float)  # ground 0.5–1.5 m out: partly off
    assert (img[..., 1] - img[..., 0]).mean() > 30.0


def test_a_near_bin_hides_a_far_bin_on_the_same_bearing() -> None:
    near, far = (1.7, 0.0, "nonhostile"), (4.2, 0.0, "hostile")
    far_only = Camera(make_course(obstacles=(far,)), CAM).render(AHEAD)
    far_pixels = orange(far_only)
    w = far_only.shape[1]
    assert far_pixels.sum() > 20 and far_pixels[:, w // 2].any()  # on the centre column
    both = Camera(make_course(obstacles=(near, far)), CAM).render(AHEAD)
    assert blue(both)[far_pixels].all()  # every pixel of the far bin now shows the near one
    assert not orange(both).any()
    assert blue(centre(both)).all()


def test_a_wall_hides_what_is_behind_it() -> None:
    wall = (((3.0, -5.0), (3.0, 5.0)),)
    behind = ((5.0, 0.0, "hostile"),)
    assert orange(Camera(make_course(obstacles=behind), CAM).render(AHEAD)).any()
    img = Camera(make_course(obstacles=behind, walls=wall), CAM).render(AHEAD)
    assert not orange(img).any()


def is_sky(pixels: np.ndarray) -> np.ndarray:
    r, g, b = (pixels[..., i].astype(int) for i in range(3))
    return (b > 200) & (b > r + 15) & (b > g + 5)


def test_a_wall_ahead_fills_the_centre_rows_and_the_sky_is_above_the_horizon() -> None:
    open_img = Camera(make_course(), CAM).render(AHEAD)
    walled = Camera(make_course(walls=(((3.0, -5.0), (3.0, 5.0)),)), CAM).render(AHEAD)
    h, w = open_img.shape[:2]
    cols = slice(w // 2 - 10, w // 2 + 10)
    # The wall (2.8 m from the camera, 1 m high) spans about rows 18–44 of 96.
    wall_rows = slice(int(0.26 * h), int(0.42 * h))
    assert is_sky(open_img[: int(0.32 * h), cols]).all()
    assert not is_sky(open_img[int(0.4 * h):, cols]).any()  # below the horizon: ground
    patch = walled[wall_rows, cols].reshape(-1, 3).astype(float)
    hue = patch / patch.mean(axis=1, keepdims=True)
    np.testing.assert_allclose(hue, np.broadcast_to(np.asarray(WALL_RGB) / np.mean(WALL_RGB),
                                                    hue.shape), atol=0.05)
    assert is_sky(walled[: int(0.12 * h), cols]).all()  # above the wall's top: sky still


def test_a_bin_seen_from_above_shows_its_darker_top() -> None:
    high = dataclasses.replace(CAM, mount_xyz_m=(0.2, 0.0, 1.2), pitch_rad=0.6)
    cam = Camera(make_course(obstacles=((1.7, 0.0, "nonhostile"),)), high)
    img = cam.render(AHEAD)
    column = img[:, img.shape[1] // 2]
    rows = np.flatnonzero(blue(column[:, None])[:, 0] | (column[:, 2] > column[:, 1] + 40))
    assert rows.size > 10
    top, side = column[rows[:3], 2].mean(), column[rows[len(rows) // 2], 2]
    assert top < side - 30  # top disc (nearest the horizon) darker than the side
    assert (column[rows, 2] > column[rows, 0] + 50).all()  # and all of it blue


def test_lighting_gain_scales_brightness() -> None:
    cam = Camera(make_course(default="grass", obstacles=((2.2, 0.0, "hostile"),)), CAM)
    neutral = cam.render(AHEAD).astype(float)
    dim = cam.render(AHEAD, Lighting(0.5, (1.0, 1.0, 1.0), Lighting.neutral().sun_azimuth_rad))
    assert dim.astype(float).mean() == pytest.approx(0.5 * neutral.mean(), rel=0.03)
    warm = cam.render(AHEAD, dataclasses.replace(Lighting.neutral(), tint=(1.1, 1.0, 0.8)))
    ratio = mean_rgb(warm) / mean_rgb(neutral)
    assert ratio[0] > 1.05 and ratio[2] < 0.85


def test_noise_only_with_an_rng_and_the_same_seed_gives_the_same_bytes() -> None:
    cam = Camera(make_course(default="grass", obstacles=((2.2, 0.0, "hostile"),)), CAM)
    clean = cam.render(AHEAD)
    np.testing.assert_array_equal(cam.render(AHEAD), clean)
    a = cam.render(AHEAD, rng=np.random.default_rng(7))
    b = cam.render(AHEAD, rng=np.random.default_rng(7))
    c = cam.render(AHEAD, rng=np.random.default_rng(8))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    diff = a.astype(float) - clean.astype(float)
    assert abs(diff.mean()) < 0.5
    assert diff.std() == pytest.approx(CAM.noise_std, rel=0.15)
    quiet = Camera(make_course(), dataclasses.replace(CAM, noise_std=0.0))
    np.testing.assert_array_equal(quiet.render(AHEAD, rng=np.random.default_rng(7)),
                                  quiet.render(AHEAD))


def test_the_world_looks_the_same_to_every_camera() -> None:
    course = make_course(default="grass", cement_from_x=3.0, obstacles=((2.2, 0.4, "hostile"),),
                         walls=(((6.0, -5.0), (6.0, 5.0)),))
    light = Lighting.draw(np.random.default_rng(1), CAM.lighting_variation)
    first = Camera(course, CAM).render((0.3, -0.2, 0.1), light, np.random.default_rng(2))
    second = Camera(course, CAM).render(np.array([0.3, -0.2, 0.1]), light,
                                        np.random.default_rng(2))
    np.testing.assert_array_equal(first, second)


def test_lighting_draw_stays_within_the_variation() -> None:
    rng = np.random.default_rng(0)
    draws = [Lighting.draw(rng, 0.15) for _ in range(200)]
    gains = np.array([d.gain for d in draws])
    tints = np.array([d.tint for d in draws])
    suns = np.array([d.sun_azimuth_rad for d in draws])
    assert gains.min() >= 0.85 and gains.max() <= 1.15 and gains.std() > 0.05
    assert np.abs(tints - 1.0).max() <= 0.05 + 1e-12
    assert suns.min() >= 0.0 and suns.max() < 2 * math.pi
    assert Lighting.draw(np.random.default_rng(3), 0.15) == Lighting.draw(
        np.random.default_rng(3), 0.15
    )
    neutral = Lighting.neutral()
    assert neutral.gain == 1.0 and neutral.tint == (1.0, 1.0, 1.0)
    with pytest.raises(ValueError):
        Lighting.draw(rng, 1.5)


def test_image_size_override_gives_that_shape() -> None:
    course = make_course(obstacles=((2.2, 0.0, "nonhostile"),))
    small = Camera(course, CAM)
    assert small.image_size == CAM.image_size
    assert small.render(AHEAD).shape == (*CAM.image_size, 3)
    big = Camera(course, CAM, image_size=(256, 320))
    img = big.render(AHEAD, rng=np.random.default_rng(0))
    assert big.image_size == (256, 320)
    assert img.shape == (256, 320, 3) and img.dtype == np.uint8 and img.flags.c_contiguous
    # The same scene at either size: the bin covers about the same share of the frame.
    assert blue(img).mean() == pytest.approx(blue(small.render(AHEAD)).mean(), rel=0.15)
    assert np.allclose(mean_rgb(centre(img)) / np.mean(NONHOSTILE_RGB),
                       mean_rgb(centre(small.render(AHEAD))) / np.mean(NONHOSTILE_RGB),
                       atol=0.1)


def test_the_default_course_renders_sky_above_and_bins_ahead() -> None:
    course = Course.from_yaml()
    cam = Camera(course, CAM)
    # Stand 2 m before the first bin, looking at it.
    x, y = course.circles[0, :2]
    img = cam.render((x - 2.2, y, 0.0))
    cls_mask = orange if course.hostile[0] else blue
    assert cls_mask(centre(img)).all()
    w = img.shape[1]
    assert is_sky(img[:3, w // 2 - 5: w // 2 + 5]).all()
    assert not is_sky(img[-10:]).any()


def test_bad_arguments_are_refused() -> None:
    course = make_course()
    with pytest.raises(ValueError):
        Camera(course, CAM, image_size=(0, 10))
    with pytest.raises(ValueError):
        Camera(course, CameraConfig(mount_xyz_m=(0.2, 0.0, 0.0)))
