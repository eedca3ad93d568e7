"""Automatic segmentation (`vagn.segment.auto`).

The fast tests use small synthetic demos: a robot drives a straight corridor over grass and
cement past orange and blue bins. The scans are ray-cast, and the images are small and drawn
from the same world. Only the attributes that `segment_automatically` documents are provided.
The slow test segments the simulator's default demo.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from vagn.config import Config, SegmentConfig
from vagn.errors import VagnError
from vagn.segment import auto
from vagn.segment.auto import AutoSegmentation, segment_automatically
from vagn.segment.core import match_to_truth

Terrain = tuple[tuple[float, float, str], ...]  #: (x_from, x_to, "grass" or "cement")
Bins = tuple[tuple[float, float, str], ...]  #: (x, y, "orange" or "blue")

DT_S = 0.05
CORRIDOR_HALF_M = 1.5
BIN_RADIUS_M = 0.2
SPEED = {"grass": 0.6, "cement": 1.4}
TERRAIN: Terrain = ((0.0, 6.0, "grass"), (6.0, 18.0, "cement"), (18.0, 22.0, "grass"))
BINS: Bins = ((2.5, 0.6, "orange"), (4.5, -0.6, "orange"),
        (9.0, 0.6, "blue"), (11.0, -0.6, "blue"), (13.0, 0.6, "blue"))
ORANGE, BLUE = (235, 120, 25), (30, 80, 210)
PAINT = {"orange": ORANGE, "blue": BLUE}  #: how the bins of each kind look


@dataclass(frozen=True)
class FakeDemo:
    """Just what `segment_automatically` reads."""

    stamp_ns: np.ndarray
    command: np.ndarray
    pose: np.ndarray
    scan_ranges: np.ndarray
    manifest: dict[str, Any]
    images: np.ndarray | None

    @property
    def num_steps(self) -> int:
        return len(self.stamp_ns)


def _terrain_at(x: np.ndarray, terrain: Terrain = TERRAIN) -> np.ndarray:
    """0 for grass, 1 for cement."""
    out = np.zeros(len(x), dtype=np.int64)
    for lo, hi, name in terrain:
        out[(x >= lo) & (x < hi)] = int(name == "cement")
    return out


def _scans(pose: np.ndarray, n_beams: int, bins: Bins = BINS) -> np.ndarray:
    """360° scans from the robot centre: two corridor walls and the bins (inf: no return)."""
    a = -math.pi + 2.0 * math.pi * np.arange(n_beams) / n_beams
    ux, uy = np.cos(a)[None, :], np.sin(a)[None, :]
    px, py = pose[:, 0:1], pose[:, 1:2]
    with np.errstate(divide="ignore", invalid="ignore"):
        wall = np.where(uy > 1e-9, (CORRIDOR_HALF_M - py) / uy,
                        np.where(uy < -1e-9, (-CORRIDOR_HALF_M - py) / uy, np.inf))
    best = np.where(wall < 30.0, wall, np.inf)
    for bx, by, _ in bins:
        cx, cy = bx - px, by - py
        along = cx * ux + cy * uy
        miss2 = cx**2 + cy**2 - along**2
        hit = along - np.sqrt(np.maximum(BIN_RADIUS_M**2 - miss2, 0.0))
        best = np.where((miss2 <= BIN_RADIUS_M**2) & (hit > 0) & (hit < best), hit, best)
    return best.astype(np.float32)


def _walls_only(pose: np.ndarray, n_beams: int) -> np.ndarray:
    return _scans(pose, n_beams, bins=())


def _images(
    pose: np.ndarray, rng: np.random.Generator, terrain: Terrain, bins: Bins, h: int = 24,
    w: int = 32, paint: dict[str, tuple[int, int, int]] | None = None,
) -> np.ndarray:
    """Pale sky above, the ground 0.8 m ahead below (green textured or grey smooth), and the
    nearest bin ahead as a block whose size grows as it comes closer."""
    n = len(pose)
    img = np.empty((n, h, w, 3), dtype=np.float64)
    img[:, : h // 2] = (200.0, 220.0, 240.0)
    ground = _terrain_at(pose[:, 0] + 0.8, terrain)
    shape = (n, h - h // 2, w, 1)
    grass = np.asarray((66.0, 124.0, 40.0)) * (1.0 + 0.3 * rng.standard_normal(shape))
    cement = np.asarray((178.0, 176.0, 170.0)) + 2.0 * rng.standard_normal(shape)
    img[:, h // 2 :] = np.where(ground[:, None, None, None] == 1, cement, grass)
    for i, (x, y, _) in enumerate(pose):
        ahead = [(bx - x, by - y, c) for bx, by, c in bins if 0.3 < bx - x < 4.0]
        if not ahead:
            continue
        dx, dy, colour = min(ahead)
        half = max(1, int(0.2 / dx * w / 1.4))
        col = int(w / 2 - math.atan2(dy, dx) * w / 1.4)
        rows = slice(h // 2 - half, min(h, h // 2 + 2 * half))
        cols = slice(max(0, col - half), max(0, col + half))
        img[i, rows, cols] = (paint or PAINT)[colour]
    return np.clip(img, 0, 255).astype(np.uint8)


def make_demo(
    seed: int = 0, images: bool = True, n_beams: int = 360, terrain: Terrain = TERRAIN,
    bins: Bins = BINS, paint: dict[str, tuple[int, int, int]] | None = None,
) -> FakeDemo:
    """Drive the corridor at each terrain's speed (with a little noise), weaving gently."""
    rng = np.random.default_rng(seed)
    xs = [0.0]
    while xs[-1] < terrain[-1][1]:
        v = SPEED[("grass", "cement")[_terrain_at(np.asarray([xs[-1]]), terrain)[0]]]
        xs.append(xs[-1] + DT_S * v * (1.0 + 0.03 * rng.standard_normal()))
    x = np.asarray(xs)
    y = 0.1 * np.sin(x * 1.3)
    yaw = np.arctan2(np.gradient(y), np.gradient(x))
    pose = np.stack([x, y, yaw], axis=1)
    speed = np.hypot(np.gradient(x), np.gradient(y)) / DT_S
    command = np.stack([speed, np.gradient(yaw) / DT_S], axis=1)
    inc = 2.0 * math.pi / n_beams
    manifest = {"scan": {"angle_min_rad": -math.pi, "angle_increment_rad": inc,
                         "num_beams": n_beams}}
    # the scan is cast from the robot centre with yaw 0: rotate it into the robot frame
    scans = _scans(pose, n_beams, bins)
    shift = np.round(yaw / inc).astype(np.int64)
    scans = np.stack([np.roll(row, -s) for row, s in zip(scans, shift)])
    return FakeDemo(
        stamp_ns=(np.arange(len(x)) * DT_S * 1e9).astype(np.int64) + 1_700_000_000 * 10**9,
        command=command,
        pose=pose,
        scan_ranges=scans,
        manifest=manifest,
        images=_images(pose, rng, terrain, bins, paint=paint) if images else None,
    )


