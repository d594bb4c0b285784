"""Batch 1-NN DTW: one input against every stored example in one call into numba.

The recogniser's question is narrow: which stored example has the lowest normalised cost
``J = DTW / threshold``, and is it below the acceptance bound? This engine answers it
exactly while computing as few DTW cells as it can:

1. **Storage.** All examples live in one C-contiguous array, dimension-major (D, T): the
   frames of all templates stacked along T, with offsets and lengths, so the kernels read
   memory in order and the bounds' inner loops vectorise. Optional float32 storage halves
   the bytes read; the input stays float64 and costs are summed in float64.
2. **Lower bounds, cheapest first.** For every template:
   *LB_Kim* — the first and last cells are on every path, so
   ``DTW ≥ d(x₀, y₀) + d(x_{N−1}, y_{M−1})``, O(D);
   *LB_Keogh for the slanted band* — every template frame j is matched with at least one
   input frame i inside its band column, so ``DTW ≥ Σ_j dist(y_j, box_j)`` where
   ``box_j`` is the per-dimension min/max of the input over that column. The input's
   boxes depend only on (N, M, R), so they are computed once per query for each template
   length present; the bound is then O(M·D) per template and valid for unequal lengths.
3. **Best first.** Each slot's template of lowest bound is computed first (a cutoff for
   every slot); then only templates still under their cutoff are sorted and visited in
   order of their lower bound. A template whose
   bound, divided by its threshold, is above the best J found so far cannot win and is
   skipped. Survivors then meet the *reverse* bound: every input frame i is matched with
   a template frame inside the template's own box around ``round(i·(M−1)/(N−1))``
   (precomputed per template, radius R).
4. **Early abandoning.** The DTW runs column by column (template frames outer); after
   column j, the minimum over its cells (i, j) of the accumulated cost plus the larger of
   (the LB_Keogh terms of the columns after j) and (the reverse terms of the rows after
   i) is a lower bound of the final distance: a path through (i, j) visits both. Once
   it, divided by the threshold, is above the best J so far, the template is abandoned.
5. **Both cores.** One numba parallel region per query: each thread bounds, sorts and
   visits its share of the templates; each writes only its own best-so-far and reads the
   others', so there are no write races and a stale read only prunes less. See
   docs/engine.md for why, and for the guards (a lock, no parallel search after fork).

Pruning is exact: a template is skipped only when its bound exceeds the cutoff by more
than a 1e-9 relative margin that covers floating-point rounding, so a template that could
tie or beat the best J is always computed in full. The column-major DTW performs exactly
the same additions as the row-major reference kernel, so computed distances are
bit-for-bit equal to :func:`~gesturebot.recognition.dtw_distance`.

Two cutoff scopes (``per_slot``): one shared slot gives the lowest J overall (enough for
the paper's rule); one slot per gesture gives every gesture's exact best J.
"""

from __future__ import annotations

import math
import os
import threading
from concurrent.futures import ThreadPoolExecutor

import numba as nb
import numpy as np

from .dtw import _row_limits

__all__ = [
    "ABANDONED",
    "EXACT",
    "PRUNED_BY_KEOGH",
    "PRUNED_BY_KIM",
    "PRUNED_BY_REVERSE",
    "REMOVED",
    "SearchResult",
    "TemplateStore",
]

#: States of a template after a search (REMOVED: a slot freed by TemplateStore.remove).
EXACT, PRUNED_BY_KIM, PRUNED_BY_KEOGH, ABANDONED, PRUNED_BY_REVERSE, REMOVED = 0, 1, 2, 3, 4, 5
#: Relative margin by which a lower bound must exceed a cutoff before a template is dropped.
_SAFETY = 1e-9
#: Factor applied to reported (not exact) bounds so that rounding never lifts them above J.
_ROUND_DOWN = 1.0 - 1e-12
#: Below this many band cells in all, one thread answers faster than two.
_PARALLEL_MIN_CELLS = 200_000
_IMPORT_PID = os.getpid()  # a forked child has none of the parent's threads
_PARALLEL_LOCK = threading.Lock()


