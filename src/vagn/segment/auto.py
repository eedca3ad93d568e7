"""Automatic segmentation of a demonstration into recurring visual contexts (`vagn segment --auto`).

This module owns labelling every step of one demo with a context, without a human: the per-step
features, their alignment in time, the change-point search, the grouping of segments into
contexts and the choice of how many contexts there are. The VAGN paper segments by hand and
APPLD finds change points only. Here the segments that look alike are also grouped, so a
context that comes back gets the same label each time.

A context is taken to be what the ground and the nearby bins make it (terrain × near which kind
of bin, if any). The method:

1. Features per step, each one evidence for one *factor* of a context:
   * terrain: the ground in the lower central image band (median chromaticity along
     `segment.ground_hue_deg`, by default excess green, and median gradient over brightness for
     texture: grass is green and textured, cement grey and smooth), plus the demonstrated
     speed (a human drives each terrain at its own pace);
   * bin proximity: from the scan, the nearest *compact* obstacle (a run of beams with a depth
     jump on both sides, at most `MAX_BIN_WIDTH_M` wide: bins, not walls). It gives the
     clearance the human keeps (its surface distance, clipped at `FAR_M`) and a soft
     indicator of a bin centre within `NEAR_M` of the robot centre. Gaps between near stretches
     shorter than `GROUP_GAP_M` of travel are filled when the bins on both sides have the same
     colour: the bins of one group make one context, also between two of them;
   * bin colour (images only): orange against blue among strongly saturated pixels (the sky is
     blue too, but pale; the two hue bands are `segment.bin_hues_deg`), as a leaky memory over
     the last `COLOUR_MEMORY_M` travelled that only updates while the nearest bin is in front
     of the robot (within `segment.view_half_angle_rad`). A bin just passed is out of view
     but still near, and it keeps the colour it was last seen with, not the colour of the next
     group that has come into view. The memory is gated by the proximity indicator into "near
     orange" and "near blue";
   * turning: the demonstrated |turn rate| (slaloms around bins), at half weight.
   Without images: speed, clearance, the proximity indicator and turning.
2. Alignment: the lower image band (`segment.ground_rows`, `ground_cols`) sees the ground
   `segment.lookahead_m` ahead of the robot centre. So the ground features are moved along the
   travelled path (odometry) to the step at which the robot is over that ground.
3. Standardization: each feature is centred on its median and scaled by its 5-95 % range
   (robust, and a two-valued feature gets unit distance between its values). The features of
   one factor share that factor's weight, so a factor does not count more for having more
   features. Speed gets half the terrain share when images exist, because it also reflects
   starting, stopping and braking. Then a median filter (keeps steps sharp) and a short
   Gaussian smooth the features.
4. Change points: penalized least squares (PELT: optimal partitioning with pruning, L2 cost, a
   minimum segment length) on the standardized features.
5. Contexts: the segments' mean features are clustered by length-weighted k-means (k-means++
   starts, `N_INIT` restarts, seeded). Each step is then labelled with the nearest cluster
   centre by a Viterbi pass (squared distance plus `SWITCH_PENALTY` per change of context),
   which places boundaries more precisely than the change points alone. Unless K is given, it
   is the K in 2..10 whose labelling has the best silhouette over the steps. The silhouette is
   computed per step, so a context that occurs once, in one long segment, counts fully.

What depends on the camera and on how the world looks (the image band and its look-ahead, the
terrain hue, the bin hue bands, the vividness thresholds, the camera's view) is the config's
`segment:` section (`vagn.config.SegmentConfig`), whose defaults are the simulator's; what
depends on the robot's scale and its scan (bins, nearness, grouping) stays below.

The result is deterministic for a given seed. The only demo attributes read (`DemoLike`) are
`num_steps`, `stamp_ns`, `command`, `pose`, `scan_ranges`, `manifest["scan"]`
(`angle_min_rad`, `angle_increment_rad`, and optionally `mounting` with `translation` and
`rotation_xyzw`) and `images` (N×H×W×3 RGB uint8, or None). So any object that has these
attributes works, not only a `vagn.ingest.Demo`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import cv2
import numpy as np
from scipy.ndimage import gaussian_filter1d, median_filter

from vagn.config import SegmentConfig
from vagn.errors import VagnError

MIN_STEPS = 20  #: shorter demos cannot be segmented meaningfully
K_RANGE = (2, 10)  #: the candidate numbers of contexts when none is given

# -- what makes a context (the scale of the robot and its world)
NEAR_M = 1.0  #: a bin centre this close to the robot centre makes the robot "near" it
NEAR_SOFT_M = 0.1  #: the width of the proximity indicator's soft step
GROUP_GAP_M = 2.0  #: alike bins whose near zones are less than this apart (travelled) are a group
FAR_M = 2.0  #: bin clearances are clipped here: farther bins do not shape the behaviour
MAX_BIN_WIDTH_M = 0.7  #: a compact obstacle is at most this wide (bins, poles; not walls)
DEPTH_JUMP_M = 0.3  #: a range step this large between neighbouring beams is an object's edge
COLOUR_MEMORY_M = 1.0  #: the e-folding distance (travelled) of the bin colour memory
COLOUR_FLOOR = 0.003  #: a bin-coloured image fraction this small counts as "no colour seen"

# -- weights: terrain, bin proximity (with colour), turning
FACTOR_WEIGHTS = (1.0, 1.0, 0.5)
SPEED_SHARE = 0.5  #: speed's share of the terrain factor relative to each image feature

# -- segmentation
SMOOTH_S = 0.5  #: the median filter's width
GAUSS_S = 0.15  #: the std of the Gaussian after it
MIN_SEGMENT_S = 0.4  #: change points are at least this far apart
PENALTY = 1.0  #: PELT's cost per segment (standardized units² × steps)
SWITCH_PENALTY = 1.0  #: the Viterbi cost of a change of context (same units)
N_INIT = 12  #: k-means restarts per K
MAX_SILHOUETTE_STEPS = 2000  #: the silhouette uses at most this many steps, evenly spaced
_CHUNK = 1024  #: frames or scans processed at a time: images may be memory-mapped and large


class DemoLike(Protocol):
    """What the segmentation reads of a demo (a `vagn.ingest.Demo` has all of it)."""

    @property
    def num_steps(self) -> int: ...
    @property
    def stamp_ns(self) -> np.ndarray: ...
    @property
    def command(self) -> np.ndarray: ...
    @property
    def pose(self) -> np.ndarray: ...
    @property
    def scan_ranges(self) -> np.ndarray: ...
    @property
    def manifest(self) -> dict[str, Any]: ...
    @property
    def images(self) -> np.ndarray | None: ...


@dataclass(frozen=True)
class AutoSegmentation:
    labels: np.ndarray  #: int64 per step, 0..K-1, cluster ids ordered by first appearance
    contexts: tuple[str, ...]  #: "context0" .. "context{K-1}"
    change_points: np.ndarray  #: step indices where a segment of one label starts (not 0)
    k_scores: dict[int, float]  #: the step silhouette per candidate K (0.0 for K = 1)


def segment_automatically(
    demo: DemoLike, num_contexts: int | None = None, seed: int = 0,
    settings: SegmentConfig | None = None,
) -> AutoSegmentation:
    """Label every step of `demo` with one of `num_contexts` recurring contexts, or with as
    many (2..10) as fit best. `demo` is a `vagn.ingest.Demo`, or anything else with the
    attributes of `DemoLike`; `settings` say how the camera sees the world (default: the
    simulator's)."""
    n = int(demo.num_steps)
    if n < MIN_STEPS:
        raise VagnError(f"the demo has {n} steps: too few to segment automatically "
                        f"(at least {MIN_STEPS} are needed)")
    if num_contexts is not None and not 1 <= num_contexts <= n:
        raise VagnError(f"the number of contexts must be between 1 and the demo's {n} steps, "
                        f"got {num_contexts}")
    step_s = _step_seconds(np.asarray(demo.stamp_ns))
    feats, weights = step_features(demo, settings)
    y = prepare(feats, weights, step_s)
    bounds = change_points(y, PENALTY, max(2, round(MIN_SEGMENT_S / step_s)))
    candidates = ([num_contexts] if num_contexts is not None
                  else list(range(K_RANGE[0], K_RANGE[1] + 1)))
    # k-means needs at least K segments
    bounds = _split_to(bounds, max(candidates))
    starts, ends = bounds[:-1], bounds[1:]
    csum = np.vstack([np.zeros((1, y.shape[1])), np.cumsum(y, axis=0)])
    means = (csum[ends] - csum[starts]) / (ends - starts)[:, None]
    lengths = (ends - starts).astype(np.float64)
    rng = np.random.default_rng(seed)
    sample = np.linspace(0, n - 1, min(n, MAX_SILHOUETTE_STEPS)).round().astype(np.int64)
    k_scores: dict[int, float] = {}
    best: tuple[float, np.ndarray] | None = None
    for k in candidates:
        seg_labels, centres = weighted_kmeans(means, lengths, k, rng)
        labels = viterbi(y, centres, SWITCH_PENALTY)
        if len(np.unique(labels)) < k:  # a context too small to survive the switching cost
            labels = np.repeat(seg_labels, (ends - starts))
        score = silhouette(y[sample], labels[sample]) if k > 1 else 0.0
        k_scores[k] = score
        if best is None or score > best[0] + 1e-12:
            best = (score, labels)
    assert best is not None
    labels = _by_first_appearance(best[1])
    return AutoSegmentation(
        labels=labels,
        contexts=tuple(f"context{i}" for i in range(int(labels.max()) + 1)),
        change_points=(np.flatnonzero(np.diff(labels)) + 1).astype(np.int64),
        k_scores=k_scores,
    )


# ---------------------------------------------------------------------- features
def step_features(
    demo: DemoLike, settings: SegmentConfig | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The raw per-step features (N×D) and their weights (each factor's weight shared among its
    features, so that the squared weights of a factor sum to the factor's weight squared)."""
    seg = settings if settings is not None else SegmentConfig()
    cmd = np.asarray(demo.command, dtype=np.float64)
    pose = np.asarray(demo.pose, dtype=np.float64)
    if not (np.isfinite(cmd).all() and np.isfinite(pose).all()):
        raise VagnError("the demo's command or pose contains NaN or inf")
    travelled = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pose[:, :2], axis=0).T))])
    surface, centre, bearing = bin_distances(demo)
    near = _soft_below(centre, NEAR_M, NEAR_SOFT_M)
    terrain = [cmd[:, 0]]
    proximity = [np.minimum(surface, FAR_M)]
    images = demo.images
    if images is not None:
        green, texture, orange, blue = image_statistics(images, seg)
        terrain += [_look_ahead(green, travelled, seg.lookahead_m),
                    _look_ahead(texture, travelled, seg.lookahead_m)]
        watching = ~(np.abs(bearing) > seg.view_half_angle_rad)  # no bin at all (NaN): watch
        colour = remembered_colour(orange, blue, travelled, watching)
        near = np.maximum(near, _bridge(centre < NEAR_M, travelled, colour))
        # one axis per kind of bin: near orange, near blue and open are equally far apart
        proximity += [near * (1.0 + colour) / 2.0, near * (1.0 - colour) / 2.0]
    else:
        near = np.maximum(near, _bridge(centre < NEAR_M, travelled, np.zeros(len(near))))
        proximity.append(near)
    cols: list[np.ndarray] = []
    weights: list[float] = []
    for group, weight in zip((terrain, proximity, [np.abs(cmd[:, 1])]), FACTOR_WEIGHTS):
        share = np.ones(len(group))
        if group is terrain and len(group) > 1:
            share[0] = SPEED_SHARE
        share /= np.sqrt(np.sum(share**2))
        cols += group
        weights += list(weight * share)
    return np.stack(cols, axis=1), np.asarray(weights)