def truth_of(demo: FakeDemo) -> tuple[np.ndarray, tuple[str, ...]]:
    """Terrain × near a bin group (1 m before its first bin to 1 m after its last)."""
    names = ("GO", "CO", "GH", "CN")
    x = demo.pose[:, 0]
    cement = _terrain_at(x) == 1
    labels = np.where(cement, 1, 0)
    labels[(x >= 1.5) & (x < 5.5)] = 2
    labels[(x >= 8.0) & (x < 14.0)] = 3
    return labels, names


def _check_contract(result: AutoSegmentation, n: int) -> None:
    k = len(result.contexts)
    assert result.labels.dtype == np.int64 and result.labels.shape == (n,)
    assert result.contexts == tuple(f"context{i}" for i in range(k))
    assert set(np.unique(result.labels)) == set(range(k))
    _, first = np.unique(result.labels, return_index=True)
    assert np.all(np.diff(first) > 0)  # numbered by first appearance
    np.testing.assert_array_equal(result.change_points, np.flatnonzero(np.diff(result.labels)) + 1)
    assert result.change_points.dtype == np.int64


# ---------------------------------------------------------------------- pieces
def test_change_points_recovers_a_piecewise_constant_signal() -> None:
    rng = np.random.default_rng(3)
    levels = np.asarray([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 0.5], [0.5, 0.5]])
    true = np.asarray([0, 60, 95, 180, 230, 300])
    y = np.concatenate([np.tile(levels[i], (true[i + 1] - true[i], 1)) for i in range(5)])
    y = y + 0.1 * rng.standard_normal(y.shape)
    found = auto.change_points(y, penalty=2.0, min_size=8)
    assert found[0] == 0 and found[-1] == 300
    assert len(found) == len(true)
    assert np.all(np.abs(found - true) <= 2)


