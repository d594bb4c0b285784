"""The paper's DTW (§II): Fig. 1, its properties, and what it refuses."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from gesturebot.paper import fig1_series
from gesturebot.recognition import DEFAULT_BAND, band_limits, dtw_distance, dtw_path


def test_fig1_dtw_is_2_00_and_the_per_step_distance_is_24_54():
    a, b = fig1_series()
    assert len(a) == 49 and len(b) == 65
    per_step = float(np.abs(a - b[: len(a)]).sum())
    assert round(per_step, 2) == 24.54
    assert round(dtw_distance(a, b), 2) == 2.00
    # the paper's band does not change it: the warp is uniform, along the slanted band
    assert round(dtw_distance(a, b, band=DEFAULT_BAND), 2) == 2.00
    assert round(dtw_distance(a, b, band=1), 2) == 2.00


def test_hand_computed_small_case():
    # x = [0, 1, 2], y = [0, 2]; cost matrix |x_i - y_j| = [[0,2],[1,1],[2,0]]
    # best path (0,0)->(1,0)->(2,1): 0 + 1 + 0 = 1; or (0,0)->(1,1)->(2,1): 0+1+0 = 1
    assert dtw_distance([0.0, 1.0, 2.0], [0.0, 2.0]) == 1.0
    # 2-D Euclidean local cost, not squared, summed along the path
    x = np.array([[0.0, 0.0], [3.0, 4.0]])
    y = np.array([[0.0, 0.0], [0.0, 0.0]])
    assert dtw_distance(x, y) == 5.0  # (0,0),(1,1): 0 + 5 (the diagonal beats 5 + 5)


def test_no_path_gives_inf():
    # N = 2, M = 10: the slanted line jumps 9 template frames in one input step
    x, y = np.zeros((2, 1)), np.zeros((10, 1))
    assert math.isinf(dtw_distance(x, y, band=1))
    assert dtw_distance(x, y, band=5) == 0.0


finite = st.floats(-10, 10, allow_nan=False, allow_infinity=False, width=64)


def seqs(dims: int, min_len: int = 2, max_len: int = 30):
    return st.integers(min_len, max_len).flatmap(
        lambda n: arrays(np.float64, (n, dims), elements=finite)
    )


pair = st.integers(1, 4).flatmap(lambda d: st.tuples(seqs(d), seqs(d)))
bands = st.one_of(st.none(), st.integers(0, 40))


@given(seqs(3), bands)
def test_distance_to_itself_is_zero(x, band):
    assert dtw_distance(x, x, band) == 0.0


@given(pair, bands)
def test_distance_is_non_negative(xy, band):
    assert dtw_distance(*xy, band) >= 0.0


@given(st.integers(1, 4).flatmap(lambda d: st.integers(2, 30).flatmap(
    lambda n: st.tuples(arrays(np.float64, (n, d), elements=finite),
                        arrays(np.float64, (n, d), elements=finite)))), bands)  # fmt: skip
def test_never_above_the_diagonal_path_when_lengths_are_equal(xy, band):
    x, y = xy
    diagonal = float(np.linalg.norm(x - y, axis=1).sum())
    assert dtw_distance(x, y, band) <= diagonal * (1 + 1e-12) + 1e-12


@given(pair, st.integers(0, 30), st.integers(0, 30))
def test_a_wider_band_never_gives_a_larger_distance(xy, r1, r2):
    narrow, wide = sorted((r1, r2))
    x, y = xy
    d_narrow, d_wide = dtw_distance(x, y, narrow), dtw_distance(x, y, wide)
    assert d_wide <= d_narrow
    assert dtw_distance(x, y, None) <= d_wide


@given(pair)
def test_without_band_it_is_symmetric(xy):
    x, y = xy
    assert dtw_distance(x, y) == pytest.approx(dtw_distance(y, x), rel=1e-12, abs=1e-12)


@given(pair, bands)
def test_dtw_path_agrees_with_dtw_distance_and_is_a_valid_path(xy, band):
    x, y = xy
    distance, path, acc = dtw_path(x, y, band)
    assert distance == pytest.approx(dtw_distance(x, y, band), rel=1e-12, abs=0) or (
        math.isinf(distance) and math.isinf(dtw_distance(x, y, band))
    )
    assert acc.shape == (len(x), len(y))
    if math.isinf(distance):
        assert len(path) == 0
        return
    assert tuple(path[0]) == (0, 0)
    assert tuple(path[-1]) == (len(x) - 1, len(y) - 1)
    steps = {tuple(s) for s in np.diff(path, axis=0)}
    assert steps <= {(1, 0), (0, 1), (1, 1)}
    limits = band_limits(len(x), len(y), band)
    assert all(limits[i, 0] <= j <= limits[i, 1] for i, j in path)
    along = sum(float(np.linalg.norm(x[i] - y[j])) for i, j in path)
    assert along == pytest.approx(distance, rel=1e-9, abs=1e-12)


def test_band_limits_follow_the_slanted_line():
    limits = band_limits(11, 21, 2)  # slope 2: row i is centred on j = 2i
    for i, (lo, hi) in enumerate(limits):
        assert lo == max(0, 2 * i - 2)
        assert hi == min(20, 2 * i + 2)
    assert (band_limits(5, 5, None) == [[0, 4]] * 5).all()


@pytest.mark.parametrize(
    "x, message",
    [
        (np.zeros((3, 2, 2)), "2-D"),
        (np.zeros((0, 2)), "0 frames"),
        (np.array([[0.0, np.nan], [1.0, 1.0]]), "non-finite"),
        (np.array([[0.0, 1.0], [np.inf, 1.0]]), "non-finite"),
        (np.array([["a", "b"]]), "numeric"),
        (np.zeros((3, 0)), "0 dimensions"),
    ],
)
def test_bad_input_is_refused_with_a_message_naming_the_problem(x, message):
    with pytest.raises(ValueError, match=message):
        dtw_distance(x, np.zeros((3, 2)))


def test_mismatched_dimensions_and_bad_bands_are_refused():
    with pytest.raises(ValueError, match="same number of dimensions"):
        dtw_distance(np.zeros((3, 2)), np.zeros((3, 3)))
    for band in (-1, 2.5, "3", True):
        with pytest.raises(ValueError, match="band"):
            dtw_distance(np.zeros((3, 2)), np.zeros((3, 2)), band)


def test_accepts_any_real_dtype_and_layout():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(20, 3))
    y = rng.normal(size=(30, 3))
    ref = dtw_distance(x, y, 5)
    assert dtw_distance(np.asfortranarray(x), y[::1], 5) == ref
    assert dtw_distance(x.astype(np.float32), y.astype(np.float32), 5) == pytest.approx(
        ref, rel=1e-6
    )
    assert dtw_distance(np.arange(5), np.arange(5)) == 0.0  # integers
