"""The numba kernels of the batch engine (:mod:`.engine`): bounds, banded DTW, search.

Everything here is compiled by numba (``@njit(cache=True, nogil=True)``) but
:func:`prepare` and :func:`outputs`, plain Python over the kernels and numpy (nothing to
compile, and as fast: they only allocate, or call two kernels); none is
``parallel=True``: a search runs :func:`search_range` once per worker, in threads
(:meth:`.engine.TemplateStore.search`). :mod:`.engine` holds the Python side: the
:class:`~.engine.TemplateStore` whose arrays these kernels read, the result type, the
thread pool and :func:`~.engine.warm_up`. The algorithm (storage, lower bounds, best
first, early abandoning, both cores) is described in :mod:`.engine`'s docstring and in
docs/engine.md.

Public entry points (used by :mod:`.engine`): :func:`band_columns`,
:func:`template_envelopes`, :func:`geometry`, :func:`boxes`, :func:`prepare`,
:func:`outputs`, :func:`search_range`,
:func:`group_best`, :func:`distances_range`, the template states (:data:`EXACT` …) and
:data:`ROUND_DOWN`.

Conventions: the input ``x`` is (N, D) float64 and ``x_t`` its transpose (D, N); the
templates are stored dimension-major, ``frames_t`` (D, T), template k holding columns
``offsets[k]:offsets[k + 1]``; ``band`` is R in frames, -1 for no band (see
:func:`._validate.as_band`).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .dtw import band_rows

__all__ = [
    "ABANDONED",
    "EXACT",
    "PRUNED_BY_KEOGH",
    "PRUNED_BY_KIM",
    "PRUNED_BY_REVERSE",
    "REMOVED",
    "ROUND_DOWN",
    "band_columns",
    "boxes",
    "distances_range",
    "geometry",
    "group_best",
    "inner_kernels",
    "outputs",
    "prepare",
    "search_range",
    "template_envelopes",
]

#: States of a template after a search (REMOVED: a slot freed by TemplateStore.remove).
EXACT, PRUNED_BY_KIM, PRUNED_BY_KEOGH, ABANDONED, PRUNED_BY_REVERSE, REMOVED = 0, 1, 2, 3, 4, 5
#: Relative margin by which a lower bound must exceed a cutoff before a template is dropped.
_SAFETY = 1e-9
#: Factor applied to reported (not exact) bounds so that rounding never lifts them above J.
ROUND_DOWN = 1.0 - 1e-12


@nb.njit(cache=True, nogil=True)
def band_columns(j: int, n: int, m: int, band: int) -> tuple[int, int]:
    """First and last input frame whose band row contains template frame ``j`` (lo > hi: none).

    The column view of :func:`~.dtw.band_rows`: ``j`` indexes the template (``m``
    frames), the result the input (``n`` frames), both in frames, 0-based and inclusive;
    ``band`` is R in frames, or -1 for no band (then ``(0, n - 1)``).

    Uses the very expression of :func:`band_rows` (``abs(j - diag_i) <= band``) so that
    rows and columns agree on every cell.
    """
    if band < 0:
        return 0, n - 1
    if n == 1:
        return (0, 0) if abs(j - 0.0) <= band else (1, 0)
    if m == 1:
        return (0, n - 1) if abs(j - 0.0) <= band else (1, 0)
    s = (m - 1) / (n - 1)
    lo = max(0, int(math.ceil((j - band) / s)))  # noqa: RUF046
    lo = min(lo, n - 1)
    while lo > 0 and abs(j - ((lo - 1) * (m - 1)) / (n - 1)) <= band:
        lo -= 1
    while lo < n and abs(j - (lo * (m - 1)) / (n - 1)) > band:
        lo += 1
    hi = min(n - 1, int(math.floor((j + band) / s)))  # noqa: RUF046
    hi = max(hi, 0)
    while hi < n - 1 and abs(j - ((hi + 1) * (m - 1)) / (n - 1)) <= band:
        hi += 1
    while hi >= 0 and abs(j - (hi * (m - 1)) / (n - 1)) > band:
        hi -= 1
    return lo, hi


@nb.njit(cache=True, nogil=True)
def _range_tables(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sparse tables of the input's per-dimension minima and maxima over windows of
    2^level frames: ``lows[level, k, i] = min(x[i : i + 2**level, k])`` (and ``highs``
    for max), with ``levels[w]`` the level of a window of w frames. Built once per query
    (O(N log N · D)); then the min or max of any window is two look-ups."""
    n, d = x.shape
    levels = np.zeros(n + 1, dtype=np.int64)
    for w in range(2, n + 1):
        levels[w] = levels[w // 2] + 1
    count = levels[n] + 1
    lows = np.empty((count, d, n))
    highs = np.empty((count, d, n))
    for k in range(d):
        for i in range(n):
            lows[0, k, i] = x[i, k]
            highs[0, k, i] = x[i, k]
    for lv in range(1, count):
        half = 1 << (lv - 1)
        for k in range(d):
            for i in range(n - (1 << lv) + 1):
                a, b = lows[lv - 1, k, i], lows[lv - 1, k, i + half]
                lows[lv, k, i] = a if a < b else b
                a, b = highs[lv - 1, k, i], highs[lv - 1, k, i + half]
                highs[lv, k, i] = a if a > b else b
    return levels, lows, highs


@nb.njit(cache=True, nogil=True)
def _columns(n: int, m: int, band: int, col_lo: np.ndarray, col_hi: np.ndarray) -> bool:
    """Per template frame j < m: the band column's first and last input rows (the input
    has ``n`` frames), into ``col_lo``/``col_hi`` (m,); stops at, and returns False on,
    the first empty column (then no path exists), leaving the later ones as they were."""
    for j in range(m):
        lo, hi = band_columns(j, n, m, band)
        col_lo[j] = lo
        col_hi[j] = hi
        if lo > hi:
            return False
    return True


@nb.njit(cache=True, nogil=True)
def _envelope(
    m: int,
    tables: tuple[np.ndarray, np.ndarray, np.ndarray],
    lower: np.ndarray,
    upper: np.ndarray,
    col_lo: np.ndarray,
    col_hi: np.ndarray,
) -> None:
    """Per template frame j < m, up to the first empty band column: the input's min and
    max over the column's rows (``col_lo``/``col_hi``, :func:`_columns`), into
    ``lower``/``upper`` (D, m).

    ``tables`` are the input's :func:`_range_tables`: each column's min and max are two
    look-ups each, the same values as a scan of its rows.
    """
    levels, lows, highs = tables
    d = lows.shape[1]
    for j in range(m):
        lo = col_lo[j]
        hi = col_hi[j]
        if lo > hi:
            return
        lv = levels[hi - lo + 1]
        b = hi - (1 << lv) + 1
        for k in range(d):
            p, q = lows[lv, k, lo], lows[lv, k, b]
            lower[k, j] = p if p < q else q
            p, q = highs[lv, k, lo], highs[lv, k, b]
            upper[k, j] = p if p > q else q


@nb.njit(cache=True, nogil=True)
def _keogh_terms(
    frames_t: np.ndarray, a: int, m: int, lower: np.ndarray, upper: np.ndarray, out: np.ndarray
) -> None:
    """out[j] = distance from template frame j to the input's box j, for j < m.

    Templates are stored dimension-major (D, T), so the inner loop runs over contiguous
    frames and vectorises; the comparisons are selects (branch-free), since on random
    data an if/elif mispredicts on every element.
    """
    d = frames_t.shape[0]
    for j in range(m):
        out[j] = 0.0
    for c in range(d):
        # a slice, indexed from 0: numba must guard ``row[a + j]`` against negative
        # indices (a is not known to be >= 0), which keeps the loop from vectorising
        # (2x slower, measured)
        row = frames_t[c, a : a + m]
        lo = lower[c]
        hi = upper[c]
        for j in range(m):
            v = row[j]
            # lo <= hi, so at most one of these is positive: max(lo - v, v - hi, 0)
            below = lo[j] - v
            above = v - hi[j]
            diff = below if below > above else above
            diff = diff if diff > 0.0 else 0.0
            out[j] += diff * diff
    for j in range(m):
        out[j] = math.sqrt(out[j])


@nb.njit(cache=True, nogil=True)
def _sum(values: np.ndarray, m: int) -> float:
    """values[0] + … + values[m−1], in eight interleaved partial sums.

    One running sum is a chain of dependent additions (4 cycles each); eight chains let
    the core overlap them and the compiler vectorise (the bound stage: 1.6x, measured).
    The order of the additions is fixed, so the result is deterministic; it differs from
    the left-to-right sum by rounding only, which the pruning margin covers.
    """
    s0 = s1 = s2 = s3 = s4 = s5 = s6 = s7 = 0.0
    full = m - m % 8
    for j in range(0, full, 8):
        s0 += values[j]
        s1 += values[j + 1]
        s2 += values[j + 2]
        s3 += values[j + 3]
        s4 += values[j + 4]
        s5 += values[j + 5]
        s6 += values[j + 6]
        s7 += values[j + 7]
    tail = 0.0
    for j in range(full, m):
        tail += values[j]
    return (((s0 + s4) + (s1 + s5)) + ((s2 + s6) + (s3 + s7))) + tail


@nb.njit(cache=True, nogil=True)
def template_envelopes(
    frames_t: np.ndarray, offsets: np.ndarray, radius: int, lower: np.ndarray, upper: np.ndarray
) -> None:
    """Per template frame j: min and max of the template over frames j−radius..j+radius.

    Fills ``lower``/``upper`` (D, T) like ``frames_t``. Row i of the band allows template
    frames ``|j − diag_i| ≤ R``, a subset of the window centred on round(diag_i), so these
    boxes bound what any input frame can be matched with (see :func:`_reverse_terms`).
    """
    d = frames_t.shape[0]
    for k in range(offsets.shape[0] - 1):
        a = offsets[k]
        m = offsets[k + 1] - a
        for c in range(d):
            row = frames_t[c, a : a + m]
            for j in range(m):
                lo = max(0, j - radius)
                hi = min(m - 1, j + radius)
                mn = row[lo]
                mx = mn
                for q in range(lo + 1, hi + 1):
                    v = row[q]
                    mn = v if v < mn else mn
                    mx = v if v > mx else mx
                lower[c, a + j] = mn
                upper[c, a + j] = mx


@nb.njit(cache=True, nogil=True)
def _reverse_terms(
    x: np.ndarray,
    env_lo: np.ndarray,
    env_hi: np.ndarray,
    a: int,
    centre: np.ndarray,
    out: np.ndarray,
    limit: float,
) -> float:
    """out[i] = distance from input frame i to the template's box around frame centre[i];
    returns their sum, a lower bound of the DTW (every input frame is matched at least
    once, with a template frame inside that box). Stops as soon as the sum passes
    ``limit`` (``inf``: never) and returns the partial sum, still a lower bound; ``out``
    is then incomplete."""
    n, d = x.shape
    total = 0.0
    for i in range(n):
        if total > limit:
            return total
        q = a + centre[i]
        acc = 0.0
        for c in range(d):
            v = x[i, c]
            below = env_lo[c, q] - v
            above = v - env_hi[c, q]
            diff = below if below > above else above
            diff = diff if diff > 0.0 else 0.0
            acc += diff * diff
        out[i] = math.sqrt(acc)
        total += out[i]
    return total


@nb.njit(cache=True, nogil=True)
def _end_terms(x: np.ndarray, frames_t: np.ndarray, a: int, m: int, terms: np.ndarray) -> float:
    """Replace the first and last LB_Keogh terms by the exact end cells; return LB_Kim.

    Every path holds (0, 0) in column 0 and (N−1, M−1) in column M−1, and both costs are
    at least their column's box term, so the sum stays a lower bound and gets tighter.
    """
    n, d = x.shape
    acc0 = 0.0
    acc1 = 0.0
    for c in range(d):
        diff0 = x[0, c] - frames_t[c, a]
        diff1 = x[n - 1, c] - frames_t[c, a + m - 1]
        acc0 += diff0 * diff0
        acc1 += diff1 * diff1
    first = math.sqrt(acc0)
    last = math.sqrt(acc1) if (n > 1 or m > 1) else 0.0
    if m > 1:
        terms[0] = first
        terms[m - 1] = last
    else:  # one column holds both end cells
        terms[0] = first + last
    return first + last


@nb.njit(cache=True, nogil=True)
def _dtw_columns(
    x_t: np.ndarray,
    frames_t: np.ndarray,
    a: int,
    m: int,
    col_lo: np.ndarray,
    col_hi: np.ndarray,
    limit: float,
    threshold: float,
    margin: float,
    suffix: np.ndarray,
    rows_after: np.ndarray,
    prev: np.ndarray,
    curr: np.ndarray,
    cost: np.ndarray,
) -> tuple[float, bool, int]:
    """Column-major banded DTW of the input (``x_t``, D × N) and template frames a..a+m.

    ``col_lo``/``col_hi`` are the band's input rows per template frame (from
    :func:`_envelope`); ``suffix[j]`` is a lower bound of the cost of columns j..M−1
    (``suffix[M] = 0``) and ``rows_after[i]`` one of the cost of input rows i..N−1
    (``rows_after[N] = 0``): a path through cell (i, j) still visits columns j+1.. and
    rows i+1.., so ``D(i, j) + max(suffix[j+1], rows_after[i+1])`` bounds its final cost,
    and the minimum of that over column j bounds the distance. ``prev``,
    ``curr`` and ``cost`` (≥ N) are scratch. Returns (distance, True, cells) when done,
    or (a lower bound of the distance, False, cells) as soon as that bound exceeds both
    ``limit`` (a distance) and, divided by ``threshold``, ``margin`` (a J): the second
    test keeps the decision exact where J underflows to 0 (huge thresholds). The additions
    are those of the row-major kernel, so a finished distance is bit-for-bit
    :func:`~gesturebot.recognition.dtw_distance`.
    """
    d, n = x_t.shape
    inf = np.inf
    prev_lo, prev_hi = 0, -1
    cells = 0
    for j in range(m):
        lo = col_lo[j]
        hi = col_hi[j]
        if lo > hi:
            return inf, True, cells
        w = hi - lo + 1
        # the column's local costs first: independent, so they vectorise (sqrt included),
        # and the dependent chain below is left with one add and two selects per cell
        for ii in range(w):
            cost[ii] = 0.0
        for k in range(d):
            yk = frames_t[k, a + j]
            xr = x_t[k, lo : hi + 1]
            for ii in range(w):
                diff = xr[ii] - yk
                cost[ii] += diff * diff
        for ii in range(w):
            cost[ii] = math.sqrt(cost[ii])
        left = inf  # accumulated cost of (i-1, j)
        for i in range(lo, hi + 1):
            # Selects, not branches: which predecessor is cheapest is data-dependent and
            # would be mispredicted about half the time (2.4x slower, measured).
            p = prev[i] if (i >= prev_lo and i <= prev_hi) else inf  # from (i, j-1)
            q = prev[i - 1] if (i - 1 >= prev_lo and i - 1 <= prev_hi) else inf  # (i-1, j-1)
            best = p if p < q else q
            best = best if best < left else left
            if i == 0 and j == 0:
                best = 0.0
            v = best + cost[i - lo]
            curr[i] = v
            left = v
        cells += w
        # every path through (i, j) still has columns j+1.. and rows i+1.. to visit
        after = suffix[j + 1]
        bound = inf
        for i in range(lo, hi + 1):
            rest = rows_after[i + 1]
            rest = rest if rest > after else after
            v = curr[i] + rest
            bound = bound if bound < v else v
        if bound > limit and bound / threshold > margin:
            return bound, False, cells
        prev, curr = curr, prev
        prev_lo, prev_hi = lo, hi
    if prev_hi != n - 1:
        return inf, True, cells
    return prev[n - 1], True, cells


#: Survivors of one length whose DTWs run together, one per lane (see _dtw_lanes).
_LANES = 4


@nb.njit(cache=True, nogil=True)
def _dtw_lanes(
    x_t: np.ndarray,
    frames_t: np.ndarray,
    starts: np.ndarray,
    m: int,
    col_lo: np.ndarray,
    col_hi: np.ndarray,
    limits: np.ndarray,
    thresholds: np.ndarray,
    margins: np.ndarray,
    suffix: np.ndarray,
    rows_after: np.ndarray,
    out: np.ndarray,
    finished: np.ndarray,
) -> int:
    """:func:`_dtw_columns` for _LANES templates of the same length at once.

    One DTW's dependent chain leaves most of a core idle; running _LANES chains side by
    side (the lane index innermost) lets the core overlap them: 1.36x the cells per
    second of four calls of :func:`_dtw_columns` (measured). Each lane performs exactly
    the operations of :func:`_dtw_columns`, so its distance is bit-for-bit the same.
    ``starts``, ``limits``, ``thresholds`` and ``margins`` are per lane; ``suffix`` is
    (_LANES, M + 1) and ``rows_after`` (_LANES, N + 1). Fills ``out`` (the distance, or
    the bound at which the lane was abandoned) and ``finished``; returns cells × lanes.
    """
    d, n = x_t.shape
    inf = np.inf
    # prev/curr hold +inf outside the band's rows, so the inner loop needs no range tests
    prev = np.full((n, _LANES), inf)
    curr = np.full((n, _LANES), inf)
    cost = np.empty((n, _LANES))
    left = np.empty(_LANES)
    colmin = np.empty(_LANES)
    yk = np.empty(_LANES)
    active = np.ones(_LANES, dtype=np.bool_)
    prev_lo, prev_hi = 0, -1
    cells = 0
    for j in range(m):
        lo = col_lo[j]
        hi = col_hi[j]
        if lo > hi:
            for q in range(_LANES):
                if active[q]:
                    out[q] = inf
                    finished[q] = True
            return cells * _LANES
        w = hi - lo + 1
        cost[:w, :] = 0.0
        for k in range(d):
            for q in range(_LANES):
                yk[q] = frames_t[k, starts[q] + j]
            xr = x_t[k, lo : hi + 1]
            for ii in range(w):
                v = xr[ii]
                for q in range(_LANES):
                    diff = v - yk[q]
                    cost[ii, q] += diff * diff
        for ii in range(w):
            for q in range(_LANES):
                cost[ii, q] = math.sqrt(cost[ii, q])
        for q in range(_LANES):
            left[q] = inf
        for i in range(lo, hi + 1):
            c = i - lo
            if i == 0 and j == 0:
                for q in range(_LANES):
                    curr[0, q] = 0.0 + cost[0, q]
                    left[q] = curr[0, q]
                continue
            im1 = i - 1 if i >= 1 else 0
            has_diag = i >= 1
            for q in range(_LANES):
                p = prev[i, q]
                r = prev[im1, q] if has_diag else inf
                best = p if p < r else r
                best = best if best < left[q] else left[q]
                v = best + cost[c, q]
                curr[i, q] = v
                left[q] = v
        for q in range(_LANES):
            colmin[q] = inf
        for i in range(lo, hi + 1):
            for q in range(_LANES):
                rest = rows_after[q, i + 1]
                after = suffix[q, j + 1]
                rest = rest if rest > after else after
                v = curr[i, q] + rest
                colmin[q] = colmin[q] if colmin[q] < v else v
        cells += w
        alive = 0
        for q in range(_LANES):
            if not active[q]:
                continue
            bound = colmin[q]
            if bound > limits[q] and bound / thresholds[q] > margins[q]:
                active[q] = False
                out[q] = bound
                finished[q] = False
            else:
                alive += 1
        if alive == 0:
            return cells * _LANES
        for i in range(prev_lo, prev_hi + 1):  # back to +inf for the next column's reads
            for q in range(_LANES):
                prev[i, q] = inf
        prev, curr = curr, prev
        prev_lo, prev_hi = lo, hi
    for q in range(_LANES):
        if active[q]:
            out[q] = prev[n - 1, q] if prev_hi == n - 1 else inf
            finished[q] = True
    return cells * _LANES


@nb.njit(cache=True, nogil=True)
def geometry(n: int, unique_lengths: np.ndarray, band: int, radius: int) -> tuple[np.ndarray, ...]:
    """What :func:`prepare` gives that depends on the input's length alone, not its
    values: per template length present, the band's columns, its cells and the template
    frame each input row's band is centred on (:class:`~.engine.TemplateStore` keeps it
    per input length between searches).

    ``n`` is the input's length in frames; the rest as in :func:`prepare`. Returns
    ``index`` (M + 1,), ``col_lo``, ``col_hi`` (L, M), ``ok`` (L,), ``cells`` (L,),
    ``centre`` (L, N) and ``rev_ok`` (L,) as :func:`prepare` describes them."""
    count = unique_lengths.shape[0]
    max_m = unique_lengths[count - 1]
    index = np.full(max_m + 1, -1, dtype=np.int64)
    col_lo = np.ones((count, max_m), dtype=np.int64)
    col_hi = np.zeros((count, max_m), dtype=np.int64)
    ok = np.empty(count, dtype=np.bool_)
    cells = np.zeros(count, dtype=np.int64)
    centre = np.zeros((count, n), dtype=np.int64)
    rev_ok = np.ones(count, dtype=np.bool_)
    for e in range(count):
        m = unique_lengths[e]
        index[m] = e
        ok[e] = _columns(n, m, band, col_lo[e], col_hi[e])
        for i in range(n):
            lo, hi = band_rows(i, n, m, band)
            if hi >= lo:
                cells[e] += hi - lo + 1
            diag = (i * (m - 1)) / (n - 1) if n > 1 else 0.0
            c = min(m - 1, max(0, int(math.floor(diag + 0.5))))  # noqa: RUF046
            centre[e, i] = c
            if hi >= lo and (lo < c - radius or hi > c + radius):
                rev_ok[e] = False  # should not happen; never use a bound that might not hold
    return index, col_lo, col_hi, ok, cells, centre, rev_ok


@nb.njit(cache=True, nogil=True)
def boxes(
    x: np.ndarray, unique_lengths: np.ndarray, col_lo: np.ndarray, col_hi: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """What :func:`prepare` gives that depends on the input's values: ``lower``,
    ``upper`` (L, D, M), the input's box per band column (``col_lo``, ``col_hi`` from
    :func:`geometry`; zeros past a length's first empty column, which are still read)."""
    d = x.shape[1]
    count = unique_lengths.shape[0]
    max_m = unique_lengths[count - 1]
    lower = np.zeros((count, d, max_m))
    upper = np.zeros((count, d, max_m))
    tables = _range_tables(x)
    for e in range(count):
        _envelope(unique_lengths[e], tables, lower[e], upper[e], col_lo[e], col_hi[e])
    return lower, upper


def prepare(
    x: np.ndarray, unique_lengths: np.ndarray, band: int, radius: int
) -> tuple[np.ndarray, ...]:
    """Per template length present: band columns, input envelopes, band cells, and the
    template frame each input row's band is centred on (for :func:`_reverse_terms`):
    :func:`geometry` and :func:`boxes` together.

    ``x`` is the input (N, D) float64; ``unique_lengths`` the template lengths present,
    ascending (int64, in frames); ``band`` R in frames (-1: none); ``radius`` the
    templates' envelope radius in frames. Returns, with L = len(unique_lengths) and
    M = the longest length: ``index`` (M + 1,) length -> row of the others (-1: absent);
    ``lower``, ``upper`` (L, D, M) the input's box per band column; ``col_lo``,
    ``col_hi`` (L, M) the band's input rows per column; ``ok`` (L,) whether every column
    has a cell; ``cells`` (L,) band cells of a full DTW; ``centre`` (L, N) the template
    frame each input row is centred on; ``rev_ok`` (L,) whether the reverse bound holds."""
    index, col_lo, col_hi, ok, cells, centre, rev_ok = geometry(
        x.shape[0], unique_lengths, band, radius
    )
    lower, upper = boxes(x, unique_lengths, col_lo, col_hi)
    return index, lower, upper, col_lo, col_hi, ok, cells, centre, rev_ok


@nb.njit(cache=True, nogil=True)
def _bounds_range(
    first: int,
    stop: int,
    x: np.ndarray,
    frames_t: np.ndarray,
    offsets: np.ndarray,
    thresholds: np.ndarray,
    index: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    ok: np.ndarray,
    live: np.ndarray,
    kim: np.ndarray,
    keogh: np.ndarray,
    max_m: int,
) -> None:
    """LB_Kim and LB_Keogh, divided by the threshold, of templates first..stop-1."""
    terms = np.empty(max_m)
    for k in range(first, stop):
        if not live[k]:  # a removed template: never a candidate
            kim[k] = np.inf
            keogh[k] = np.inf
            continue
        a = offsets[k]
        m = offsets[k + 1] - a
        e = index[m]
        if not ok[e]:  # the band leaves no path: the distance is inf, and so are its bounds
            kim[k] = np.inf
            keogh[k] = np.inf
            continue
        _keogh_terms(frames_t, a, m, lower[e], upper[e], terms)
        lb = _end_terms(x, frames_t, a, m, terms)
        box = _sum(terms, m)
        kim[k] = lb / thresholds[k]
        keogh[k] = box / thresholds[k]


@nb.njit(cache=True, nogil=True)
def _record(k, dist, exact, t, slots, thresholds, bests, costs, distances, states) -> None:
    """Store the outcome of template k's DTW (exact, or abandoned at bound ``dist``)."""
    j_cost = dist / thresholds[k]
    if exact:
        costs[k] = j_cost
        distances[k] = dist
        states[k] = EXACT
        s = slots[k]
        if j_cost < bests[t, s]:
            bests[t, s] = j_cost
    else:
        # the bound's sums run in another order than the DTW's: a hair below, so that
        # a reported bound never exceeds the true J by an ulp
        costs[k] = j_cost * ROUND_DOWN
        states[k] = ABANDONED


@nb.njit(cache=True, nogil=True)
def _margin(bests: np.ndarray, s: int) -> float:
    """The cutoff of slot s (the lowest exact J any worker found) with its safety slack:
    relative, and at least one ulp where the cutoff is tiny."""
    cutoff = bests[0, s]
    for w in range(1, bests.shape[0]):
        cutoff = bests[w, s] if bests[w, s] < cutoff else cutoff
    return max(cutoff * (1.0 + _SAFETY), np.nextafter(cutoff, np.inf))


@nb.njit(cache=True, nogil=True)
def _queue(q, m, suffix, rows_after, batch_suffix, batch_rows) -> None:
    """Copy a survivor's suffix sums (m + 1,) and row bounds (N + 1,) into lane q.

    Element by element, not as slice assignments: numba builds an array copy's
    shape-mismatch message from the shapes at run time, and compiling that string
    formatting took over half of the search's compilation (measured: 5 of 9 s)."""
    for j in range(m + 1):
        batch_suffix[q, j] = suffix[j]
    for i in range(rows_after.shape[0]):
        batch_rows[q, i] = rows_after[i]


@nb.njit(cache=True, nogil=True)
def _visit(
    t: int,
    x: np.ndarray,
    x_t: np.ndarray,
    frames_t: np.ndarray,
    offsets: np.ndarray,
    thresholds: np.ndarray,
    slots: np.ndarray,
    live: np.ndarray,
    order: np.ndarray,
    kim: np.ndarray,
    keogh: np.ndarray,
    index: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    col_lo: np.ndarray,
    col_hi: np.ndarray,
    env_lo: np.ndarray,
    env_hi: np.ndarray,
    centre: np.ndarray,
    rev_ok: np.ndarray,
    bests: np.ndarray,
    costs: np.ndarray,
    distances: np.ndarray,
    states: np.ndarray,
    cells: np.ndarray,
    max_m: int,
) -> None:
    """Worker t visits the templates of ``order``, in that order (best bound first).

    It writes only row t of ``bests`` (per slot: the lowest exact J it has found) and reads
    every row, so workers share cutoffs without write races.
    """
    n = x.shape[0]
    prev = np.empty(n)
    curr = np.empty(n)
    scratch = np.empty(n)
    suffix = np.empty(max_m + 1)
    rows_after = np.zeros(n + 1)
    # survivors of one length wait here until _LANES of them run together (_dtw_lanes)
    batch = np.empty(_LANES, dtype=np.int64)
    batch_suffix = np.empty((_LANES, max_m + 1))
    batch_rows = np.empty((_LANES, n + 1))
    starts = np.empty(_LANES, dtype=np.int64)
    limits = np.empty(_LANES)
    lane_thr = np.empty(_LANES)
    margins = np.empty(_LANES)
    lane_out = np.empty(_LANES)
    lane_done = np.empty(_LANES, dtype=np.bool_)
    filled = 0
    batch_m = -1
    done = 0
    count = order.shape[0]
    for idx in range(count + 1):
        run = idx == count  # the end: run what is queued
        k = -1
        m = 0
        if not run:
            k = order[idx]
            if not live[k]:
                costs[k] = np.inf
                states[k] = REMOVED
                continue
            margin = _margin(bests, slots[k])
            if kim[k] > margin:
                costs[k] = kim[k] * ROUND_DOWN
                states[k] = PRUNED_BY_KIM
                continue
            if keogh[k] > margin:
                costs[k] = keogh[k] * ROUND_DOWN
                states[k] = PRUNED_BY_KEOGH
                continue
            a = offsets[k]
            m = offsets[k + 1] - a
            e = index[m]
            limit = margin * thresholds[k] * (1.0 + _SAFETY)
            # the reverse bound first (input frames against the template's boxes): it
            # drops most of what LB_Keogh leaves, before the suffix sums are built
            if rev_ok[e]:
                total = _reverse_terms(x, env_lo, env_hi, a, centre[e], rows_after, limit)
                if total > limit and total / thresholds[k] > margin:
                    costs[k] = total / thresholds[k] * ROUND_DOWN
                    states[k] = PRUNED_BY_REVERSE
                    continue
                rows_after[n] = 0.0
                for i in range(n - 1, -1, -1):
                    rows_after[i] += rows_after[i + 1]
            else:
                for i in range(n + 1):
                    rows_after[i] = 0.0
            _keogh_terms(frames_t, a, m, lower[e], upper[e], suffix)
            _end_terms(x, frames_t, a, m, suffix)
            suffix[m] = 0.0
            for j in range(m - 1, -1, -1):  # terms -> suffix sums, for early abandoning
                suffix[j] += suffix[j + 1]
            if filled == 0 or m == batch_m:
                batch[filled] = k
                _queue(filled, m, suffix, rows_after, batch_suffix, batch_rows)
                batch_m = m
                filled += 1
                k = -1  # queued
                if filled < _LANES:
                    continue
            run = True  # a full batch, or a survivor of another length
        if filled == _LANES:
            e = index[batch_m]
            for q in range(_LANES):  # cutoffs as they are now, not when queued
                kq = batch[q]
                margins[q] = _margin(bests, slots[kq])
                limits[q] = margins[q] * thresholds[kq] * (1.0 + _SAFETY)
                lane_thr[q] = thresholds[kq]
                starts[q] = offsets[kq]
            done += _dtw_lanes(x_t, frames_t, starts, batch_m, col_lo[e], col_hi[e], limits,
                               lane_thr, margins, batch_suffix, batch_rows, lane_out,
                               lane_done)  # fmt: skip
            for q in range(_LANES):
                _record(batch[q], lane_out[q], lane_done[q], t, slots, thresholds, bests,
                        costs, distances, states)  # fmt: skip
        else:
            e = index[batch_m] if filled > 0 else 0
            for q in range(filled):
                kq = batch[q]
                mq = _margin(bests, slots[kq])
                dist, exact, used = _dtw_columns(
                    x_t, frames_t, offsets[kq], batch_m, col_lo[e], col_hi[e],
                    mq * thresholds[kq] * (1.0 + _SAFETY), thresholds[kq], mq,
                    batch_suffix[q], batch_rows[q], prev, curr, scratch,
                )  # fmt: skip
                done += used
                _record(kq, dist, exact, t, slots, thresholds, bests, costs, distances, states)
        filled = 0
        if k >= 0:  # the survivor of another length starts the next batch
            batch[0] = k
            _queue(0, m, suffix, rows_after, batch_suffix, batch_rows)
            batch_m = m
            filled = 1
    cells[t] += done


@nb.njit(cache=True, nogil=True)
def _argsort(keys: np.ndarray) -> np.ndarray:
    """Indices that sort ``keys`` ascending (Shell sort, Ciura's gaps).

    Not np.argsort: numba's sort costs over a second of compilation at first use, and the
    order only steers how fast cutoffs fall, never what a search finds.
    """
    n = keys.shape[0]
    order = np.arange(n)
    gaps = (1750, 701, 301, 132, 57, 23, 10, 4, 1)
    for gap in gaps:
        if gap >= n:
            continue
        for i in range(gap, n):
            item = order[i]
            key = keys[item]
            j = i
            while j >= gap and keys[order[j - gap]] > key:
                order[j] = order[j - gap]
                j -= gap
            order[j] = item
    return order


@nb.njit(cache=True, nogil=True)
def _reorder(items, share, base, shift) -> None:
    """Sort ``items`` (indices into ``share`` once ``base`` is taken off) by ``share``
    ascending, in place, and add ``shift`` to each (loops, not fancy indexing and slice
    assignment: see :func:`_queue`)."""
    count = items.shape[0]
    keys = np.empty(count)
    for q in range(count):
        keys[q] = share[items[q] - base]
    order = _argsort(keys)
    sorted_items = np.empty(count, dtype=np.int64)
    for q in range(count):
        sorted_items[q] = items[order[q]] + shift
    for q in range(count):
        items[q] = sorted_items[q]


@nb.njit(cache=True, nogil=True)
def _search_range(
    first, stop, t, x, x_t, frames_t, offsets, thresholds, slots, live, kim, keogh, index,
    lower, upper, ok, col_lo, col_hi, env_lo, env_hi, centre, rev_ok, bests, costs, distances,
    states, cells, max_m,
):  # fmt: skip
    """Worker t: bound templates first..stop-1, then visit them best first.

    One call per worker and query, with no barrier between the stages: each worker sorts
    its own share, and the workers share cutoffs through ``bests`` (row t is this
    worker's). Waking a sleeping thread twice per query cost more than the second stage
    gained from a global order (measured).
    """
    _bounds_range(first, stop, x, frames_t, offsets, thresholds, index, lower, upper, ok, live,
                  kim, keogh, max_m)  # fmt: skip
    count = stop - first
    if count <= 0:
        return
    share = np.empty(count)
    for k in range(count):
        a, b = kim[first + k], keogh[first + k]
        share[k] = a if a >= b else b
    # Seeds: each slot's template of lowest bound, visited first, so that every slot has a
    # cutoff before the rest is ordered.
    n_slots = bests.shape[1]
    seed = np.full(n_slots, -1, dtype=np.int64)
    for k in range(count):
        s = slots[first + k]
        if s >= 0 and share[k] < np.inf and (seed[s] < 0 or share[k] < share[seed[s]]):
            seed[s] = k
    order = np.empty(count, dtype=np.int64)
    n_seeds = 0
    for s in range(n_slots):
        if seed[s] >= 0:
            order[n_seeds] = seed[s]
            n_seeds += 1
    seeds = order[:n_seeds]
    _reorder(seeds, share, 0, first)
    # two visits, seeds then the rest, through one call site: a second call would have
    # LLVM inline the visit's whole body twice (seconds more compilation, nothing faster)
    items = seeds
    for phase in range(2):
        if phase == 1:
            # Only templates whose bound is under their slot's cutoff now can still matter,
            # and cutoffs only fall: sort those (usually a few percent), and let the rest
            # be marked as pruned in any order.
            is_seed = np.zeros(count, dtype=np.bool_)
            for q in range(n_seeds):
                is_seed[seeds[q] - first] = True
            head = n_seeds
            tail = count
            for k in range(count):
                if is_seed[k]:
                    continue
                s = slots[first + k]
                if s >= 0 and share[k] <= _margin(bests, s):
                    order[head] = k
                    head += 1
                else:
                    tail -= 1
                    order[tail] = k
            _reorder(order[n_seeds:head], share, 0, 0)
            items = order[n_seeds:]
            for q in range(count - n_seeds):
                items[q] += first
        _visit(t, x, x_t, frames_t, offsets, thresholds, slots, live, items, kim, keogh,
               index, lower, upper, col_lo, col_hi, env_lo, env_hi, centre, rev_ok, bests,
               costs, distances, states, cells, max_m)  # fmt: skip


def outputs(K: int, workers: int, n_slots: int) -> tuple[np.ndarray, ...]:
    """Per-search arrays for K templates: ``kim``, ``keogh`` (K,) the stage-1 bounds,
    ``bests`` (workers, n_slots) the cutoffs (a row per worker), ``costs`` (K,),
    ``distances`` (K,) NaN until computed, ``states`` (K,) int8, ``cells`` (workers,)."""
    bests = np.full((workers, n_slots), np.inf)
    states = np.empty(K, dtype=np.int8)
    cells = np.zeros(workers, dtype=np.int64)
    return (np.empty(K), np.empty(K), bests, np.empty(K), np.full(K, np.nan), states,
            cells)  # fmt: skip


#: The kernel a search runs once per worker (see :meth:`.engine.TemplateStore.search`):
#: ``search_range(first, stop, t, x, x_t, frames_t, offsets, thresholds, slots, live,
#: kim, keogh, index, lower, upper, ok, col_lo, col_hi, env_lo, env_hi, centre, rev_ok,
#: bests, costs, distances, states, cells, max_m)`` bounds templates first..stop-1 and
#: visits them best first, as worker t. The arrays are a
#: :class:`~.engine.TemplateStore`'s (K templates, T stored frames): ``x`` (N, D) and
#: ``x_t`` (D, N) the input; ``frames_t``, ``env_lo``, ``env_hi`` (D, ≥ T); ``offsets``
#: (K + 1,); ``thresholds`` (K,) in distance units; ``slots`` (K,) each template's cutoff
#: slot (-1: none); ``live`` (K,) bool; then :func:`prepare`'s and :func:`outputs`'
#: arrays; ``max_m`` the longest template. Workers write disjoint ranges and their own
#: row of ``bests``, and read every row, so several may run at once in threads (the
#: kernel releases the GIL): one compiled function serves one core and many, which
#: halves what a fresh install compiles.
search_range = _search_range


@nb.njit(cache=True, nogil=True)
def distances_range(
    first, stop, x_t, frames_t, offsets, live, index, col_lo, col_hi, out, max_m
):  # fmt: skip
    """Plain batch: the full DTW distance of templates first..stop-1, no pruning.

    Writes ``out[k]`` (distance units; ``inf`` for a removed template) for
    ``first <= k < stop``; ``index``, ``col_lo``, ``col_hi`` come from :func:`prepare`,
    the other arrays as in :func:`search_one`. Releases the GIL, so threads can share
    the templates (:func:`~.engine.TemplateStore.distances`)."""
    n = x_t.shape[1]
    zeros = np.zeros(max_m + n + 2)
    prev = np.empty(n)
    curr = np.empty(n)
    scratch = np.empty(n)
    for k in range(first, stop):
        if not live[k]:
            out[k] = np.inf
            continue
        a = offsets[k]
        m = offsets[k + 1] - a
        e = index[m]
        dist, _, _ = _dtw_columns(x_t, frames_t, a, m, col_lo[e], col_hi[e], np.inf, 1.0,
                                  np.inf, zeros, zeros, prev, curr, scratch)  # fmt: skip
        out[k] = dist


@nb.njit(cache=True, nogil=True)
def group_best(costs, states, bounds, scope, n_scope, slots, ranks, n_slots):
    """One pass over a search's templates, grouped: the winners and every slot's floor.

    ``costs``, ``states`` and ``bounds`` (K,) are a search's outputs (J, states, stage-1
    bounds as J); ``scope`` (K,) the group of each template (groups outside 0..``n_scope`` - 1
    are left out); ``slots`` (K,) each template's gesture (< ``n_slots``, -1: removed) and
    ``ranks`` (K,) its tie-break order. Returns ``winners`` (n_scope,): per group, the
    template of lowest exact J, ties to the lowest (slot, rank), -1 where none; and
    ``floors`` (n_slots,): per slot, the lowest bound of its live templates (``inf``
    where none). The Python loop over gestures this replaces grew with the library.
    """
    winners = np.full(n_scope, -1, dtype=np.int64)
    floors = np.full(n_slots, np.inf)
    for k in range(costs.shape[0]):
        s = slots[k]
        if 0 <= s < n_slots and bounds[k] < floors[s]:
            floors[s] = bounds[k]
        g = scope[k]
        if g < 0 or g >= n_scope or states[k] != EXACT:
            continue
        b = winners[g]
        if b < 0:
            winners[g] = k
            continue
        c, cb = costs[k], costs[b]
        if c < cb or (
            c == cb and (slots[k] < slots[b] or (slots[k] == slots[b] and ranks[k] < ranks[b]))
        ):
            winners[g] = k
    return winners, floors


def inner_kernels() -> dict:
    """The search's inner kernels by name — ``visit`` (:func:`_visit`), ``bounds``
    (:func:`_bounds_range`), ``argsort`` (:func:`_argsort`), the two DTWs the visit
    calls, ``lanes`` (:func:`_dtw_lanes`) and ``columns`` (:func:`_dtw_columns`), and
    ``lane_count`` (their batch size) — which :func:`.engine.warm_up` compiles one by one,
    in two processes."""
    return {
        "visit": _visit,
        "bounds": _bounds_range,
        "argsort": _argsort,
        "lanes": _dtw_lanes,
        "columns": _dtw_columns,
        "lane_count": _LANES,
    }