@nb.njit(cache=True, nogil=True)
def _col_limits(j: int, n: int, m: int, band: int) -> tuple[int, int]:
    """First and last input frame whose band row contains template frame ``j`` (lo > hi: none).

    Uses the very expression of :func:`_row_limits` (``abs(j - diag_i) <= band``) so that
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
def _envelope(
    x: np.ndarray,
    m: int,
    band: int,
    lower: np.ndarray,
    upper: np.ndarray,
    col_lo: np.ndarray,
    col_hi: np.ndarray,
) -> bool:
    """Per template frame j < m: the band column's input rows, and the input's min and max
    over them. Fills ``col_lo``/``col_hi`` (m,) and ``lower``/``upper`` (D, m); returns
    False when some column is empty (then no path exists).
    """
    n, d = x.shape
    for j in range(m):
        lo, hi = _col_limits(j, n, m, band)
        col_lo[j] = lo
        col_hi[j] = hi
        if lo > hi:
            return False
        for k in range(d):
            mn = x[lo, k]
            mx = mn
            for i in range(lo + 1, hi + 1):
                v = x[i, k]
                mn = v if v < mn else mn
                mx = v if v > mx else mx
            lower[k, j] = mn
            upper[k, j] = mx
    return True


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
def _template_envelopes(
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
) -> float:
    """out[i] = distance from input frame i to the template's box around frame centre[i];
    returns their sum, a lower bound of the DTW (every input frame is matched at least
    once, with a template frame inside that box)."""
    n, d = x.shape
    total = 0.0
    for i in range(n):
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
def _prepare(
    x: np.ndarray, unique_lengths: np.ndarray, band: int, radius: int
) -> tuple[np.ndarray, ...]:
    """Per template length present: band columns, input envelopes, band cells, and the
    template frame each input row's band is centred on (for :func:`_reverse_terms`)."""
    n, d = x.shape
    count = unique_lengths.shape[0]
    max_m = unique_lengths[count - 1]
    index = np.full(max_m + 1, -1, dtype=np.int64)
    lower = np.zeros((count, d, max_m))  # zeros: rows past an empty column are still read
    upper = np.zeros((count, d, max_m))
    col_lo = np.ones((count, max_m), dtype=np.int64)
    col_hi = np.zeros((count, max_m), dtype=np.int64)
    ok = np.empty(count, dtype=np.bool_)
    cells = np.zeros(count, dtype=np.int64)
    centre = np.zeros((count, n), dtype=np.int64)
    rev_ok = np.ones(count, dtype=np.bool_)
    for e in range(count):
        m = unique_lengths[e]
        index[m] = e
        ok[e] = _envelope(x, m, band, lower[e], upper[e], col_lo[e], col_hi[e])
        for i in range(n):
            lo, hi = _row_limits(i, n, m, band)
            if hi >= lo:
                cells[e] += hi - lo + 1
            diag = (i * (m - 1)) / (n - 1) if n > 1 else 0.0
            c = min(m - 1, max(0, int(math.floor(diag + 0.5))))  # noqa: RUF046
            centre[e, i] = c
            if hi >= lo and (lo < c - radius or hi > c + radius):
                rev_ok[e] = False  # should not happen; never use a bound that might not hold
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
        costs[k] = j_cost * _ROUND_DOWN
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
                costs[k] = kim[k] * _ROUND_DOWN
                states[k] = PRUNED_BY_KIM
                continue
            if keogh[k] > margin:
                costs[k] = keogh[k] * _ROUND_DOWN
                states[k] = PRUNED_BY_KEOGH
                continue
            a = offsets[k]
            m = offsets[k + 1] - a
            e = index[m]
            _keogh_terms(frames_t, a, m, lower[e], upper[e], suffix)
            _end_terms(x, frames_t, a, m, suffix)
            suffix[m] = 0.0
            for j in range(m - 1, -1, -1):  # terms -> suffix sums, for early abandoning
                suffix[j] += suffix[j + 1]
            limit = margin * thresholds[k] * (1.0 + _SAFETY)
            if rev_ok[e]:  # the reverse bound: input frames against the template's boxes
                total = _reverse_terms(x, env_lo, env_hi, a, centre[e], rows_after)
                rows_after[n] = 0.0
                for i in range(n - 1, -1, -1):
                    rows_after[i] += rows_after[i + 1]
                if total > limit and total / thresholds[k] > margin:
                    costs[k] = total / thresholds[k] * _ROUND_DOWN
                    states[k] = PRUNED_BY_REVERSE
                    continue
            else:
                rows_after[:] = 0.0
            if filled == 0 or m == batch_m:
                batch[filled] = k
                batch_suffix[filled, : m + 1] = suffix[: m + 1]
                batch_rows[filled, :] = rows_after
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
            batch_suffix[0, : m + 1] = suffix[: m + 1]
            batch_rows[0, :] = rows_after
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
    share = np.maximum(kim[first:stop], keogh[first:stop])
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
    seeds[:] = seeds[_argsort(share[seeds])] + first
    _visit(t, x, x_t, frames_t, offsets, thresholds, slots, live, seeds, kim, keogh, index,
           lower, upper, col_lo, col_hi, env_lo, env_hi, centre, rev_ok, bests, costs,
           distances, states, cells, max_m)  # fmt: skip
    # Only templates whose bound is under their slot's cutoff now can still matter, and
    # cutoffs only fall: sort those (usually a few percent), and let the rest be marked
    # as pruned in any order.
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
    hopeful = order[n_seeds:head]
    hopeful[:] = hopeful[_argsort(share[hopeful])]
    rest = order[n_seeds:]
    rest += first
    _visit(t, x, x_t, frames_t, offsets, thresholds, slots, live, rest, kim, keogh, index,
           lower, upper, col_lo, col_hi, env_lo, env_hi, centre, rev_ok, bests, costs,
           distances, states, cells, max_m)  # fmt: skip