def test_change_points_without_a_change_is_one_segment() -> None:
    y = np.random.default_rng(0).standard_normal((200, 3)) * 0.05
    np.testing.assert_array_equal(auto.change_points(y, penalty=1.0, min_size=8), [0, 200])


def test_compact_obstacles_are_bins_not_walls() -> None:
    pose = np.asarray([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [3.0, 0.0, 0.0]])
    scans = _scans(pose, 720)
    demo = dataclasses.replace(
        make_demo(images=False), scan_ranges=scans, pose=pose, command=np.zeros((3, 2)),
        stamp_ns=np.arange(3), manifest={"scan": {"angle_min_rad": -math.pi,
                                                  "angle_increment_rad": math.pi / 360}})
    surface, centre, bearing = auto.bin_distances(demo)
    # the nearest bin from (0, 0) is (2.5, 0.6): centre 2.571 m away, its surface 0.2 m nearer
    assert centre[0] == pytest.approx(math.hypot(2.5, 0.6), abs=0.05)
    assert surface[0] == pytest.approx(math.hypot(2.5, 0.6) - BIN_RADIUS_M, abs=0.03)
    assert bearing[0] == pytest.approx(math.atan2(0.6, 2.5), abs=0.02)
    # 0.5 m from a wall, the wall is not the nearest obstacle: the bin is
    assert centre[1] == pytest.approx(math.hypot(2.5, 0.4), abs=0.05)
    assert centre[2] == pytest.approx(math.hypot(0.5, 0.6), abs=0.05)


def test_a_scan_of_walls_only_has_no_bins() -> None:
    demo = make_demo(images=False)
    empty = dataclasses.replace(demo, scan_ranges=_walls_only(demo.pose, 360))
    surface, centre, bearing = auto.bin_distances(empty)
    assert np.all(np.isinf(surface)) and np.all(np.isinf(centre)) and np.all(np.isnan(bearing))


def test_a_partial_scan_is_not_wrapped_around() -> None:
    demo = make_demo(images=False)
    full = demo.scan_ranges
    front = full[:, 90:270]  # -90° .. +90°: not a full circle
    manifest = {"scan": {"angle_min_rad": -math.pi / 2, "angle_increment_rad": 2 * math.pi / 360}}
    half = dataclasses.replace(demo, scan_ranges=front, manifest=manifest)
    _, centre_full, bearing = auto.bin_distances(demo)
    _, centre_half, _ = auto.bin_distances(half)
    ahead = np.abs(bearing) < math.radians(60)
    assert ahead.sum() > 50
    np.testing.assert_allclose(centre_half[ahead], centre_full[ahead], atol=1e-9)


def test_the_colour_memory_holds_while_not_watching() -> None:
    orange = np.r_[np.full(10, 0.1), np.zeros(10), np.zeros(10)]
    blue = np.r_[np.zeros(10), np.full(10, 0.1), np.zeros(10)]
    travelled = np.arange(30) * 0.05
    watching = np.r_[np.ones(10, bool), np.zeros(10, bool), np.ones(10, bool)]
    colour = auto.remembered_colour(orange, blue, travelled, watching)
    assert colour[9] > 0.9
    np.testing.assert_allclose(colour[10:20], colour[9])  # the blue bin ahead is ignored
    assert colour[29] < colour[9]  # nothing seen: the memory fades


def test_look_ahead_moves_values_by_distance_travelled() -> None:
    travelled = np.arange(100) * 0.1  # 0.1 m per step: the default 0.8 m is 8 steps
    values = (np.arange(100) >= 50).astype(float)
    for lookahead_m in (SegmentConfig().lookahead_m, 0.3, 0.0):
        moved = auto._look_ahead(values, travelled, lookahead_m)
        assert np.flatnonzero(moved > 0.5)[0] == 50 + round(lookahead_m / 0.1)


# ---------------------------------------------------------------------- the whole method
@pytest.fixture(scope="module")
def synthetic() -> FakeDemo:
    return make_demo(seed=0)


