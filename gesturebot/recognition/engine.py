"""Batch 1-NN DTW: one input against every stored example in one call into numba.

The recogniser's question is narrow: which stored example has the lowest normalised cost
``J = DTW / threshold``, and is it below the acceptance bound? This engine answers it
exactly while computing as few DTW cells as it can:

1. **Storage.** All examples live in one C-contiguous array (frames stacked, with offsets
   and lengths), so the kernels read memory in order. Optional float32 storage halves the
   bytes read; the input stays float64 and costs are summed in float64.
2. **Lower bounds, cheapest first.** For every template, in parallel:
   *LB_Kim* — the first and last cells are on every path, so
   ``DTW ≥ d(x₀, y₀) + d(x_{N−1}, y_{M−1})``, O(D);
   *LB_Keogh for the slanted band* — every template frame j is matched with at least one
   input frame i inside its band column, so ``DTW ≥ Σ_j dist(y_j, box_j)`` where
   ``box_j`` is the per-dimension min/max of the input over that column. The input's
   boxes depend only on (N, M, R), so they are computed once per query for each template
   length present; the bound is then O(M·D) per template and valid for unequal lengths.
3. **Best first.** Templates are visited in order of their lower bound. A template whose
   bound, divided by its threshold, is above the best J found so far cannot win and is
   skipped.
4. **Early abandoning.** The DTW runs column by column (template frames outer); after
   each column, the column's minimum accumulated cost plus the LB_Keogh terms of the
   columns still to come is a lower bound of the final distance. Once it, divided by the
   threshold, is above the best J so far, the template is abandoned.
5. **Both cores.** The sorted templates are dealt round-robin to the threads; each thread
   writes only its own best-so-far and reads the others', so there are no write races and
   a stale read only prunes less.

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

import numba as nb
import numpy as np

from .dtw import _dtw_kernel, _local_cost, _row_limits

__all__ = ["ABANDONED", "EXACT", "PRUNED_BY_KEOGH", "PRUNED_BY_KIM", "TemplateStore"]

#: States of a template after a search.
EXACT, PRUNED_BY_KIM, PRUNED_BY_KEOGH, ABANDONED = 0, 1, 2, 3
#: Relative margin by which a lower bound must exceed a cutoff before a template is dropped.
_SAFETY = 1e-9
#: Stage 1 bounds every template with every _STRIDE-th frame of LB_Keogh (see _bounds_of).
_STRIDE = 4
#: Below this many band cells in all, one thread answers faster than two.
_PARALLEL_MIN_CELLS = 200_000
# One parallel search at a time: numba's threading layers differ in what they allow
# (workqueue aborts on concurrent launches, GNU OpenMP hangs in a forked child), so a
# second caller, or a forked child, runs the serial kernel instead (it releases the GIL).
_PARALLEL_LOCK = threading.Lock()
_IMPORT_PID = os.getpid()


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
    over them. Fills ``col_lo``/``col_hi`` (m,) and ``lower``/``upper`` (m, D); returns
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
                if v < mn:
                    mn = v
                if v > mx:
                    mx = v
            lower[j, k] = mn
            upper[j, k] = mx
    return True


@nb.njit(cache=True, nogil=True)
def _box_distance(y: np.ndarray, j: int, lower: np.ndarray, upper: np.ndarray, e: int) -> float:
    """Euclidean distance from template frame y[j] to the box of envelope e at frame j."""
    acc = 0.0
    for k in range(y.shape[1]):
        v = y[j, k]
        # branch-free: random data would mispredict an if/elif on every element
        diff = max(lower[e, j, k] - v, 0.0) + max(v - upper[e, j, k], 0.0)
        acc += diff * diff
    return math.sqrt(acc)


@nb.njit(cache=True, nogil=True)
def _dtw_columns(
    x: np.ndarray,
    y: np.ndarray,
    col_lo: np.ndarray,
    col_hi: np.ndarray,
    limit: float,
    suffix: np.ndarray,
    prev: np.ndarray,
    curr: np.ndarray,
) -> tuple[float, bool, int]:
    """Column-major banded DTW of x (N, D) and y (M, D) with early abandoning.

    ``col_lo``/``col_hi`` are the band's input rows per template frame (from
    :func:`_envelope`); ``suffix[j]`` is a lower bound of the cost of columns j..M−1
    (``suffix[M] = 0``);
    ``prev``/``curr`` are scratch of length ≥ N. Returns (distance, True, cells) when done,
    or (a lower bound of the distance, False, cells) as soon as that bound exceeds
    ``limit`` (a distance). The additions are those of the row-major kernel, so a
    finished distance is bit-for-bit :func:`~gesturebot.recognition.dtw_distance`.
    """
    n = x.shape[0]
    m = y.shape[0]
    d = x.shape[1]
    inf = np.inf
    prev_lo, prev_hi = 0, -1
    cells = 0
    for j in range(m):
        lo = col_lo[j]
        hi = col_hi[j]
        if lo > hi:
            return inf, True, cells
        colmin = inf
        left = inf  # accumulated cost of (i-1, j)
        for i in range(lo, hi + 1):
            # Selects, not branches: which predecessor is cheapest is data-dependent and
            # would be mispredicted about half the time (2.4x slower, measured).
            a = prev[i] if (i >= prev_lo and i <= prev_hi) else inf  # from (i, j-1)
            b = prev[i - 1] if (i - 1 >= prev_lo and i - 1 <= prev_hi) else inf  # (i-1, j-1)
            best = a if a < b else b
            best = best if best < left else left
            if i == 0 and j == 0:
                best = 0.0
            acc = 0.0
            for k in range(d):
                diff = x[i, k] - y[j, k]
                acc += diff * diff
            v = best + math.sqrt(acc)
            curr[i] = v
            left = v
            colmin = colmin if colmin < v else v
        cells += hi - lo + 1
        bound = colmin + suffix[j + 1]
        if bound > limit:
            return bound, False, cells
        prev, curr = curr, prev
        prev_lo, prev_hi = lo, hi
    if prev_hi != n - 1:
        return inf, True, cells
    return prev[n - 1], True, cells


@nb.njit(cache=True, nogil=True)
def _prepare(x: np.ndarray, unique_lengths: np.ndarray, band: int) -> tuple[np.ndarray, ...]:
    """Per template length present: band columns, input envelopes, and band cells."""
    n, d = x.shape
    count = unique_lengths.shape[0]
    max_m = unique_lengths[count - 1] if count else 1
    index = np.full(max_m + 1, -1, dtype=np.int64)
    lower = np.empty((count, max_m, d))
    upper = np.empty((count, max_m, d))
    col_lo = np.ones((count, max_m), dtype=np.int64)
    col_hi = np.zeros((count, max_m), dtype=np.int64)
    ok = np.empty(count, dtype=np.bool_)
    cells = np.zeros(count, dtype=np.int64)
    for e in range(count):
        m = unique_lengths[e]
        index[m] = e
        ok[e] = _envelope(x, m, band, lower[e], upper[e], col_lo[e], col_hi[e])
        for i in range(n):
            lo, hi = _row_limits(i, n, m, band)
            if hi >= lo:
                cells[e] += hi - lo + 1
    return index, lower, upper, col_lo, col_hi, ok, cells


@nb.njit(cache=True, nogil=True)
def _bounds_of(
    k: int,
    x: np.ndarray,
    frames: np.ndarray,
    offsets: np.ndarray,
    thresholds: np.ndarray,
    index: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    ok: np.ndarray,
    kim: np.ndarray,
    keogh: np.ndarray,
) -> None:
    """LB_Kim and LB_Keogh of template k, divided by its threshold, into kim[k], keogh[k]."""
    a, b = offsets[k], offsets[k + 1]
    m = b - a
    n = x.shape[0]
    e = index[m]
    if not ok[e]:  # the band leaves no path: the distance is inf, and so are its bounds
        kim[k] = np.inf
        keogh[k] = np.inf
        return
    y = frames[a:b]
    lb = _local_cost(x, 0, y, 0)
    if n > 1 or m > 1:
        lb += _local_cost(x, n - 1, y, m - 1)
    lo2 = lower[e]
    hi2 = upper[e]
    d = frames.shape[1]
    box = 0.0
    # Every _STRIDE-th frame only: a sum over a subset of the terms is still a lower bound,
    # at a fraction of the cost; the full bound is computed later, for the survivors only.
    for j in range(0, m, _STRIDE):  # inlined _box_distance: the engine's hottest loop
        acc = 0.0
        for c in range(d):
            v = frames[a + j, c]
            diff = max(lo2[j, c] - v, 0.0) + max(v - hi2[j, c], 0.0)
            acc += diff * diff
        box += math.sqrt(acc)
    kim[k] = lb / thresholds[k]
    keogh[k] = box / thresholds[k]


@nb.njit(cache=True, nogil=True)
def _visit(
    t: int,
    workers: int,
    start: int,
    stop: int,
    x: np.ndarray,
    frames: np.ndarray,
    offsets: np.ndarray,
    thresholds: np.ndarray,
    slots: np.ndarray,
    band: int,
    order: np.ndarray,
    kim: np.ndarray,
    keogh: np.ndarray,
    index: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    col_lo: np.ndarray,
    col_hi: np.ndarray,
    bests: np.ndarray,
    costs: np.ndarray,
    states: np.ndarray,
    cells: np.ndarray,
    max_m: int,
) -> None:
    """Worker t of ``workers`` visits order[start + t], order[start + t + workers], … < stop.

    It writes only row t of ``bests`` (per slot: the lowest exact J it has found) and reads
    every row, so workers share cutoffs without write races.
    """
    n = x.shape[0]
    d = x.shape[1]
    prev = np.empty(n)
    curr = np.empty(n)
    suffix = np.empty(max_m + 1)
    done = 0
    for idx in range(start + t, stop, workers):
        k = order[idx]
        s = slots[k]
        cutoff = bests[0, s]
        for w in range(1, bests.shape[0]):
            if bests[w, s] < cutoff:
                cutoff = bests[w, s]
        margin = cutoff * (1.0 + _SAFETY)
        if kim[k] > margin:
            costs[k] = kim[k]
            states[k] = PRUNED_BY_KIM
            continue
        if keogh[k] > margin:
            costs[k] = keogh[k]
            states[k] = PRUNED_BY_KEOGH
            continue
        a, b = offsets[k], offsets[k + 1]
        y = frames[a:b]
        m = b - a
        e = index[m]
        limit = margin * thresholds[k] * (1.0 + _SAFETY)
        # the full LB_Keogh, term by term, abandoned as soon as it passes the limit
        lo2 = lower[e]
        hi2 = upper[e]
        running = 0.0
        for j in range(m):
            acc = 0.0
            for c in range(d):
                v = frames[a + j, c]
                diff = max(lo2[j, c] - v, 0.0) + max(v - hi2[j, c], 0.0)
                acc += diff * diff
            term = math.sqrt(acc)
            suffix[j] = term
            running += term
            if running > limit:
                break
        if running > limit:
            costs[k] = running / thresholds[k]
            states[k] = PRUNED_BY_KEOGH
            continue
        suffix[m] = 0.0
        for j in range(m - 1, -1, -1):  # terms -> suffix sums, for early abandoning
            suffix[j] += suffix[j + 1]
        dist, exact, used = _dtw_columns(x, y, col_lo[e], col_hi[e], limit, suffix, prev, curr)
        done += used
        j_cost = dist / thresholds[k]
        costs[k] = j_cost
        if exact:
            states[k] = EXACT
            if j_cost < bests[t, s]:
                bests[t, s] = j_cost
        else:
            states[k] = ABANDONED
    cells[t] += done


@nb.njit(cache=True, nogil=True, parallel=True)
def _bounds_parallel(x, frames, offsets, thresholds, unique_lengths, band):
    """Stage 1 on both cores: envelopes, then both lower bounds of every template."""
    K = offsets.shape[0] - 1
    index, lower, upper, col_lo, col_hi, ok, per_length = _prepare(x, unique_lengths, band)
    kim = np.empty(K)
    keogh = np.empty(K)
    for k in nb.prange(K):
        _bounds_of(k, x, frames, offsets, thresholds, index, lower, upper, ok, kim, keogh)
    return index, lower, upper, col_lo, col_hi, per_length, kim, keogh


@nb.njit(cache=True, nogil=True)
def _bounds_serial(x, frames, offsets, thresholds, unique_lengths, band):
    """Stage 1 on one thread."""
    K = offsets.shape[0] - 1
    index, lower, upper, col_lo, col_hi, ok, per_length = _prepare(x, unique_lengths, band)
    kim = np.empty(K)
    keogh = np.empty(K)
    for k in range(K):
        _bounds_of(k, x, frames, offsets, thresholds, index, lower, upper, ok, kim, keogh)
    return index, lower, upper, col_lo, col_hi, per_length, kim, keogh


@nb.njit(cache=True, nogil=True, parallel=True)
def _visit_parallel(x, frames, offsets, thresholds, slots, band, order, kim, keogh, index,
                    lower, upper, col_lo, col_hi, bests, costs, states, cells, max_m,
                    seed):  # fmt: skip
    """Stage 2 on both cores: a short serial seed sets the cutoffs, then round-robin."""
    K = order.shape[0]
    workers = bests.shape[0]
    head = min(seed, K)
    _visit(0, 1, 0, head, x, frames, offsets, thresholds, slots, band, order, kim, keogh,
           index, lower, upper, col_lo, col_hi, bests, costs, states, cells, max_m)  # fmt: skip
    for t in nb.prange(workers):
        _visit(t, workers, head, K, x, frames, offsets, thresholds, slots, band, order, kim,
               keogh, index, lower, upper, col_lo, col_hi, bests, costs, states, cells,
               max_m)  # fmt: skip


@nb.njit(cache=True, nogil=True)
def _visit_serial(x, frames, offsets, thresholds, slots, band, order, kim, keogh, index,
                  lower, upper, col_lo, col_hi, bests, costs, states, cells, max_m):  # fmt: skip
    """Stage 2 on one thread."""
    _visit(0, 1, 0, order.shape[0], x, frames, offsets, thresholds, slots, band, order, kim,
           keogh, index, lower, upper, col_lo, col_hi, bests, costs, states, cells,
           max_m)  # fmt: skip


@nb.njit(cache=True, nogil=True, parallel=True)
def _all_distances(x, frames, offsets, band):
    """Plain batch: every template's full DTW distance, in parallel, no pruning."""
    K = offsets.shape[0] - 1
    out = np.empty(K)
    for k in nb.prange(K):
        out[k] = _dtw_kernel(x, frames[offsets[k] : offsets[k + 1]], band)
    return out


