"""dtw_distance agrees with dtw-python, the reference the design names as test oracle."""

from __future__ import annotations

import math

import numpy as np
import pytest
from dtw import dtw as dtw_python

from gesturebot.recognition import dtw_distance

BANDS = (None, 1, 5, 10, 30)


def oracle(x: np.ndarray, y: np.ndarray, band: int | None) -> float:
    """dtw-python with the settings DESIGN.md fixes; inf where it finds no path."""
    kwargs = {"dist_method": "euclidean", "step_pattern": "symmetric1", "distance_only": True}
    if band is not None:
        kwargs |= {"window_type": "slantedband", "window_args": {"window_size": band}}
    try:
        return float(dtw_python(x, y, **kwargs).distance)
    except ValueError as exc:  # "No warping path found compatible with the local constraints"
        assert "No warping path" in str(exc)
        return math.inf


def random_pairs(count: int, seed: int):
    rng = np.random.default_rng(seed)
    for k in range(count):
        d = (1, 3, 6)[k % 3]
        n = int(rng.integers(2, 101))
        # a third of the pairs have equal lengths
        m = n if k % 3 == 0 else int(rng.integers(2, 101))
        walk = k % 2 == 0  # random walks (gesture-like) and white noise
        x = rng.normal(size=(n, d))
        y = rng.normal(size=(m, d))
        if walk:
            x, y = np.cumsum(x, axis=0) * 0.1, np.cumsum(y, axis=0) * 0.1
        yield k, x, y


PAIRS = list(random_pairs(600, seed=2024))


@pytest.mark.parametrize("chunk", range(6))
def test_dtw_distance_equals_dtw_python_on_600_random_pairs(chunk):
    checked = finite = 0
    for k, x, y in PAIRS[chunk * 100 : (chunk + 1) * 100]:
        for band in BANDS:
            ours = dtw_distance(x, y, band)
            ref = oracle(x, y, band)
            if math.isinf(ref):
                assert math.isinf(ours), (k, x.shape, y.shape, band)
            else:
                finite += 1
                assert ours == pytest.approx(ref, rel=1e-9, abs=0), (k, x.shape, y.shape, band)
            checked += 1
    assert checked == 100 * len(BANDS)
    assert finite > 0.8 * checked  # most pairs have a path: the test is not vacuous


def test_pairs_cover_the_required_grid():
    dims = {x.shape[1] for _, x, _ in PAIRS}
    lengths = [len(x) for _, x, _ in PAIRS] + [len(y) for _, _, y in PAIRS]
    assert dims == {1, 3, 6}
    assert min(lengths) == 2
    assert max(lengths) == 100
    assert sum(len(x) == len(y) for _, x, y in PAIRS) >= 200
    assert sum(len(x) != len(y) for _, x, y in PAIRS) >= 300


@pytest.mark.parametrize("n,m", [(2, 2), (2, 100), (100, 2), (3, 7), (50, 49), (17, 60)])
@pytest.mark.parametrize("band", [0, 1, 2, 3, 5])
def test_band_edges_and_empty_bands_match_the_oracle(n, m, band):
    """Narrow bands put many cells exactly on the band's edge and often leave no path."""
    rng = np.random.default_rng(n * 1000 + m * 10 + band)
    x, y = rng.normal(size=(n, 2)), rng.normal(size=(m, 2))
    ours, ref = dtw_distance(x, y, band), oracle(x, y, band)
    if math.isinf(ref):
        assert math.isinf(ours)
    else:
        assert ours == pytest.approx(ref, rel=1e-9, abs=0)
