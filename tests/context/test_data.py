from __future__ import annotations

import numpy as np
import pytest

from vagn.context import data
from vagn.errors import VagnError
from vagn.runtime import preprocess


def _labels() -> np.ndarray:
    # GO, GH, GO (recurring), CO
    return np.repeat([0, 1, 0, 2], [60, 50, 40, 70])


def test_validation_is_one_block_inside_every_segment_with_guards() -> None:
    labels = _labels()
    train, val = data.split_by_time(labels, 0.2, 5, np.random.default_rng(0),
                                    ("GO", "GH", "CO"))
    assert not set(train) & set(val)
    segments = [(0, 60), (60, 110), (110, 150), (150, 220)]
    for s, e in segments:
        inside = val[(val >= s) & (val < e)]
        assert len(inside) == round(0.2 * (e - s))
        assert np.all(np.diff(inside) == 1)  # contiguous
        lo, hi = inside[0], inside[-1]
        # the guard frames next to the block are in neither set
        for g in [*range(max(s, lo - 5), lo), *range(hi + 1, min(e, hi + 6))]:
            assert g not in set(train) and g not in set(val)
    for k in range(3):
        assert (labels[train] == k).any() and (labels[val] == k).any()


def test_the_split_depends_on_the_seed_only() -> None:
    a = data.split_by_time(_labels(), 0.2, 5, np.random.default_rng(3), ("GO", "GH", "CO"))
    b = data.split_by_time(_labels(), 0.2, 5, np.random.default_rng(3), ("GO", "GH", "CO"))
    c = data.split_by_time(_labels(), 0.2, 5, np.random.default_rng(4), ("GO", "GH", "CO"))
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not np.array_equal(a[1], c[1])


def test_a_context_too_short_to_split_is_named() -> None:
    labels = np.repeat([0, 1, 0], [60, 8, 60])
    with pytest.raises(VagnError, match="'GH'"):
        data.split_by_time(labels, 0.2, 5, np.random.default_rng(0), ("GO", "GH"))


def test_training_frames_go_through_the_runtime_preprocessing(small_demo) -> None:
    assert data.images_to_input is preprocess.images_to_input
    assert data.scan_to_input is preprocess.scan_to_input
    from vagn.ingest import Demo

    frames = data.load_frames(small_demo, (32, 40), 90, 5.0)
    demo = Demo.load(small_demo)
    for i in (0, len(frames.labels) // 2):
        np.testing.assert_array_equal(
            frames.images[i], preprocess.image_to_input(demo.images[i], "rgb8", (32, 40)))
        np.testing.assert_array_equal(
            frames.scans[i], preprocess.scan_to_input(demo.scan_ranges[i], 90, 5.0))
    assert frames.contexts and (frames.labels >= 0).all()


def test_a_demo_without_segments_is_a_clear_error(tmp_path, small_demo) -> None:
    import shutil

    bare = tmp_path / "bare"
    shutil.copytree(small_demo, bare)
    (bare / "segments.yaml").unlink()
    with pytest.raises(VagnError, match="vagn segment"):
        data.load_frames(bare, (32, 40), 90, 5.0)