class SearchResult:
    """Outcome of :meth:`TemplateStore.search`.

    ``costs[k]`` is template k's exact J where ``states[k] == EXACT``; otherwise it is a
    lower bound of it that is above its slot's best J. ``bounds[k]`` is the larger of the
    two lower bounds of template k (computed for every template, so deterministic).
    ``cells`` counts the DTW cells computed; ``full_cells`` those a full evaluation of
    every template would compute.
    """

    __slots__ = ("bounds", "cells", "costs", "full_cells", "states")

    def __init__(self, costs, states, cells, full_cells, bounds):
        self.costs = costs
        self.states = states
        self.cells = int(cells)
        self.full_cells = int(full_cells)
        self.bounds = bounds

    @property
    def evaluated(self) -> int:
        """How many templates had their DTW computed to the end."""
        return int((self.states == EXACT).sum())

    def best(self, slots: np.ndarray, slot: int) -> tuple[int, float]:
        """Template index and exact J of the lowest J in ``slot`` (first template on ties)."""
        members = np.flatnonzero(slots == slot)
        exact = members[self.states[members] == EXACT]
        if exact.size == 0:  # cannot happen: the best of a slot is never pruned
            raise RuntimeError("search left a slot without an exact cost")
        k = exact[np.argmin(self.costs[exact])]
        return int(k), float(self.costs[k])


