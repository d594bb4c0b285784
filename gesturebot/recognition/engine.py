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
5. **Both cores.** One kernel call per worker and query (the calling thread and a pool
   thread; the kernel releases the GIL): each bounds, sorts and visits its share of the
   templates; each writes only its own best-so-far and reads the others', so there are
   no write races and a stale read only prunes less. See docs/engine.md for why, and for
   the guards (a lock, no parallel search after fork).

Pruning is exact: a template is skipped only when its bound exceeds the cutoff by more
than a 1e-9 relative margin that covers floating-point rounding, so a template that could
tie or beat the best J is always computed in full. The column-major DTW performs exactly
the same additions as the row-major reference kernel, so computed distances are
bit-for-bit equal to :func:`~gesturebot.recognition.dtw_distance`.

Two cutoff scopes (``per_slot``): one shared slot gives the lowest J overall (enough for
the paper's rule); one slot per gesture gives every gesture's exact best J.

This module is the Python side (:class:`TemplateStore`, :class:`SearchResult`, the thread
pool, :func:`pair_distances` for the calibration's batches, :func:`warm_up`); the numba
kernels are in :mod:`.kernels`.
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor

import numba as nb
import numpy as np

from .dtw import dtw_kernel, dtw_pairs
from .kernels import (
    ABANDONED,
    EXACT,
    PRUNED_BY_KEOGH,
    PRUNED_BY_KIM,
    PRUNED_BY_REVERSE,
    REMOVED,
    ROUND_DOWN,
    boxes,
    distances_range,
    geometry,
    group_best,
    inner_kernels,
    outputs,
    prepare,
    search_range,
    template_envelopes,
)

__all__ = [
    "ABANDONED",
    "EXACT",
    "PRUNED_BY_KEOGH",
    "PRUNED_BY_KIM",
    "PRUNED_BY_REVERSE",
    "REMOVED",
    "SearchResult",
    "TemplateStore",
    "available_workers",
    "pair_distances",
    "warm_up",
]

#: Below this many band cells in all, one thread answers faster than two.
_PARALLEL_MIN_CELLS = 200_000
#: How many input lengths a store keeps the band geometry of (TemplateStore._geometry).
_GEOMETRIES = 16
_IMPORT_PID = os.getpid()  # a forked child has none of the parent's threads
_PARALLEL_LOCK = threading.Lock()

_POOL: ThreadPoolExecutor | None = None


def available_workers() -> int:
    """How many threads a search may use: the number of CPU cores this process may run
    on (its affinity mask on Linux, else all the machine's cores); at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def _pool() -> ThreadPoolExecutor:
    global _POOL
    if _POOL is None:
        _POOL = ThreadPoolExecutor(
            max_workers=available_workers(), thread_name_prefix="gesturebot-dtw"
        )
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


def pair_distances(
    inputs: list[np.ndarray],
    templates: list[np.ndarray],
    rows: np.ndarray,
    cols: np.ndarray,
    band: int,
) -> np.ndarray:
    """DTW distances of the pairs (``inputs[rows[p]]``, ``templates[cols[p]]``), (P,), on
    all cores: each bit-for-bit :func:`~.dtw.dtw_kernel`'s. Sequences are (N, D) float64;
    ``band`` is R in frames (-1: none)."""
    rows = np.ascontiguousarray(rows, dtype=np.int64)
    cols = np.ascontiguousarray(cols, dtype=np.int64)
    out = np.empty(rows.shape[0])
    if rows.shape[0] == 0:
        return out

    def stacked(seqs):
        offsets = np.zeros(len(seqs) + 1, dtype=np.int64)
        offsets[1:] = np.cumsum([len(q) for q in seqs])
        return np.ascontiguousarray(np.concatenate(seqs, axis=0), dtype=np.float64), offsets

    x, x_off = stacked(inputs)
    y, y_off = stacked(templates)
    workers = available_workers() if os.getpid() == _IMPORT_PID else 1
    workers = min(workers, max(1, rows.shape[0] // 16))
    _run_split(dtw_pairs, rows.shape[0], workers, x, x_off, y, y_off, rows, cols, band, out)
    return out


def _warm_args(storage: str, stand_ins: bool = False):
    """Small arrays of exactly the types a search passes its kernels (C-contiguous,
    int64 indices, ``storage`` frames): (x, store, prepared, outputs).

    ``stand_ins``: :func:`.kernels.prepare`'s arrays made by numpy, of the same types,
    without compiling its two kernels (:func:`.kernels.geometry`, :func:`.kernels.boxes`:
    4–5 s): what the process that compiles the search's inner loop needs, since its parent
    compiles them anyway (tests/test_engine.py checks the types agree)."""
    rng = np.random.default_rng(0)
    x = np.cumsum(rng.normal(0.0, 0.05, size=(12, 3)), axis=0)
    seqs = [np.cumsum(rng.normal(0.0, 0.05, size=(10 + k, 3)), axis=0) for k in range(4)]
    store = TemplateStore(seqs, np.ones(4), np.array([0, 0, 1, 1]), storage, band=3)
    if not stand_ins:
        return x, store, prepare(x, store.unique_lengths, 3, store.radius), outputs(4, 1, 2)
    n, d = x.shape
    lengths, k = store.unique_lengths.shape[0], 4
    m = int(store.unique_lengths[-1])
    index = np.full(m + 1, -1, dtype=np.int64)
    boxes = np.zeros((lengths, d, m))
    cols = np.zeros((lengths, m), dtype=np.int64)
    flags = np.ones(lengths, dtype=np.bool_)
    prep = (index, boxes, boxes.copy(), cols, cols.copy(), flags,
            np.zeros(lengths, dtype=np.int64), np.zeros((lengths, n), dtype=np.int64),
            flags.copy())  # fmt: skip
    return x, store, prep, outputs(k, 1, 2)


def _inner_signatures(storage: str) -> list[tuple]:
    """The numba signatures of the search's two big kernels for a store of ``storage``
    frames — its inner loop (:func:`.kernels._visit`) and the per-worker search
    (:func:`.kernels.search_range`) — built from the arrays a search passes them
    (stand-ins for :func:`.kernels.prepare`'s and :func:`.kernels.outputs`')."""
    x, store, prep, out = _warm_args(storage, stand_ins=True)
    index, lower, upper, col_lo, col_hi, ok, _, centre, rev_ok = prep
    kim, keogh, bests, costs, distances, states, cells = out
    x_t = np.ascontiguousarray(x.T)
    visit = (0, x, x_t, store.frames_t, store.offsets, store.thresholds, store.slots,
             store.live, np.arange(4), kim, keogh, index, lower, upper, col_lo, col_hi,
             store.env_lo_t, store.env_hi_t, centre, rev_ok, bests, costs, distances, states,
             cells, 13)  # fmt: skip
    ranged = (0, 4, 0, x, x_t, store.frames_t, store.offsets, store.thresholds, store.slots,
              store.live, kim, keogh, index, lower, upper, ok, col_lo, col_hi,
              store.env_lo_t, store.env_hi_t, centre, rev_ok, bests, costs, distances,
              states, cells, 13)  # fmt: skip
    kernels = ((inner_kernels()["visit"], visit), (search_range, ranged))
    return [(kernel, tuple(nb.typeof(a) for a in args)) for kernel, args in kernels]


def _dtw_signatures(storage: str) -> list[tuple]:
    """The numba signatures with which the search's inner loop calls its two DTWs
    (:func:`.kernels._dtw_lanes`, :func:`.kernels._dtw_columns`) for a store of
    ``storage`` frames, from arrays made as the loop makes its own (tests/test_engine.py
    checks them against what compiling the loop compiles)."""
    x, store, prep, _ = _warm_args(storage, stand_ins=True)
    _, _, _, col_lo, col_hi, *_ = prep
    x_t = np.ascontiguousarray(x.T)
    kernels = inner_kernels()
    lanes, m, n = kernels["lane_count"], 13, x.shape[0]
    floats, batch = np.zeros(lanes), np.zeros((lanes, m + 1))
    lane_args = (x_t, store.frames_t, np.zeros(lanes, dtype=np.int64), m, col_lo[0], col_hi[0],
                 floats, floats, floats, batch, np.zeros((lanes, n + 1)), floats,
                 np.zeros(lanes, dtype=np.bool_))  # fmt: skip
    column = np.zeros(n)
    column_args = (x_t, store.frames_t, store.offsets[0], store.offsets[1] - store.offsets[0],
                   col_lo[0], col_hi[0], 1.0, 1.0, 1.0, batch[0], np.zeros((lanes, n + 1))[0],
                   column, column, column)  # fmt: skip
    return [(kernels[name], tuple(nb.typeof(a) for a in args))
            for name, args in (("lanes", lane_args), ("columns", column_args))]  # fmt: skip


def warm_inner(storages: tuple[str, ...], which: str = "all", wait=None) -> None:
    """Compile the search's inner loop (``which="visit"``), or it and the per-worker
    kernel that calls it (``"all"``: with them the bounds and the ordering), for each
    storage: the longest compilations, which :func:`warm_up` runs in a process of its
    own. The bounds and the ordering come first; then, given ``wait`` (a file: the pipe
    from the parent, which compiles the DTWs the loop calls meanwhile, :func:`warm_dtws`),
    it waits for a byte or the end of that file, so that the loop finds its DTWs in the
    cache; what is not there compiles here."""
    for number, storage in enumerate(storages):
        if which == "all":
            xs, store, prep, out = _warm_args(storage, stand_ins=True)
            index, lower, upper, _, _, ok, *_ = prep
            kim, keogh, *_ = out
            kernels = inner_kernels()
            kernels["bounds"](0, 4, xs, store.frames_t, store.offsets, store.thresholds,
                              index, lower, upper, ok, store.live, kim, keogh, 13)  # fmt: skip
            kernels["argsort"](np.arange(5.0))
        if wait is not None and number == 0:
            wait.read(1)
        for kernel, signature in _inner_signatures(storage)[: 1 if which == "visit" else 2]:
            kernel.compile(signature)


def warm_dtws(storages: tuple[str, ...]) -> None:
    """Compile the two DTWs of the search's inner loop for each storage (what the parent
    of :func:`warm_inner`'s process does first)."""
    for storage in storages:
        for kernel, signature in _dtw_signatures(storage):
            kernel.compile(signature)


def warm_up(storages: tuple[str, ...] = ("float64",), progress=None, job: str = "all") -> None:
    """Compile (or load from numba's cache) the kernels a job uses, on all cores.

    ``job="demo"``: what the paper's study and a robot-sized library use (the reference
    kernel: a library below :data:`~.recognizer.ENGINE_MIN_EXAMPLES` examples never
    reaches the engine); ``"all"``: also the batch engine (bounds, search, grouping, the
    calibration's batches) for every ``storage``. The search's two big kernels compile in
    a second process while this one compiles the rest; then one search of each kind
    checks that everything loads from the cache. (The unpruned batch,
    :meth:`TemplateStore.distances`, a benchmark's reference, compiles on first use.)
    ``progress`` is called with a short description before each step. Later processes
    only load the cached machine code.
    """
    import subprocess
    import sys

    if job not in ("demo", "all"):
        raise ValueError(f"job must be 'demo' or 'all', got {job!r}")
    rng = np.random.default_rng(0)
    x = np.cumsum(rng.normal(0.0, 0.05, size=(12, 3)), axis=0)
    if job == "demo":
        if progress:
            progress("reference kernel (robot-sized libraries)")
        dtw_kernel(x, x[:10], 3)
        return
    inner = None
    if available_workers() > 1:
        if progress:
            progress("the search (its inner loop, bounds and ordering), in a second process")
        code = (f"import sys; from gesturebot.recognition.engine import warm_inner; "
                f"warm_inner({tuple(storages)!r}, wait=sys.stdin)")  # fmt: skip
        inner = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE)
    try:
        if progress:
            progress("the search's DTWs, reference kernel, pairs, the input's boxes, grouping")
        if inner is not None:
            warm_dtws(storages)
            inner.stdin.close()  # the DTWs are in the cache: the second process goes on
        dtw_kernel(x, x[:10], 3)
        pair_distances([x] * 40, [x[:10]], np.arange(40), np.zeros(40, dtype=np.int64), 3)
        for storage in storages:
            _, store, _, out = _warm_args(storage)  # stores, prepare and outputs
            kim, _, _, costs, _, states, _ = out
            group_best(costs, states, kim, store.scope_all, 1, store.slots, store.ranks, 2)
    finally:
        if inner is not None and not inner.stdin.closed:
            inner.stdin.close()  # (after an error here: it compiles them itself)
        if inner is not None and inner.wait() != 0:
            raise RuntimeError("compiling the engine's search failed (see above)")
    if inner is None:
        warm_inner(storages)
    for storage in storages:
        if progress:
            progress(f"{storage} search (one thread and both cores)")
        xs, store, _, _ = _warm_args(storage)
        store.search(xs, 3, per_slot=False, parallel=False).best(store.scope_all, 0)
        store.search(xs, 3, per_slot=True, parallel=True)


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
        winners, _ = self.grouped(scope, slot + 1)
        k = int(winners[slot])
        if k < 0:  # cannot happen: the best of a slot is never pruned
            raise RuntimeError("search left a slot without an exact cost")
        return k, float(self.costs[k])

    def grouped(self, scope: np.ndarray, n_scope: int) -> tuple[np.ndarray, np.ndarray]:
        """Every group's winner and every gesture's floor, in one pass (numba).

        ``scope`` (K,) gives each template's group (< ``n_scope``, -1: none). Returns
        ``winners`` (n_scope,): per group, the template of lowest exact J (ties as in
        :meth:`best`), -1 where a group has no exact cost; and ``floors`` (n_slots,):
        per slot (gesture), the lowest stage-1 bound (as J) of its live templates.
        """
        n_slots = int(self.slots.max()) + 1 if self.slots.size else 0
        return group_best(self.costs, self.states, self.bounds,
                          np.ascontiguousarray(scope, dtype=np.int64), int(n_scope),
                          self.slots, self.ranks, max(n_slots, 0))  # fmt: skip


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
        template_envelopes(self._frames_t, self._offsets[: K + 1], self.radius,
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
        unique, self._length_counts = np.unique(live_lengths, return_counts=True)
        if not np.array_equal(unique, getattr(self, "unique_lengths", None)):
            self._geometries: dict[tuple[int, int], tuple[np.ndarray, ...]] = {}
        self.unique_lengths = unique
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
        template_envelopes(self._frames_t, self._offsets[k : k + 2], self.radius,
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
        # One parallel search at a time (two would only fight over the cores), and none in
        # a forked child (the pool's threads did not survive the fork). Anyone else runs
        # on its own thread (the kernel drops the GIL).
        threads = available_workers() if parallel and os.getpid() == _IMPORT_PID else 1
        if threads > 1 and _PARALLEL_LOCK.acquire(blocking=False):
            try:
                return self._search(x, band, slots, n_slots, threads)
            finally:
                _PARALLEL_LOCK.release()
        return self._search(x, band, slots, n_slots, 1)

    def _geometry(self, n: int, band: int) -> tuple[np.ndarray, ...]:
        """:func:`.kernels.geometry` for inputs of ``n`` frames, kept for the last
        :data:`_GEOMETRIES` input lengths until the template lengths present change (it
        is a sixth of a query's work on a big library, and the same for every input of
        that length)."""
        key = (n, band)
        cache = self._geometries
        geo = cache.pop(key, None)
        if geo is None:
            geo = geometry(n, self.unique_lengths, band, self.radius)
            if len(cache) >= _GEOMETRIES:
                cache.pop(next(iter(cache)))  # the least recently used
        cache[key] = geo
        return geo

    def _search(self, x, band, slots, n_slots, workers) -> SearchResult:
        index, col_lo, col_hi, ok, per_length, centre, rev_ok = self._geometry(x.shape[0], band)
        lower, upper = boxes(x, self.unique_lengths, col_lo, col_hi)
        K = self.count
        kim, keogh, bests, costs, distances, states, cells = outputs(K, workers, n_slots)
        args = (x, np.ascontiguousarray(x.T), self.frames_t, self.offsets, self.thresholds,
                slots, self.live, kim, keogh, index, lower, upper, ok, col_lo, col_hi,
                self.env_lo_t, self.env_hi_t, centre, rev_ok, bests, costs, distances, states,
                cells, self._max_length)  # fmt: skip
        size = (K + workers - 1) // workers
        # one call per worker: the others in the pool's threads, the first in this one
        futures = [_pool().submit(search_range, w * size, min(K, (w + 1) * size), w, *args)
                   for w in range(1, workers) if w * size < K]  # fmt: skip
        search_range(0, min(K, size), 0, *args)
        for f in futures:
            f.result()
        bounds = np.maximum(kim, keogh) * ROUND_DOWN
        full = int((per_length * self._length_counts).sum())
        return SearchResult(costs, distances, states, cells.sum(), full, bounds, self.slots,
                            self.ranks)  # fmt: skip

    def distances(self, x: np.ndarray, band: int) -> np.ndarray:
        """Every template's full DTW distance to ``x`` (no pruning), on all cores: (K,);
        ``inf`` for removed templates."""
        index, col_lo, col_hi, *_ = geometry(x.shape[0], self.unique_lengths, band, 0)
        out = np.empty(self.count)
        workers = available_workers() if os.getpid() == _IMPORT_PID else 1
        x_t = np.ascontiguousarray(x.T)
        _run_split(distances_range, self.count, workers, x_t, self.frames_t, self.offsets,
                   self.live, index, col_lo, col_hi, out, int(self.lengths.max()))  # fmt: skip
        return out