@nb.njit(cache=True, nogil=True)
def _outputs(K: int, workers: int, n_slots: int) -> tuple[np.ndarray, ...]:
    """Per-search arrays: bounds, cutoffs (a row per worker), costs, distances, states."""
    bests = np.full((workers, n_slots), np.inf)
    states = np.empty(K, dtype=np.int8)
    cells = np.zeros(workers, dtype=np.int64)
    return np.empty(K), np.empty(K), bests, np.empty(K), np.full(K, np.nan), states, cells


@nb.njit(cache=True, nogil=True)
def _search_one(x, x_t, frames_t, offsets, thresholds, slots, live, env_lo, env_hi,
                unique_lengths, band, radius, n_slots, max_m):  # fmt: skip
    """A whole search on one thread, in one call (no Python between the stages)."""
    index, lower, upper, col_lo, col_hi, ok, per_length, centre, rev_ok = _prepare(
        x, unique_lengths, band, radius
    )
    K = offsets.shape[0] - 1
    kim, keogh, bests, costs, distances, states, cells = _outputs(K, 1, n_slots)
    _search_range(0, K, 0, x, x_t, frames_t, offsets, thresholds, slots, live, kim, keogh,
                  index, lower, upper, ok, col_lo, col_hi, env_lo, env_hi, centre, rev_ok,
                  bests, costs, distances, states, cells, max_m)  # fmt: skip
    return costs, distances, states, cells.sum(), kim, keogh, per_length


@nb.njit(cache=True, nogil=True, parallel=True)
def _search_many(x, x_t, frames_t, offsets, thresholds, slots, live, env_lo, env_hi,
                 unique_lengths, band, radius, n_slots, max_m, workers):  # fmt: skip
    """A whole search on ``workers`` threads, in one call: one parallel region in which
    each thread bounds, sorts and visits its share."""
    index, lower, upper, col_lo, col_hi, ok, per_length, centre, rev_ok = _prepare(
        x, unique_lengths, band, radius
    )
    K = offsets.shape[0] - 1
    kim, keogh, bests, costs, distances, states, cells = _outputs(K, workers, n_slots)
    size = (K + workers - 1) // workers
    for w in nb.prange(workers):
        _search_range(w * size, min(K, (w + 1) * size), w, x, x_t, frames_t, offsets,
                      thresholds, slots, live, kim, keogh, index, lower, upper, ok, col_lo,
                      col_hi, env_lo, env_hi, centre, rev_ok, bests, costs, distances, states,
                      cells, max_m)  # fmt: skip
    return costs, distances, states, cells.sum(), kim, keogh, per_length


@nb.njit(cache=True, nogil=True)
def _distances_range(
    first, stop, x_t, frames_t, offsets, live, index, col_lo, col_hi, out, max_m
):  # fmt: skip
    """Plain batch: the full DTW distance of templates first..stop-1, no pruning."""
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


_POOL: ThreadPoolExecutor | None = None


