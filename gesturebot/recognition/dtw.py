"""Dynamic time warping exactly as the paper means it (paper §II, docs/recognition.md).

* Local cost: the Euclidean distance between two D-dimensional frames.
* Steps (1, 0), (0, 1) and (1, 1), all of weight 1; first frame with first frame, last
  with last (boundary condition).
* Distance: the *sum* of the local costs along the cheapest path — not squared, not
  normalised by the path length.
* Global constraint: a slanted Sakoe-Chiba band of half-width ``R`` frames around the line
  joining the two corners. Cell ``(i, j)`` (0-based; ``i`` indexes the input, of ``N``
  frames, ``j`` the template, of ``M`` frames) is allowed iff
  ``|j − i·(M−1)/(N−1)| ≤ R``. Where the band leaves no path the distance is ``inf``.

This is dtw-python's ``step_pattern=symmetric1``, ``window_type='slantedband'`` with
``window_size=R`` (input as query, template as reference); the test suite checks the two
agree to 1e-9 relative.

The kernels keep two rows of the band, never the whole matrix, and are compiled by numba
with ``cache=True``: the machine code is written beside this file (or to
``NUMBA_CACHE_DIR``) so that a second process starts without recompiling.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ._validate import as_band, as_sequence

__all__ = ["band_limits", "band_rows", "dtw_distance", "dtw_kernel", "dtw_path"]


@nb.njit(cache=True, nogil=True)
def band_rows(i: int, n: int, m: int, band: int) -> tuple[int, int]:
    """First and last allowed template frame of input frame ``i`` (lo > hi: row is empty).

    ``i`` indexes the input (0 ≤ i < ``n`` frames), the result the template (``m``
    frames), both in frames, 0-based and inclusive. ``band`` is the half-width R in frames
    as the kernels take it: ≥ 0, or -1 for no band (then the whole row, ``(0, m - 1)``);
    :func:`._validate.as_band` turns the API's ``None`` into -1. Compiled by numba
    (``nopython``), callable from Python and from other kernels.

    The band test is evaluated as ``abs(j - diag) <= band`` in float64, the same
    expression as dtw-python's, so that cells on the band's edge are in or out of the
    band identically; ``ceil``/``floor`` only give the starting guess.
    """
    if band < 0:
        return 0, m - 1
    diag = (i * (m - 1)) / (n - 1) if n > 1 else 0.0
    lo = max(0, int(math.ceil(diag - band)))  # noqa: RUF046 (int64 in numba)
    while lo > 0 and abs((lo - 1) - diag) <= band:
        lo -= 1
    while lo < m and abs(lo - diag) > band:
        lo += 1
    hi = min(m - 1, int(math.floor(diag + band)))  # noqa: RUF046
    while hi < m - 1 and abs((hi + 1) - diag) <= band:
        hi += 1
    while hi >= 0 and abs(hi - diag) > band:
        hi -= 1
    return lo, hi


@nb.njit(cache=True, nogil=True)
def _local_cost(x: np.ndarray, i: int, y: np.ndarray, j: int) -> float:
    acc = 0.0
    for k in range(x.shape[1]):
        diff = x[i, k] - y[j, k]
        acc += diff * diff
    return math.sqrt(acc)


@nb.njit(cache=True, nogil=True)
def dtw_kernel(x: np.ndarray, y: np.ndarray, band: int) -> float:
    """DTW distance of x (N, D) and y (M, D) float64 with band half-width ``band`` (-1: none).

    The reference kernel behind :func:`dtw_distance`, without its checks: ``x`` (the
    input) and ``y`` (the template) must be C-contiguous float64 arrays with the same D
    and at least one frame each, ``band`` an int in frames (≥ 0, or -1 for no band, as
    :func:`._validate.as_band` returns). Returns the sum of Euclidean frame distances
    along the cheapest path, in the units of the frames; ``inf`` when the band leaves no
    path.

    Two rows of length M are kept; only the cells inside the band of each row are written
    and read (the limits of the previous row are remembered, so nothing is cleared).
    """
    n = x.shape[0]
    m = y.shape[0]
    inf = np.inf
    prev = np.empty(m)
    curr = np.empty(m)
    prev_lo, prev_hi = 0, -1  # empty "row -1"
    for i in range(n):
        lo, hi = band_rows(i, n, m, band)
        if lo > hi:
            return inf
        for j in range(lo, hi + 1):
            if i == 0 and j == 0:
                best = 0.0
            else:
                best = inf
                if prev_lo <= j <= prev_hi:  # step (1, 0)
                    best = prev[j]
                if prev_lo <= j - 1 <= prev_hi and prev[j - 1] < best:  # step (1, 1)
                    best = prev[j - 1]
                if j - 1 >= lo and curr[j - 1] < best:  # step (0, 1)
                    best = curr[j - 1]
            curr[j] = best + _local_cost(x, i, y, j)
        prev, curr = curr, prev
        prev_lo, prev_hi = lo, hi
    if prev_hi != m - 1:
        return inf
    return prev[m - 1]


@nb.njit(cache=True, nogil=True)
def dtw_pairs(
    first: int,
    stop: int,
    inputs: np.ndarray,
    input_offsets: np.ndarray,
    templates: np.ndarray,
    template_offsets: np.ndarray,
    rows: np.ndarray,
    cols: np.ndarray,
    band: int,
    out: np.ndarray,
) -> None:
    """:func:`dtw_kernel` of many pairs in one call: ``out[p]`` for ``first <= p < stop``
    is the distance of input ``rows[p]`` to template ``cols[p]``.

    ``inputs`` (ΣN, D) and ``templates`` (ΣM, D) are sequences stacked along the frames
    (C-contiguous float64), sequence q holding frames ``offsets[q]:offsets[q + 1]``. The
    values are bit-for-bit those of one :func:`dtw_kernel` call per pair; releases the GIL,
    so threads can share the pairs (:func:`.engine.pair_distances`)."""
    for p in range(first, stop):
        a = rows[p]
        b = cols[p]
        x = inputs[input_offsets[a] : input_offsets[a + 1]]
        y = templates[template_offsets[b] : template_offsets[b + 1]]
        out[p] = dtw_kernel(x, y, band)


@nb.njit(cache=True, nogil=True)
def _dtw_full_kernel(x: np.ndarray, y: np.ndarray, band: int) -> np.ndarray:
    """Accumulated cost matrix (N, M) with ``inf`` outside the band (for paths and plots)."""
    n = x.shape[0]
    m = y.shape[0]
    acc = np.full((n, m), np.inf)
    for i in range(n):
        lo, hi = band_rows(i, n, m, band)
        for j in range(lo, hi + 1):
            if i == 0 and j == 0:
                best = 0.0
            else:
                best = np.inf
                if i > 0:
                    best = min(best, acc[i - 1, j])
                    if j > 0:
                        best = min(best, acc[i - 1, j - 1])
                if j > 0:
                    best = min(best, acc[i, j - 1])
            acc[i, j] = best + _local_cost(x, i, y, j)
    return acc


def _pair(x: object, y: object) -> tuple[np.ndarray, np.ndarray]:
    x = as_sequence(x, "x", allow_1d=True)
    y = as_sequence(y, "y", allow_1d=True)
    if x.shape[1] != y.shape[1]:
        raise ValueError(
            f"x and y must have the same number of dimensions per frame, got "
            f"x of shape {x.shape} and y of shape {y.shape}"
        )
    return x, y


def dtw_distance(x: np.typing.ArrayLike, y: np.typing.ArrayLike, band: int | None = None) -> float:
    """DTW distance between an input ``x`` and a template ``y``.

    Parameters
    ----------
    x : array of shape (N, D), or (N,) for D = 1
        The input sequence (dtw-python's *query*), one row per frame, e.g. metres.
    y : array of shape (M, D), or (M,)
        The template sequence (dtw-python's *reference*), same D as ``x``.
    band : int or None
        Half-width R, in frames, of the slanted Sakoe-Chiba band; ``None`` for no band.
        The band is not symmetric in x and y when N ≠ M (its width is measured along
        the template axis).

    Returns
    -------
    float
        The sum of Euclidean frame distances along the cheapest warping path, in the
        units of the inputs; ``inf`` when the band admits no path.
    """
    x, y = _pair(x, y)
    return float(dtw_kernel(x, y, as_band(band)))


def dtw_path(
    x: np.typing.ArrayLike, y: np.typing.ArrayLike, band: int | None = None
) -> tuple[float, np.ndarray, np.ndarray]:
    """DTW distance, the optimal warping path and the accumulated cost matrix.

    This keeps the whole (N, M) matrix, so it is meant for plots and explanations
    (the paper's Fig. 2), not for recognition; :func:`dtw_distance` gives the same
    distance with O(M) memory.

    Returns
    -------
    distance : float
        As :func:`dtw_distance`.
    path : int array of shape (L, 2)
        The (i, j) cells of one cheapest path, from (0, 0) to (N−1, M−1); ties prefer
        the diagonal step, then the step along the input. Empty when no path exists.
    accumulated : float array of shape (N, M)
        Accumulated cost of every cell, ``inf`` outside the band.
    """
    x, y = _pair(x, y)
    acc = _dtw_full_kernel(x, y, as_band(band))
    n, m = acc.shape
    distance = float(acc[-1, -1])
    if not np.isfinite(distance):
        return distance, np.empty((0, 2), dtype=np.int64), acc
    i, j = n - 1, m - 1
    path = [(i, j)]
    while (i, j) != (0, 0):
        candidates = []
        if i > 0 and j > 0:
            candidates.append((acc[i - 1, j - 1], 0, i - 1, j - 1))
        if i > 0:
            candidates.append((acc[i - 1, j], 1, i - 1, j))
        if j > 0:
            candidates.append((acc[i, j - 1], 2, i, j - 1))
        _, _, i, j = min(candidates)
        path.append((i, j))
    return distance, np.array(path[::-1], dtype=np.int64), acc


def band_limits(n: int, m: int, band: int | None) -> np.ndarray:
    """Allowed template indices per input frame: int array (N, 2) of [first, last].

    A row with first > last has no allowed cell (the band leaves no path).
    """
    r = as_band(band)
    if n < 1 or m < 1:
        raise ValueError(f"n and m must be ≥ 1, got n={n}, m={m}")
    return np.array([band_rows(i, n, m, r) for i in range(n)], dtype=np.int64)