class TemplateStore:
    """The examples of a recogniser as one contiguous array, searched in one call.

    Parameters
    ----------
    sequences : list of (M_k, D) float arrays
        The templates, in the order that breaks ties (teaching order, then age).
    thresholds : (K,) float
        Each template's threshold (eq. 3).
    slots : (K,) int
        The cutoff slot (the gesture's index, 0-based) of each template.
    dtype : "float64" or "float32"
        Storage of the frames; distances are summed in float64 either way.
    """

    def __init__(self, sequences, thresholds, slots, dtype: str = "float64") -> None:
        if dtype not in ("float64", "float32"):
            raise ValueError(f"storage must be 'float64' or 'float32', got {dtype!r}")
        if not sequences:
            raise ValueError("a template store needs at least one template")
        self.count = len(sequences)
        self.lengths = np.array([len(s) for s in sequences], dtype=np.int64)
        self.offsets = np.zeros(self.count + 1, dtype=np.int64)
        np.cumsum(self.lengths, out=self.offsets[1:])
        self.frames = np.empty((int(self.offsets[-1]), sequences[0].shape[1]), dtype=dtype)
        for k, seq in enumerate(sequences):
            self.frames[self.offsets[k] : self.offsets[k + 1]] = seq
        self.thresholds = np.ascontiguousarray(thresholds, dtype=np.float64)
        self.slots = np.ascontiguousarray(slots, dtype=np.int64)
        self.n_slots = int(self.slots.max()) + 1
        self.unique_lengths, counts = np.unique(self.lengths, return_counts=True)
        self._length_counts = counts
        self._zeros = np.zeros(self.count, dtype=np.int64)

    def search(
        self, x: np.ndarray, band: int, per_slot: bool, parallel: bool | None = None
    ) -> SearchResult:
        """Exact lowest J of input ``x`` (N, D) float64, per slot or overall.

        ``band`` is R (−1: none). ``parallel=None`` uses both cores when the library is big
        enough to gain from them.
        """
        slots = self.slots if per_slot else self._zeros
        n_slots = self.n_slots if per_slot else 1
        if parallel is None:
            approx_cells = x.shape[0] * (2 * band + 1 if band >= 0 else 60) * self.count
            parallel = approx_cells >= _PARALLEL_MIN_CELLS
        use_threads = (
            parallel and os.getpid() == _IMPORT_PID and _PARALLEL_LOCK.acquire(blocking=False)
        )
        try:
            return self._search(x, band, slots, n_slots, use_threads)
        finally:
            if use_threads:
                _PARALLEL_LOCK.release()

    def _search(self, x, band, slots, n_slots, use_threads) -> SearchResult:
        args = (x, self.frames, self.offsets, self.thresholds, self.unique_lengths, band)
        stage1 = _bounds_parallel(*args) if use_threads else _bounds_serial(*args)
        index, lower, upper, col_lo, col_hi, per_length, kim, keogh = stage1
        bounds = np.maximum(kim, keogh)
        # the order only steers how fast cutoffs fall, never what is found; numpy sorts it
        # so that numba need not compile a sort (seconds of first-use compilation)
        order = np.argsort(bounds, kind="stable")
        workers = nb.get_num_threads() if use_threads else 1
        bests = np.full((workers, n_slots), np.inf)
        costs = np.empty(self.count)
        states = np.empty(self.count, dtype=np.int8)
        cells = np.zeros(workers, dtype=np.int64)
        rest = (x, self.frames, self.offsets, self.thresholds, slots, band, order, kim, keogh,
                index, lower, upper, col_lo, col_hi, bests, costs, states, cells,
                int(self.unique_lengths[-1]))  # fmt: skip
        if use_threads:
            _visit_parallel(*rest, 2 * workers)
        else:
            _visit_serial(*rest)
        full = int((per_length * self._length_counts).sum())
        return SearchResult(costs, states, cells.sum(), full, bounds)

    def distances(self, x: np.ndarray, band: int) -> np.ndarray:
        """Every template's full DTW distance to ``x`` (no pruning), in parallel: (K,)."""
        with _PARALLEL_LOCK:
            return _all_distances(x, self.frames, self.offsets, band)