def bin_distances(demo: DemoLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per step, from the robot centre to the nearest compact obstacle in the scan: the
    distance (m) to its surface, the distance to its centre (both inf when there is none) and
    the bearing of that centre (rad, left positive; NaN when there is none).

    A compact obstacle is a run of beams between two depth jumps. It is nearer than the beams
    on both sides of it and at most `MAX_BIN_WIDTH_M` wide, which walls never are. It is taken
    to be a cylinder: seen over a half-angle a from the laser, with nearest reading d, its
    centre lies d / (1 - sin a) away along that reading's beam."""
    scan = demo.manifest["scan"]
    ranges = demo.scan_ranges
    n, b = ranges.shape
    if b == 0:
        return np.full(n, np.inf), np.full(n, np.inf), np.full(n, np.nan)
    inc = float(scan["angle_increment_rad"])
    mount = scan.get("mounting") or {}
    tx, ty = (list(mount.get("translation", [0.0, 0.0])) + [0.0, 0.0])[:2]
    qx, qy, qz, qw = mount.get("rotation_xyzw", [0.0, 0.0, 0.0, 1.0])
    yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    angles = float(scan["angle_min_rad"]) + inc * np.arange(b) + yaw
    circular = abs(b * abs(inc) - 2.0 * math.pi) < 1.5 * abs(inc)
    out = [np.empty(n) for _ in range(3)]
    for lo in range(0, n, _CHUNK):
        hi = min(n, lo + _CHUNK)
        got = _nearest_compact(np.asarray(ranges[lo:hi], dtype=np.float64), angles, abs(inc),
                               circular, (float(tx), float(ty)))
        for arr, part in zip(out, got):
            arr[lo:hi] = part
    return out[0], out[1], out[2]


def _nearest_compact(
    r: np.ndarray, angles: np.ndarray, inc: float, circular: bool, laser_xy: tuple[float, float]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    n, b = r.shape
    far = 1e6  # no return: farther than anything
    rr = np.where(np.isfinite(r), r, far)
    nxt = np.roll(rr, -1, axis=1)
    prv = np.roll(rr, 1, axis=1)
    end = np.abs(nxt - rr) > DEPTH_JUMP_M  # a run ends at beam j: a jump between j and j+1
    if not circular:
        end[:, -1] = True
        nxt[:, -1] = -far  # beyond the scan's edge nothing is known: never "farther"
        prv[:, 0] = -far
    start = np.roll(end, 1, axis=1)
    if not circular:
        start[:, 0] = True
    local = np.cumsum(start, axis=1)  # the run's number within its row, from 1
    # On a circular scan the beams before a row's first start close the row's last run.
    local = np.where(local == 0, local.max(axis=1, keepdims=True), local)
    ids = (local + (b + 1) * np.arange(n)[:, None]).ravel()
    size = (b + 1) * n + 1
    count = np.bincount(ids, minlength=size)
    mean_r = np.bincount(ids, rr.ravel(), minlength=size) / np.maximum(count, 1)
    left = np.full(size, -far)
    right = np.full(size, -far)
    left[ids[start.ravel()]] = prv.ravel()[start.ravel()]
    right[ids[end.ravel()]] = nxt.ravel()[end.ravel()]
    compact = ((count * inc * mean_r <= MAX_BIN_WIDTH_M) & (mean_r < far)
               & (left > mean_r + DEPTH_JUMP_M) & (right > mean_r + DEPTH_JUMP_M))
    in_compact = compact[ids].reshape(n, b)
    half_angle = np.minimum(0.5 * count * inc, 0.45 * math.pi)[ids].reshape(n, b)
    cos_a, sin_a = np.cos(angles), np.sin(angles)
    tx, ty = laser_xy  # the laser sits off the robot centre: measure from the centre
    surface = np.where(in_compact, np.hypot(tx + rr * cos_a, ty + rr * sin_a), np.inf)
    rc = rr / (1.0 - np.sin(half_angle))
    cx, cy = tx + rc * cos_a, ty + rc * sin_a
    centre = np.where(in_compact, np.hypot(cx, cy), np.inf)
    rows = np.arange(n)
    nearest = np.argmin(centre, axis=1)
    bearing = np.where(in_compact[rows, nearest],
                       np.arctan2(cy[rows, nearest], cx[rows, nearest]), np.nan)
    return surface.min(axis=1), centre[rows, nearest], bearing


def image_statistics(
    images: np.ndarray, settings: SegmentConfig | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per frame: the ground's chromaticity along the terrain hue (by default its excess
    green) and texture in the ground band, and the fractions of the image that are vivid pixels
    of the first and of the second bin hue band (by default orange and blue)."""
    seg = settings if settings is not None else SegmentConfig()
    n, h, w = images.shape[:3]
    r0 = min(int(seg.ground_rows[0] * h), h - 2)
    r1 = max(r0 + 2, int(seg.ground_rows[1] * h))
    c0 = min(int(seg.ground_cols[0] * w), w - 2)
    c1 = max(c0 + 2, int(seg.ground_cols[1] * w))
    weights = _hue_weights(seg.ground_hue_deg)
    green, texture, orange, blue = (np.empty(n) for _ in range(4))
    for lo in range(0, n, _CHUNK):
        hi = min(n, lo + _CHUNK)
        rgb = np.ascontiguousarray(images[lo:hi], dtype=np.uint8)
        hsv = cv2.cvtColor(rgb.reshape(-1, w, 3), cv2.COLOR_RGB2HSV).reshape(hi - lo, h, w, 3)
        hue, sat, val = hsv[..., 0], hsv[..., 1], hsv[..., 2]
        vivid = (sat >= seg.min_saturation) & (val >= seg.min_value)  # the sky is blue, but pale
        orange[lo:hi] = (vivid & _in_hue_band(hue, *seg.bin_hues_deg[0])).mean(axis=(1, 2))
        blue[lo:hi] = (vivid & _in_hue_band(hue, *seg.bin_hues_deg[1])).mean(axis=(1, 2))
        band = rgb[:, r0:r1, c0:c1].astype(np.float32)
        # Chromaticity and contrast do not change with the lighting's gain. Medians ignore a
        # bin or a wall that covers part of the band.
        exg = ((weights[1] * band[..., 1] + weights[0] * band[..., 0] + weights[2] * band[..., 2])
               / (band.sum(axis=-1) + 1.0))
        green[lo:hi] = np.median(exg.reshape(hi - lo, -1), axis=1)
        grey = band.mean(axis=-1)
        grad = np.abs(np.diff(grey, axis=2))[:, :-1] + np.abs(np.diff(grey, axis=1))[:, :, :-1]
        level = np.median(grey.reshape(hi - lo, -1), axis=1) + 1.0
        texture[lo:hi] = np.median(grad.reshape(hi - lo, -1), axis=1) / level
    return green, texture, orange, blue


def _hue_weights(hue_deg: float) -> np.ndarray:
    """(R, G, B) weights whose sum over a pixel is twice its chroma along the hue `hue_deg`
    (the opponent axes R − (G + B)/2 and (√3/2)(G − B)): at 120° exactly −1, 2, −1, the excess
    green 2G − R − B (float32 rounds away the last bits of cos and sin)."""
    a = math.radians(hue_deg)
    c, s = math.cos(a), math.sin(a)
    return np.asarray([2.0 * c, -c + math.sqrt(3.0) * s, -c - math.sqrt(3.0) * s],
                      dtype=np.float32)


def _in_hue_band(hue: np.ndarray, from_deg: float, to_deg: float) -> np.ndarray:
    """Whether OpenCV's 8-bit hues (degrees / 2) lie in [from_deg, to_deg] (wrapping through 0
    when from_deg > to_deg)."""
    lo, hi = math.ceil(from_deg / 2.0), math.floor(to_deg / 2.0)
    if from_deg <= to_deg:
        return np.asarray((hue >= lo) & (hue <= hi))
    return np.asarray((hue >= lo) | (hue <= hi))


def remembered_colour(
    orange: np.ndarray, blue: np.ndarray, travelled: np.ndarray, watching: np.ndarray
) -> np.ndarray:
    """Per step, about +1 when the bins seen lately were orange, -1 when blue and 0 when none
    were seen. It is a ratio of colour areas summed with weights exp(-distance travelled /
    COLOUR_MEMORY_M) over the steps that are `watching`; the other steps hold the last
    watched value."""
    decay = np.exp(-np.diff(travelled, prepend=travelled[0]) / COLOUR_MEMORY_M)
    signed = np.where(watching, orange - blue, 0.0)
    area = np.where(watching, orange + blue, 0.0)
    out = np.empty(len(orange))
    net = total = held = 0.0
    for i in range(len(orange)):  # leaky sums whose leak follows distance, not time
        net = net * decay[i] + signed[i]
        total = total * decay[i] + area[i]
        if watching[i]:
            held = net / (total + COLOUR_FLOOR)
        out[i] = held
    return out


def _bridge(near: np.ndarray, travelled: np.ndarray, colour: np.ndarray) -> np.ndarray:
    """1.0 over each gap between two stretches near bins that the robot crosses in less than
    `GROUP_GAP_M` and whose bins look alike (mean `colour` of the same sign), else 0.0: the
    bins of a group make one context (a closing along the path)."""
    out = np.zeros(len(near))
    edges = np.flatnonzero(np.diff(near.astype(np.int8))) + 1
    bounds = np.concatenate([[0], edges, [len(near)]])
    runs = list(zip(bounds[:-1].tolist(), bounds[1:].tolist()))
    for i in range(1, len(runs) - 1):
        a, b = runs[i]
        if near[a] or travelled[b] - travelled[a - 1] >= GROUP_GAP_M:
            continue
        before = float(np.mean(colour[slice(*runs[i - 1])]))
        after = float(np.mean(colour[slice(*runs[i + 1])]))
        if np.sign(round(before, 1)) == np.sign(round(after, 1)):  # |mean| < 0.05: no colour
            out[a:b] = 1.0
    return out


def _soft_below(x: np.ndarray, edge: float, width: float) -> np.ndarray:
    """A logistic step: 1 well below `edge`, 0 well above (inf → 0)."""
    return np.asarray(1.0 / (1.0 + np.exp(np.clip((x - edge) / width, -50.0, 50.0))))


def _look_ahead(values: np.ndarray, travelled: np.ndarray, lookahead_m: float) -> np.ndarray:
    """Values seen `lookahead_m` ahead, moved to the step at which the robot is there: step t
    gets the value of the (fractional) step lookahead_m of travel earlier (the first frame's
    before that)."""
    idx = np.arange(len(values), dtype=np.float64)
    s = travelled + 1e-9 * idx  # strictly increasing, also while the robot stands
    return np.interp(np.interp(s - lookahead_m, s, idx), idx, values)


# ---------------------------------------------------------------------- preparation
def prepare(feats: np.ndarray, weights: np.ndarray, step_s: float) -> np.ndarray:
    """Standardize robustly (median, 5-95 % range), weight and smooth the features (N×D)."""
    x = np.asarray(feats, dtype=np.float64)
    lo, hi = np.quantile(x, [0.05, 0.95], axis=0)
    spread = hi - lo
    # a feature that varies in fewer than 5 % of the steps (one bin pass) keeps its full range
    spread = np.where(spread > 1e-9, spread, x.max(axis=0) - x.min(axis=0))
    # a constant feature carries no information
    scale = np.where(spread > 1e-9, spread, np.inf)
    # clipped: no single wild reading dominates a segment's cost
    y = np.clip((x - np.median(x, axis=0)) / scale * weights, -3.0, 3.0)
    width = max(1, round(SMOOTH_S / step_s)) | 1
    y = median_filter(y, size=(width, 1), mode="nearest")
    sigma = GAUSS_S / step_s
    if sigma > 0.3:
        y = gaussian_filter1d(y, sigma, axis=0, mode="nearest")
    return np.asarray(y)


def _step_seconds(stamps: np.ndarray) -> float:
    dt = float(np.median(np.diff(stamps))) / 1e9 if len(stamps) > 1 else 0.0
    return dt if dt > 0 else 0.05


# ---------------------------------------------------------------------- change points
def change_points(y: np.ndarray, penalty: float, min_size: int) -> np.ndarray:
    """Segment bounds [0, c1, ..., N] that minimize the squared deviations of each step from
    its segment's mean plus `penalty` per segment. Every segment has at least `min_size` steps
    (or is the whole series). PELT: optimal partitioning with pruning."""
    y = np.asarray(y, dtype=np.float64)
    y = y[:, None] if y.ndim == 1 else y
    n = len(y)
    min_size = max(1, min(min_size, n))
    c1 = np.vstack([np.zeros((1, y.shape[1])), np.cumsum(y, axis=0)])
    c2 = np.concatenate([[0.0], np.cumsum((y * y).sum(axis=1))])
    best = np.full(n + 1, np.inf)
    best[0] = -penalty
    last = np.zeros(n + 1, dtype=np.int64)
    candidates = np.zeros(1, dtype=np.int64)
    for t in range(min_size, n + 1):
        eligible = t - candidates >= min_size
        s = candidates[eligible]
        if s.size:
            seg = c1[t] - c1[s]
            cost = (c2[t] - c2[s]) - (seg * seg).sum(axis=1) / (t - s)
            total = best[s] + cost + penalty
            k = int(np.argmin(total))
            best[t], last[t] = total[k], s[k]
            # A start worse than the best by more than a penalty can never win later: the L2
            # cost of a segment only grows when it is extended.
            keep = ~eligible
            keep[eligible] = total <= best[t] + penalty
            candidates = candidates[keep]
        if t <= n - min_size:
            candidates = np.append(candidates, t)
    if not np.isfinite(best[n]):  # shorter than two segments: one segment
        return np.asarray([0, n], dtype=np.int64)
    bounds = [n]
    while bounds[-1] > 0:
        bounds.append(int(last[bounds[-1]]))
    return np.asarray(bounds[::-1], dtype=np.int64)


def _split_to(bounds: np.ndarray, k: int) -> np.ndarray:
    """Halve the longest segments until there are at least `k` (at most one per step)."""
    b = [int(v) for v in bounds]
    while len(b) - 1 < min(k, b[-1]):
        lengths = np.diff(b)
        i = int(np.argmax(lengths))
        b.insert(i + 1, b[i] + int(lengths[i]) // 2)
    return np.asarray(b, dtype=np.int64)


# ---------------------------------------------------------------------- clustering
def weighted_kmeans(
    x: np.ndarray, w: np.ndarray, k: int, rng: np.random.Generator, n_init: int = N_INIT
) -> tuple[np.ndarray, np.ndarray]:
    """k-means of the points `x` (M×D) with weights `w`: the best of `n_init` runs from
    k-means++ starts. Every cluster keeps at least one point (k ≤ M). Returns labels and
    centres."""
    best: tuple[float, np.ndarray, np.ndarray] | None = None
    for _ in range(n_init):
        centres = _kmeans_pp(x, w, k, rng)
        labels = np.full(len(x), -1, dtype=np.int64)
        for _ in range(100):
            d2 = _sq_dist(x, centres)
            new = _fill_empty(np.argmin(d2, axis=1), d2, k)
            if np.array_equal(new, labels):
                break
            labels = new
            mass = np.bincount(labels, weights=w, minlength=k)
            for j in range(x.shape[1]):
                centres[:, j] = np.bincount(labels, weights=w * x[:, j], minlength=k) / mass
        inertia = float((w * _sq_dist(x, centres)[np.arange(len(x)), labels]).sum())
        if best is None or inertia < best[0] - 1e-12:
            best = (inertia, labels, centres.copy())
    assert best is not None
    return best[1], best[2]


def _kmeans_pp(x: np.ndarray, w: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    chosen = [int(rng.choice(len(x), p=w / w.sum()))]
    d2 = _sq_dist(x, x[chosen]).min(axis=1)
    for _ in range(1, k):
        p = d2 * w
        # all points already coincide with a centre: any further point will do
        p = p / p.sum() if p.sum() > 0 else w / w.sum()
        chosen.append(int(rng.choice(len(x), p=p)))
        d2 = np.minimum(d2, _sq_dist(x, x[chosen[-1:]])[:, 0])
    return np.asarray(x[chosen], dtype=np.float64)


def _fill_empty(labels: np.ndarray, d2: np.ndarray, k: int) -> np.ndarray:
    """Give each empty cluster the point farthest from its own centre, from a cluster that can
    spare one."""
    labels = labels.copy()
    for j in range(k):
        counts = np.bincount(labels, minlength=k)
        if counts[j]:
            continue
        own = d2[np.arange(len(labels)), labels]
        labels[int(np.argmax(np.where(counts[labels] > 1, own, -np.inf)))] = j
    return labels


def silhouette(x: np.ndarray, labels: np.ndarray) -> float:
    """The mean silhouette of a labelling of the points `x` (Euclidean). Points alone in their
    cluster score 0. Fewer than two clusters score 0."""
    ids, labels = np.unique(labels, return_inverse=True)
    k = len(ids)
    if k < 2:
        return 0.0
    dist = np.sqrt(np.maximum(_sq_dist(x, x), 0.0))
    onehot = np.zeros((len(x), k))
    onehot[np.arange(len(x)), labels] = 1.0
    size = onehot.sum(axis=0)
    sums = dist @ onehot  # M×K: the summed distance to each cluster's points
    own = size[labels] - 1.0
    rows = np.arange(len(x))
    a = sums[rows, labels] / np.maximum(own, 1.0)
    b = np.where(onehot > 0, np.inf, sums / size).min(axis=1)
    s = np.where(own > 0, (b - a) / np.maximum(np.maximum(a, b), 1e-12), 0.0)
    return float(s.mean())


def _sq_dist(x: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Squared Euclidean distances between the rows of `x` and of `c` (M×K)."""
    return np.asarray(np.maximum(
        (x * x).sum(axis=1)[:, None] + (c * c).sum(axis=1)[None, :] - 2.0 * x @ c.T, 0.0))


def viterbi(y: np.ndarray, centres: np.ndarray, switch: float) -> np.ndarray:
    """Per-step labels minimizing Σ_t ||y_t - centre(label_t)||² + `switch` × (changes)."""
    cost = _sq_dist(y, centres)
    n, k = cost.shape
    stay_idx = np.arange(k)
    back = np.empty((n, k), dtype=np.int64)
    acc = cost[0].copy()
    for t in range(1, n):
        j = int(np.argmin(acc))
        move = acc[j] + switch
        stay = acc <= move
        back[t] = np.where(stay, stay_idx, j)
        acc = np.where(stay, acc, move) + cost[t]
    labels = np.empty(n, dtype=np.int64)
    labels[-1] = int(np.argmin(acc))
    for t in range(n - 1, 0, -1):
        labels[t - 1] = back[t, labels[t]]
    return labels


def _by_first_appearance(labels: np.ndarray) -> np.ndarray:
    """Renumber labels 0, 1, ... in the order they first occur."""
    ids, first, inverse = np.unique(labels, return_index=True, return_inverse=True)
    rank = np.empty(len(ids), dtype=np.int64)
    rank[np.argsort(first)] = np.arange(len(ids))
    return np.asarray(rank[inverse.ravel()], dtype=np.int64)