def _workers() -> int:
    """How many threads a search may use: the cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def _pool() -> ThreadPoolExecutor:
    global _POOL
    if _POOL is None:
        _POOL = ThreadPoolExecutor(max_workers=_workers(), thread_name_prefix="gesturebot-dtw")
    return _POOL


def _run_split(fn, count: int, workers: int, *args) -> None:
    """fn(first, stop, *args) over ``workers`` contiguous ranges of 0..count, in threads.

    For the unpruned batch (:meth:`TemplateStore.distances`, a benchmark reference): the
    kernel releases the GIL, so plain Python threads run it on all cores without another
    numba parallel function to compile.
    """
    if workers <= 1:
        fn(0, count, *args)
        return
    size = (count + workers - 1) // workers
    futures = [_pool().submit(fn, w * size, min(count, (w + 1) * size), *args)
               for w in range(1, workers) if w * size < count]  # fmt: skip
    fn(0, min(count, size), *args)
    for f in futures:
        f.result()


def warm_up(storages: tuple[str, ...] = ("float64",), progress=None) -> None:
    """Compile (or load from numba's cache) every kernel a search can use.

    The first search in a fresh install otherwise pays a few seconds of compilation; after
    this, each later process only loads the cached machine code. ``progress`` is called with
    a short description before each step.
    """
    from .dtw import _dtw_kernel

    rng = np.random.default_rng(0)
    x = np.cumsum(rng.normal(0.0, 0.05, size=(12, 3)), axis=0)
    seqs = [np.cumsum(rng.normal(0.0, 0.05, size=(10 + k, 3)), axis=0) for k in range(4)]
    if progress:
        progress("reference kernel")
    _dtw_kernel(x, seqs[0], 3)
    for storage in storages:
        store = TemplateStore(seqs, np.ones(4), np.array([0, 0, 1, 1]), storage, band=3)
        for parallel in (False, True):
            if progress:
                progress(f"{storage} search, {'both cores' if parallel else 'one thread'}")
            store.search(x, 3, per_slot=False, parallel=parallel)
            store.search(x, 3, per_slot=True, parallel=parallel)
        store.distances(x, 3)


class SearchResult:
    """Outcome of :meth:`TemplateStore.search`.

    ``costs[k]`` is template k's exact J where ``states[k] == EXACT`` (and
    ``distances[k]`` its DTW distance, bit-for-bit that of the reference kernel);
    otherwise it is a lower bound of it that is above its slot's best J (``inf`` for a
    removed template). ``bounds[k]`` is the larger of the two stage-1 bounds of template
    k (computed for every template, so deterministic). ``cells`` counts the DTW cells
    computed; ``full_cells`` those a full evaluation of every template would compute.
    """

    __slots__ = ("bounds", "cells", "costs", "distances", "full_cells", "ranks", "slots",
                 "states")  # fmt: skip

    def __init__(self, costs, distances, states, cells, full_cells, bounds, slots, ranks):
        self.costs = costs
        self.distances = distances
        self.states = states
        self.cells = int(cells)
        self.full_cells = int(full_cells)
        self.bounds = bounds
        self.slots = slots
        self.ranks = ranks

    @property
    def evaluated(self) -> int:
        """How many templates had their DTW computed to the end."""
        return int((self.states == EXACT).sum())

    def best(self, scope: np.ndarray, slot: int) -> tuple[int, float]:
        """Template index and exact J of the lowest J among templates with
        ``scope == slot``; ties go to the lowest (slot, rank), i.e. the gesture taught
        first, then its oldest example — the plain path's order."""
        members = np.flatnonzero(scope == slot)
        exact = members[self.states[members] == EXACT]
        if exact.size == 0:  # cannot happen: the best of a slot is never pruned
            raise RuntimeError("search left a slot without an exact cost")
        costs = self.costs[exact]
        ties = exact[costs == costs.min()]
        if ties.size > 1:
            ties = ties[np.lexsort((self.ranks[ties], self.slots[ties]))]
        k = int(ties[0])
        return k, float(self.costs[k])