def test_synthetic_demo_finds_its_four_contexts(synthetic: FakeDemo) -> None:
    result = segment_automatically(synthetic)
    _check_contract(result, synthetic.num_steps)
    truth, names = truth_of(synthetic)
    agreement, _ = match_to_truth(result.labels, truth, names)
    assert len(result.contexts) == 4
    assert agreement >= 0.9
    assert sorted(result.k_scores) == list(range(2, 11))
    assert result.k_scores[4] == max(result.k_scores.values())


def test_deterministic_for_a_seed(synthetic: FakeDemo) -> None:
    a = segment_automatically(synthetic, seed=5)
    b = segment_automatically(synthetic, seed=5)
    np.testing.assert_array_equal(a.labels, b.labels)
    np.testing.assert_array_equal(a.change_points, b.change_points)
    assert a.k_scores == b.k_scores and a.contexts == b.contexts


def test_other_seeds_agree_on_a_clear_demo(synthetic: FakeDemo) -> None:
    base = segment_automatically(synthetic, seed=0).labels
    for seed in (1, 2):
        other = segment_automatically(synthetic, seed=seed).labels
        assert match_to_truth(other, base, tuple(str(i) for i in range(base.max() + 1)))[0] > 0.99


@pytest.mark.parametrize("seed", [1, 4])
def test_without_images(seed: int) -> None:
    demo = make_demo(seed=seed, images=False)
    result = segment_automatically(demo)
    _check_contract(result, demo.num_steps)
    # the orange bins stand on grass and the blue ones on cement here, so terrain (speed) and
    # bin proximity (scan) alone tell the four contexts apart; what is left is where each of
    # the seven boundaries falls (measured on seeds 0-5: 97.6-98.0%)
    assert len(result.contexts) == 4
    truth, names = truth_of(demo)
    assert match_to_truth(result.labels, truth, names)[0] >= 0.95


def test_a_demo_without_bins() -> None:
    demo = make_demo(images=False)
    plain = dataclasses.replace(demo, scan_ranges=_walls_only(demo.pose, 360))
    result = segment_automatically(plain, num_contexts=2)
    terrain = _terrain_at(demo.pose[:, 0])
    assert match_to_truth(result.labels, terrain, ("grass", "cement"))[0] >= 0.9


def test_colour_tells_alike_bins_apart() -> None:
    # two groups of geometrically identical bins on the same grass, orange and then blue
    terrain = ((0.0, 16.0, "grass"),)
    bins = ((3.0, 0.6, "orange"), (5.0, -0.6, "orange"), (10.0, 0.6, "blue"),
            (12.0, -0.6, "blue"))
    names = ("GO", "GH", "GN")
    demo = make_demo(seed=2, terrain=terrain, bins=bins)
    x = demo.pose[:, 0]
    truth = np.where((x >= 2.0) & (x < 6.0), 1, np.where((x >= 9.0) & (x < 13.0), 2, 0))
    found = segment_automatically(demo)
    assert len(found.contexts) == 3
    assert match_to_truth(found.labels, truth, names)[0] >= 0.9
    # without images the two groups look the same
    blind = segment_automatically(dataclasses.replace(demo, images=None), num_contexts=3)
    assert match_to_truth(blind.labels, truth, names)[0] < 0.8