class TemplateStore:
    """The examples of a recogniser in one contiguous array, searched in one call.

    Parameters
    ----------
    sequences : list of (M_k, D) float arrays
        The templates.
    thresholds : (K,) float
        Each template's threshold (eq. 3).
    slots : (K,) int
        The cutoff slot (the gesture's index, 0-based) of each template.
    dtype : "float64" or "float32"
        Storage of the frames; distances are summed in float64 either way.
    band : int
        The R the store is built for (-1: no band); searches must use the same.
    ranks : (K,) int, optional
        Tie-break order within a slot (the example ids; default: the template index).

    Templates can be added (:meth:`add`) and removed (:meth:`remove`) in O(M·D): arrays
    grow by doubling and a removed template only leaves a dead slot, so online learning
    does not rebuild the store. :attr:`dead` tells when a rebuild would be worth it.
    """

    def __init__(self, sequences, thresholds, slots, dtype: str = "float64", band: int = 10,
                 ranks=None) -> None:  # fmt: skip
        if dtype not in ("float64", "float32"):
            raise ValueError(f"storage must be 'float64' or 'float32', got {dtype!r}")
        if not sequences:
            raise ValueError("a template store needs at least one template")
        K = len(sequences)
        self.dims = int(sequences[0].shape[1])
        self.dtype = dtype
        self.band = band
        # the templates' own boxes (reverse bound) span R frames; with no band, everything
        self.radius = int(band) if band >= 0 else 1 << 40
        lengths = np.array([len(seq) for seq in sequences], dtype=np.int64)
        total = int(lengths.sum())
        self._allocate(K + K // 2 + 8, total + total // 2 + 256)
        self.count = K
        self.used = total
        self._offsets[1 : K + 1] = np.cumsum(lengths)
        # dimension-major (D, T): the bounds' inner loops then run over contiguous frames
        self._frames_t[:, :total] = np.concatenate(sequences, axis=0).T
        self._thresholds[:K] = thresholds
        self._slots[:K] = slots
        self._ranks[:K] = np.arange(K) if ranks is None else ranks
        self._lengths[:K] = lengths
        self._live[:K] = True
        self.dead = 0
        _template_envelopes(self._frames_t, self._offsets[: K + 1], self.radius,
                            self._env_lo_t, self._env_hi_t)  # fmt: skip
        self._refresh()

    def _allocate(self, cap_k: int, cap_t: int) -> None:
        d, dt = self.dims, self.dtype
        self._frames_t = np.zeros((d, cap_t), dtype=dt)
        self._env_lo_t = np.zeros((d, cap_t), dtype=dt)
        self._env_hi_t = np.zeros((d, cap_t), dtype=dt)
        self._offsets = np.zeros(cap_k + 1, dtype=np.int64)
        self._thresholds = np.ones(cap_k)
        self._slots = np.full(cap_k, -1, dtype=np.int64)
        self._ranks = np.zeros(cap_k, dtype=np.int64)
        self._lengths = np.zeros(cap_k, dtype=np.int64)
        self._live = np.zeros(cap_k, dtype=np.bool_)

    def _grow(self, k_needed: int, t_needed: int) -> None:
        old = (self._frames_t, self._env_lo_t, self._env_hi_t, self._offsets, self._thresholds,
               self._slots, self._ranks, self._lengths, self._live)  # fmt: skip
        cap_k = max(self._offsets.shape[0] - 1, k_needed) * 2
        cap_t = max(self._frames_t.shape[1], t_needed) * 2
        self._allocate(cap_k, cap_t)
        K, T = self.count, self.used
        for new, prev in zip((self._frames_t, self._env_lo_t, self._env_hi_t), old[:3],
                             strict=True):  # fmt: skip
            new[:, :T] = prev[:, :T]
        for new, prev in zip((self._thresholds, self._slots, self._ranks, self._lengths,
                              self._live), old[4:], strict=True):  # fmt: skip
            new[:K] = prev[:K]
        self._offsets[: K + 1] = old[3][: K + 1]

    def _refresh(self) -> None:
        K = self.count
        self.offsets = self._offsets[: K + 1]
        self.thresholds = self._thresholds[:K]
        self.slots = self._slots[:K]
        self.ranks = self._ranks[:K]
        self.live = self._live[:K]
        self.lengths = self._lengths[:K]
        # the whole (C-contiguous) arrays, not [:, :used] views: a view of columns is not
        # contiguous, and numba's kernels for such arrays are slower (measured: 15-25 %)
        self.frames_t = self._frames_t
        self.env_lo_t = self._env_lo_t
        self.env_hi_t = self._env_hi_t
        live_lengths = self.lengths[self.live]
        if live_lengths.size == 0:
            raise ValueError("a template store needs at least one live template")
        self.unique_lengths, self._length_counts = np.unique(live_lengths, return_counts=True)
        self._max_length = int(self.lengths.max())
        self.n_slots = int(self.slots[self.live].max()) + 1
        #: 0 for every live template, -1 for removed ones: the scope of an overall search
        self.scope_all = np.where(self.live, 0, -1).astype(np.int64)

    def add(self, sequence: np.ndarray, threshold: float, slot: int, rank: int) -> int:
        """Append one template (M, D); returns its index."""
        m = int(sequence.shape[0])
        if sequence.shape[1] != self.dims:
            raise ValueError(f"template has {sequence.shape[1]} dimensions, the store {self.dims}")
        if self.count + 1 > self._offsets.shape[0] - 1 or self.used + m > self._frames_t.shape[1]:
            self._grow(self.count + 1, self.used + m)
        k, a = self.count, self.used
        self._frames_t[:, a : a + m] = sequence.T
        self._offsets[k + 1] = a + m
        self._thresholds[k] = threshold
        self._slots[k] = slot
        self._ranks[k] = rank
        self._lengths[k] = m
        self._live[k] = True
        _template_envelopes(self._frames_t, self._offsets[k : k + 2], self.radius,
                            self._env_lo_t, self._env_hi_t)  # fmt: skip
        self.count += 1
        self.used += m
        self._refresh()
        return k

    def remove(self, k: int) -> None:
        """Take template k out of every later search (its slot stays, dead)."""
        if not 0 <= k < self.count or not self._live[k]:
            raise KeyError(f"no live template {k}")
        self._live[k] = False
        self._slots[k] = -1
        self.dead += 1
        self._refresh()

    def search(
        self, x: np.ndarray, band: int, per_slot: bool, parallel: bool | None = None
    ) -> SearchResult:
        """Exact lowest J of input ``x`` (N, D) float64, per slot or overall.

        ``band`` is R (−1: none). ``parallel=None`` uses both cores when the library is big
        enough to gain from them.
        """
        if band != self.band:
            raise ValueError(f"this store was built for band {self.band}, not {band}")
        slots = self.slots if per_slot else self.scope_all
        n_slots = self.n_slots if per_slot else 1
        if parallel is None:
            approx_cells = x.shape[0] * (2 * band + 1 if band >= 0 else 60) * self.count
            parallel = approx_cells >= _PARALLEL_MIN_CELLS
        # One parallel search at a time, and none in a forked child: numba's threading
        # layers differ in what they allow (workqueue aborts on concurrent launches, GNU
        # OpenMP hangs after fork). Anyone else runs the serial kernel (it drops the GIL).
        threads = nb.get_num_threads() if parallel and os.getpid() == _IMPORT_PID else 1
        if threads > 1 and _PARALLEL_LOCK.acquire(blocking=False):
            try:
                return self._search(x, band, slots, n_slots, threads)
            finally:
                _PARALLEL_LOCK.release()
        return self._search(x, band, slots, n_slots, 1)

    def _search(self, x, band, slots, n_slots, workers) -> SearchResult:
        args = (x, np.ascontiguousarray(x.T), self.frames_t, self.offsets, self.thresholds,
                slots, self.live, self.env_lo_t, self.env_hi_t, self.unique_lengths, band,
                self.radius, n_slots, self._max_length)  # fmt: skip
        out = _search_one(*args) if workers == 1 else _search_many(*args, workers)
        costs, distances, states, cells, kim, keogh, per_length = out
        bounds = np.maximum(kim, keogh) * _ROUND_DOWN
        full = int((per_length * self._length_counts).sum())
        return SearchResult(costs, distances, states, cells, full, bounds, self.slots,
                            self.ranks)  # fmt: skip

    def distances(self, x: np.ndarray, band: int) -> np.ndarray:
        """Every template's full DTW distance to ``x`` (no pruning), on all cores: (K,);
        ``inf`` for removed templates."""
        index, _, _, col_lo, col_hi, _, _, _, _ = _prepare(x, self.unique_lengths, band, 0)
        out = np.empty(self.count)
        workers = _workers() if os.getpid() == _IMPORT_PID else 1
        x_t = np.ascontiguousarray(x.T)
        _run_split(_distances_range, self.count, workers, x_t, self.frames_t, self.offsets,
                   self.live, index, col_lo, col_hi, out, int(self.lengths.max()))  # fmt: skip
        return out