# ---------------------------------------------------------------------- the camera's settings
def test_image_statistics_follow_the_segment_settings() -> None:
    rng = np.random.default_rng(0)
    h, w = 20, 20
    img = np.empty((1, h, w, 3), dtype=np.uint8)
    img[0, :10] = (200, 220, 240)  # pale sky
    img[0, 10:] = (150, 120, 70)  # sand-coloured ground (hue 38°)
    img[0, 2:6, 2:6] = (220, 30, 40)  # a red bin (hue 357°)
    img[0, 2:6, 12:16] = (150, 40, 200)  # a purple one (hue 281°)
    img[0, 10:] += rng.integers(0, 3, (h - 10, w, 3), dtype=np.uint8)
    default = SegmentConfig()
    green, _, orange, blue = auto.image_statistics(img, default)
    band = img[0, 15:, 4:16].astype(np.float64)
    exg = (2 * band[..., 1] - band[..., 0] - band[..., 2]) / (band.sum(axis=-1) + 1)
    assert green[0] == pytest.approx(np.median(exg), abs=1e-6)  # 120°: the excess green
    assert orange[0] == blue[0] == 0.0  # neither orange nor blue
    bins = dataclasses.replace(default, bin_hues_deg=((340.0, 20.0), (265.0, 300.0)),
                               ground_hue_deg=38.0)
    sand, _, red, purple = auto.image_statistics(img, bins)
    assert red[0] == purple[0] == pytest.approx(16 / (h * w))  # the wrapping band sees red
    # sand's chroma is 0.41 of its brightness along its own hue, 0.06 along green's
    assert sand[0] > 0.35 and green[0] < 0.1
    swapped = dataclasses.replace(bins, bin_hues_deg=bins.bin_hues_deg[::-1])
    assert auto.image_statistics(img, swapped)[2:] == (purple, red)
    # the band of the ground moved to the sky: the sky's chromaticity (bluish: below zero)
    sky = dataclasses.replace(default, ground_rows=(0.0, 0.1))
    assert auto.image_statistics(img, sky)[0][0] == pytest.approx(
        (2 * 220 - 200 - 240) / (660 + 1), abs=1e-6)


def test_the_segment_settings_tell_bins_of_other_colours_apart() -> None:
    """Red and purple bins in two geometrically alike groups on the same grass: with the
    default (orange, blue) bands they look alike, with their own hue bands they do not."""
    terrain = ((0.0, 16.0, "grass"),)
    bins = ((3.0, 0.6, "orange"), (5.0, -0.6, "orange"), (10.0, 0.6, "blue"),
            (12.0, -0.6, "blue"))
    demo = make_demo(seed=2, terrain=terrain, bins=bins,
                     paint={"orange": (220, 30, 40), "blue": (150, 40, 200)})
    x = demo.pose[:, 0]
    truth = np.where((x >= 2.0) & (x < 6.0), 1, np.where((x >= 9.0) & (x < 13.0), 2, 0))
    names = ("GO", "GR", "GP")
    own = dataclasses.replace(SegmentConfig(), bin_hues_deg=((340.0, 20.0), (265.0, 300.0)))
    found = segment_automatically(demo, num_contexts=3, settings=own)
    assert match_to_truth(found.labels, truth, names)[0] >= 0.9
    blind = segment_automatically(demo, num_contexts=3)
    assert match_to_truth(blind.labels, truth, names)[0] < 0.8


@pytest.mark.parametrize(
    ("section", "message"),
    [({"lookahead_m": -0.1}, "segment.lookahead_m"),
     ({"ground_rows": [0.9, 0.5]}, "segment.ground_rows"),
     ({"ground_cols": [0.0, 1.2]}, "segment.ground_cols"),
     ({"ground_hue_deg": 360.0}, "segment.ground_hue_deg"),
     ({"bin_hues_deg": [[8.0, 28.0], [20.0, 40.0]]}, "overlap"),
     ({"bin_hues_deg": [[340.0, 20.0], [10.0, 30.0]]}, "overlap"),
     ({"bin_hues_deg": [[8.0, 8.0], [200.0, 260.0]]}, r"segment.bin_hues_deg\[0\]"),
     ({"bin_hues_deg": [[8.0, 28.0]]}, "2 entries"),
     ({"min_saturation": 300}, "segment.min_saturation"),
     ({"view_half_angle_rad": 0.0}, "segment.view_half_angle_rad"),
     ({"lookahead": 0.8}, "unknown key 'segment.lookahead'")],
)
def test_the_segment_section_is_validated(section: dict[str, Any], message: str) -> None:
    with pytest.raises(VagnError, match=message) as info:
        Config.from_dict({"segment": section}, where="x.yaml")
    assert "\n" not in str(info.value) and str(info.value).startswith("x.yaml")


def test_the_defaults_are_the_simulator_s_camera_and_the_config_file_s() -> None:
    assert Config.from_yaml().segment == SegmentConfig() == Config().segment
    # a bin at the edge of the simulated camera's picture is still in view
    assert SegmentConfig().view_half_angle_rad > Config().sim.camera.hfov_rad / 2


@pytest.mark.parametrize("k", [1, 3, 6, 25])
def test_a_given_number_of_contexts(synthetic: FakeDemo, k: int) -> None:
    result = segment_automatically(synthetic, num_contexts=k)
    _check_contract(result, synthetic.num_steps)
    assert len(result.contexts) == k
    assert list(result.k_scores) == [k]


def test_a_constant_demo_still_gives_the_contexts_asked_for() -> None:
    n = 40
    demo = FakeDemo(
        stamp_ns=np.arange(n, dtype=np.int64) * 50_000_000, command=np.zeros((n, 2)),
        pose=np.zeros((n, 3)), scan_ranges=np.full((n, 8), np.inf, dtype=np.float32),
        manifest={"scan": {"angle_min_rad": -math.pi, "angle_increment_rad": math.pi / 4}},
        images=None)
    result = segment_automatically(demo, num_contexts=n)
    _check_contract(result, n)
    assert len(result.contexts) == n


@pytest.mark.parametrize(
    ("steps", "k", "message"),
    [(19, None, "too few to segment"), (100, 0, "between 1 and"), (100, 101, "between 1 and")],
)
def test_bad_input(steps: int, k: int | None, message: str) -> None:
    demo = make_demo(images=False)
    short = dataclasses.replace(
        demo, stamp_ns=demo.stamp_ns[:steps], command=demo.command[:steps],
        pose=demo.pose[:steps], scan_ranges=demo.scan_ranges[:steps])
    with pytest.raises(VagnError, match=message) as info:
        segment_automatically(short, num_contexts=k)
    assert "\n" not in str(info.value)


def test_non_finite_commands_are_refused() -> None:
    demo = make_demo(images=False)
    command = demo.command.copy()
    command[5, 0] = np.nan
    with pytest.raises(VagnError, match="NaN"):
        segment_automatically(dataclasses.replace(demo, command=command))


# ---------------------------------------------------------------------- the simulator's demo
@pytest.fixture(scope="module")
def simulated(tmp_path_factory: pytest.TempPathFactory) -> tuple[Any, np.ndarray, tuple[str, ...]]:
    from vagn.config import Config
    from vagn.ingest import Demo, ingest
    from vagn.segment.segments import Segmentation
    from vagn.sim.simulate import simulate

    root: Path = tmp_path_factory.mktemp("auto_segment")
    bag = root / "demo.bag"
    simulate(bag, seed=0)
    ingest([bag], root / "demo", Config())
    demo = Demo.load(root / "demo")
    truth = Segmentation.load(root / "segments.yaml")
    return demo, truth.labels(demo.stamp_ns), truth.contexts


@pytest.mark.slow
def test_the_default_simulated_demo(simulated: tuple[Any, np.ndarray, tuple[str, ...]]) -> None:
    demo, truth, names = simulated
    result = segment_automatically(demo)
    _check_contract(result, demo.num_steps)
    agreement, matched = match_to_truth(result.labels, truth, names)
    assert len(result.contexts) == 6
    assert agreement >= 0.9
    assert sorted(matched) == sorted(names)


@pytest.mark.slow
def test_the_default_simulated_demo_without_images(
    simulated: tuple[Any, np.ndarray, tuple[str, ...]],
) -> None:
    """Without images the bins' colour is unknown, and the hostile and the nonhostile bins of
    one terrain look alike to the scan and to the behaviour (the demonstrator's clearances differ
    by 0.3 m, and only while it passes a bin): what can be found is terrain (from the speed) ×
    near a bin or not (from the scan), four contexts. Against the truth with each terrain's two
    bin contexts merged, the agreement measured on the simulator's seeds 0-3 is 90.5-91.3% (with
    the six true contexts 62-63%, of at most 72% when the merged pairs are perfect)."""
    demo, truth, names = simulated
    result = segment_automatically(dataclasses.replace(demo, images=None))
    _check_contract(result, demo.num_steps)
    assert len(result.contexts) == 4
    merged = tuple(sorted({_merge_bins(name) for name in names}))
    merged_truth = np.asarray([merged.index(_merge_bins(name)) for name in names])[truth]
    assert match_to_truth(result.labels, merged_truth, merged)[0] >= 0.85


def _merge_bins(context: str) -> str:
    """GH, GN → "G near bins"; CH, CN → "C near bins"; GO and CO stay."""
    return context if context.endswith("O") else f"{context[0]} near bins"
