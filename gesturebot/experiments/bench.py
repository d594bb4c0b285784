"""``gesturebot bench``: the DTW engine against its peers, on the same inputs, in one run.

What it measures (all on this machine, all printed):

Each method is timed alone: after a pause that lets the previous method's threads go idle
(numba's and dtaidistance's OpenMP pools spin for a while after a parallel region), one
warm-up query, then all queries back to back (hot caches, threads awake); with
``--interleave`` every query is answered by every method in turn instead, which is closer
to a robot that recognises one gesture every few seconds.

1. **Acceptance case** — 1000 templates of 100 × 6 random-walk frames, R = 10, queries of
   100 frames: the median time per query of this engine (pruned, float64 and float32), the
   same engine without pruning, the project's plain kernel called in a Python loop,
   dtaidistance (``dtw_ndim.distance_fast`` in a loop, and ``distance_matrix_fast`` with
   ``block`` and ``parallel=True``, ``inner_dist='euclidean'``, ``window = R + 1``) and
   dtw-python; the ratio of each to this engine; and whether every method found the same
   nearest template (lowest ``J = DTW / threshold``) for every query.
2. **Library sizes** 10, 100, 1000, 10000 of 30–100-frame templates: the same, with
   unequal lengths. dtaidistance's band is then wider than ours by the length difference
   (its ``window`` is measured from both diagonals), so its nearest template may
   legitimately differ; agreement is reported, not required, for it.
3. **Cells per second** against the machine's limit: the limit is the rate at which both
   cores evaluate band cells' local costs with no dynamic programming at all (the
   arithmetic every DTW cell needs, fully parallel); the engine's computed and effective
   (full-evaluation-equivalent) rates are printed beside it.
4. **A realistic library** — many simulated users' executions of the paper's gestures
   (:mod:`gesturebot.synthetic`), where most templates are far from any input: the share
   of full DTW evaluations and of DTW cells that pruning skips.
5. **The public API** — ``Recognizer.classify`` (the recogniser's defaults, the paper's
   rule) on 1000 gestures × 1 example and 10 gestures × 100 examples of 30–100 frames,
   queries of 100 frames: beside the engine's own search on the recogniser's store (the
   API's overhead) and dtaidistance's parallel block; the same nearest gesture as the
   engine on every query, and as dtaidistance where the bands agree.
6. **Startup** — import to first answer in a new process, cold (empty numba cache) and
   warm (cache filled by the cold run).

dtw-python is slow (~1 ms per pair); above ``--dtw-python-max`` templates it is timed on
that many templates and scaled up, and the line says "est.". Peers that are not
installed are skipped with a note (``pip install -e '.[bench]'`` installs them).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import TextIO

import numba as nb
import numpy as np

from ..recognition.dtw import dtw_kernel
from ..recognition.engine import TemplateStore
from ..recognition.kernels import band_columns
from ..synthetic import population_memories


@dataclass
class MethodTiming:
    name: str
    median_ms: float
    agree: float  # share of queries whose nearest template equals the engine's
    estimated: bool = False
    note: str = ""


@dataclass
class CaseResult:
    title: str
    templates: int
    queries: int
    methods: list[MethodTiming] = field(default_factory=list)
    pruned_share: float = float("nan")  # share of templates without a full DTW
    cells_share: float = float("nan")  # share of band cells computed
    computed_cells_per_s: float = float("nan")
    effective_cells_per_s: float = float("nan")
    # the public API's cases: median over queries of classify's time / the engine's on the
    # same query, the two timed in turn (see _paired_ms)
    overhead: float = float("nan")


def _walk(rng: np.random.Generator, frames: int, dims: int = 6) -> np.ndarray:
    """A random walk, 5 cm steps: gesture-like smoothness without gesture structure."""
    return np.cumsum(rng.normal(0.0, 0.05, size=(frames, dims)), axis=0)


def _thresholds(templates: list[np.ndarray]) -> np.ndarray:
    return np.array([0.47 * np.abs(np.diff(t, axis=0)).sum() + 11.0 for t in templates])


#: Pause before each method is timed, so no other method's threads still hold a core.
_SETTLE_S = 0.3


def _paired_ms(
    fns: list[Callable[[np.ndarray], int]], queries: list[np.ndarray], settle: float = _SETTLE_S
) -> tuple[list[tuple[float, list[int]]], float]:
    """Two methods timed in turn on every query (the first first on even queries, the
    second first on odd ones): their median ms and answers as :func:`_timed_ms`, and the
    median over queries of the first's time / the second's. The two run within a few
    milliseconds of each other on the same input, so a VM whose speed drifts over seconds
    (this one's does, up to 2x) moves both alike: the ratio of one method's cost to the
    other's, not of two moments of the machine."""
    times: list[list[float]] = [[], []]
    answers: list[list[int]] = [[], []]
    time.sleep(settle)
    for fn in fns:
        fn(queries[0])  # warm-up: compilation and caches are not what is measured
    for i, q in enumerate(queries):
        for m in (0, 1) if i % 2 == 0 else (1, 0):
            t0 = time.perf_counter()
            answers[m].append(int(fns[m](q)))
            times[m].append(time.perf_counter() - t0)
    ratio = float(np.median(np.asarray(times[0]) / np.asarray(times[1])))
    return [(float(np.median(t) * 1e3), a) for t, a in zip(times, answers, strict=True)], ratio


def _timed_ms(
    fns: list[Callable[[np.ndarray], int]],
    queries: list[np.ndarray],
    interleave: bool,
    settle: float = _SETTLE_S,
) -> list[tuple[float, list[int]]]:
    """Median ms per query and the answers of each method.

    By default each method answers all queries back to back (hot caches, threads awake:
    the usual way to time a kernel). With ``interleave`` every query is answered by every
    method in turn, so each method starts with caches and threads disturbed by the
    others: closer to a robot that recognises one gesture every few seconds.
    """
    times: list[list[float]] = [[] for _ in fns]
    answers: list[list[int]] = [[] for _ in fns]
    if interleave:
        for fn in fns:
            fn(queries[0])  # warm-up: compilation and caches are not what is measured
        for q in queries:
            for m, fn in enumerate(fns):
                t0 = time.perf_counter()
                answers[m].append(int(fn(q)))
                times[m].append(time.perf_counter() - t0)
    else:
        for m, fn in enumerate(fns):
            # Each method alone: the previous one's worker threads (OpenMP pools spin for a
            # while after a parallel region) are given time to go idle, then this one is
            # warmed up (compilation, caches) right before it is timed.
            time.sleep(settle)
            fn(queries[0])
            for q in queries:
                t0 = time.perf_counter()
                answers[m].append(int(fn(q)))
                times[m].append(time.perf_counter() - t0)
    return [(float(np.median(t) * 1e3), a) for t, a in zip(times, answers, strict=True)]


def _peers() -> dict[str, object]:
    found: dict[str, object] = {}
    try:
        from dtaidistance import dtw_ndim

        found["dtaidistance"] = dtw_ndim
    except ImportError:
        pass
    try:
        from dtw import dtw as dtw_python

        found["dtw-python"] = dtw_python
    except ImportError:
        pass
    return found


def machine_cell_limit(templates: list[np.ndarray], query: np.ndarray, band: int) -> float:
    """Band cells per second at which both cores evaluate local costs, without DTW's DP."""
    store = TemplateStore(templates, np.ones(len(templates)), np.zeros(len(templates), int),
                          band=band)  # fmt: skip
    _local_costs_only(query, store.frames_t, store.offsets, band)
    runs = []
    for _ in range(5):
        t0 = time.perf_counter()
        cells = _local_costs_only(query, store.frames_t, store.offsets, band)[1]
        runs.append(time.perf_counter() - t0)
    return cells / min(runs)


@nb.njit(cache=True, parallel=True)
def _local_costs_only(x, frames_t, offsets, band):
    K = offsets.shape[0] - 1
    sums = np.zeros(K)
    counts = np.zeros(K, dtype=np.int64)
    n, d = x.shape
    for k in nb.prange(K):
        a, b = offsets[k], offsets[k + 1]
        m = b - a
        acc = 0.0
        cells = 0
        for j in range(m):
            lo, hi = band_columns(j, n, m, band)
            for i in range(lo, hi + 1):
                s = 0.0
                for c in range(d):
                    diff = x[i, c] - frames_t[c, a + j]
                    s += diff * diff
                acc += np.sqrt(s)
            cells += hi - lo + 1
        sums[k] = acc
        counts[k] = cells
    return sums.sum(), counts.sum()


def run_case(
    title: str,
    templates: list[np.ndarray],
    queries: list[np.ndarray],
    band: int,
    peers: dict[str, object],
    dtw_python_max: int,
    require_agreement: set[str],
    interleave: bool = False,
    settle: float = _SETTLE_S,
) -> CaseResult:
    """Time every method on the same templates and queries."""
    K = len(templates)
    thr = _thresholds(templates)
    slots = np.zeros(K, dtype=np.int64)
    result = CaseResult(title, K, len(queries))
    store64 = TemplateStore(templates, thr, slots, "float64", band=band)
    store32 = TemplateStore(templates, thr, slots, "float32", band=band)

    def engine(store):
        def fn(q):
            return store.search(q, band, per_slot=False).best(slots, 0)[0]

        return fn

    methods: list[tuple[str, Callable[[np.ndarray], int], bool, str]] = [
        ("gesturebot engine", engine(store64), False, ""),
        ("gesturebot engine, float32", engine(store32), False, ""),
        ("gesturebot, no pruning", lambda q: np.argmin(store64.distances(q, band) / thr), False,
         "parallel batch, every DTW in full"),
        ("plain kernel in a loop", lambda q: np.argmin(
            [dtw_kernel(q, t, band) for t in templates] / thr), False,
         "the reference kernel, one call per template"),
    ]  # fmt: skip
    if "dtaidistance" in peers:
        dtw_ndim = peers["dtaidistance"]
        window = band + 1

        def dtai_loop(q):
            d = [
                dtw_ndim.distance_fast(q, t, window=window, inner_dist="euclidean")
                for t in templates
            ]
            return np.argmin(np.array(d) / thr)

        def dtai_matrix(q):
            series = [q, *templates]
            d = dtw_ndim.distance_matrix_fast(
                series, window=window, inner_dist="euclidean", block=((0, 1), (1, K + 1)),
                parallel=True, compact=True,
            )  # fmt: skip
            return np.argmin(np.asarray(d).ravel() / thr)

        methods += [
            ("dtaidistance distance_fast loop", dtai_loop, False, ""),
            ("dtaidistance distance_matrix_fast", dtai_matrix, False, "block, parallel=True"),
        ]
    if "dtw-python" in peers:
        dtw_python = peers["dtw-python"]
        subset = min(K, dtw_python_max)

        def dtwpy(q):
            d = [dtw_python(q, t, step_pattern="symmetric1", window_type="slantedband",
                            window_args={"window_size": band}, distance_only=True).distance
                 for t in templates[:subset]]  # fmt: skip
            return np.argmin(np.array(d) / thr[:subset])

        methods.append(("dtw-python", dtwpy, subset < K,
                        f"timed on {subset} templates, scaled" if subset < K else ""))  # fmt: skip

    reference: list[int] | None = None
    timed = _timed_ms([fn for _, fn, _, _ in methods], queries, interleave, settle)
    for (name, _, estimated, note), (ms, answers) in zip(methods, timed, strict=True):
        if estimated:
            ms *= K / dtw_python_max
        if reference is None:
            reference = answers
        if estimated:  # it saw only a subset: compare with our nearest within that subset
            sub = [int(np.argmin([dtw_kernel(q, t, band) for t in templates[:dtw_python_max]]
                                 / thr[:dtw_python_max])) for q in queries]  # fmt: skip
            agree = float(np.mean([a == b for a, b in zip(answers, sub, strict=True)]))
        else:
            agree = float(np.mean([a == b for a, b in zip(answers, reference, strict=True)]))
        if name in require_agreement and agree < 1.0:
            note = (note + "; " if note else "") + "DISAGREES on the nearest template"
        result.methods.append(MethodTiming(name, ms, agree, estimated, note))

    stats = [store64.search(q, band, per_slot=False) for q in queries]
    result.pruned_share = float(np.mean([1 - s.evaluated / K for s in stats]))
    result.cells_share = float(np.mean([s.cells / s.full_cells for s in stats]))
    engine_s = result.methods[0].median_ms / 1e3
    result.computed_cells_per_s = float(np.median([s.cells for s in stats])) / engine_s
    result.effective_cells_per_s = float(np.median([s.full_cells for s in stats])) / engine_s
    return result


def _api_library(rng: np.random.Generator, gestures: int, examples: int):
    """A recogniser taught ``gestures`` random-walk gestures of 30–100 frames, each with
    ``examples`` examples (the first taught, the rest learned), and its templates in
    store order with their gesture index and threshold."""
    from ..recognition import Recognizer

    rec = Recognizer(max_examples=max(5, examples))
    templates, owners = [], []
    for g in range(gestures):
        for e in range(examples):
            seq = _walk(rng, int(rng.integers(30, 101)))
            (rec.teach if e == 0 else rec.learn)(f"g{g}", seq)
            templates.append(seq)
            owners.append(g)
    thr = np.array([rec.threshold_of(e) for g in rec for e in g.examples])
    return rec, templates, np.array(owners), thr


def run_api_case(
    title: str,
    gestures: int,
    examples: int,
    rng: np.random.Generator,
    queries: int,
    peers: dict[str, object],
    interleave: bool = False,
    settle: float = _SETTLE_S,
) -> CaseResult:
    """The public API on a big library: ``Recognizer.classify`` (the paper's rule, the
    recogniser's defaults) against the engine's own search on the recogniser's store and
    against dtaidistance's parallel block, queries of 100 frames.

    Answers are gesture indices. The engine must name the same gesture on every query.
    dtaidistance's band is wider than ours for unequal lengths, so it is held to agree only
    on the queries where the bands agree: where both methods' nearest templates have the
    same DTW distance under either band (then the two answers must coincide).

    ``classify`` and the engine are timed in turn on each query (:func:`_paired_ms`:
    ``overhead`` is what the public API adds); dtaidistance alone."""
    rec, templates, owners, thr = _api_library(rng, gestures, examples)
    qs = [_walk(rng, 100) for _ in range(queries)]
    labels = {f"g{g}": g for g in range(gestures)}
    rec.classify(qs[0])  # builds the store
    store = rec._template_store()[0]
    band = rec._kernel_band
    K = len(templates)
    order = np.argsort(store.ranks, kind="stable")  # templates in teaching order
    result = CaseResult(title, K, len(qs))

    def classify(q):
        return labels[rec.classify(q).candidate]

    def engine(q):
        return int(store.slots[store.search(q, band, per_slot=False).best(store.scope_all, 0)[0]])

    methods: list[tuple[str, Callable[[np.ndarray], int], str]] = [
        ("Recognizer.classify", classify, "the public API, paper's rule"),
        ("engine search, the recogniser's store", engine, "what classify calls"),
    ]
    if "dtaidistance" in peers:
        dtw_ndim = peers["dtaidistance"]

        def dtai(q):
            d = dtw_ndim.distance_matrix_fast(
                [q, *templates], window=band + 1, inner_dist="euclidean",
                block=((0, 1), (1, K + 1)), parallel=True, compact=True,
            )  # fmt: skip
            return int(owners[np.argmin(np.asarray(d).ravel() / thr)])

        methods.append(("dtaidistance distance_matrix_fast", dtai, "block, parallel=True"))
    # classify and the engine in turn on each query (their ratio is the case's question);
    # dtaidistance alone, its threads settled (see _timed_ms)
    timed, result.overhead = _paired_ms([methods[0][1], methods[1][1]], qs, settle)
    timed += _timed_ms([fn for _, fn, _ in methods[2:]], qs, interleave, settle)
    reference = timed[0][1]
    for (name, _, note), (ms, answers) in zip(methods, timed, strict=True):
        same = [a == b for a, b in zip(answers, reference, strict=True)]
        if name.startswith("dtaidistance"):
            comparable = []
            for q, a, b in zip(qs, answers, reference, strict=True):
                ours = store.distances(q, band)[order]
                theirs = np.asarray(dtw_ndim.distance_matrix_fast(
                    [q, *templates], window=band + 1, inner_dist="euclidean",
                    block=((0, 1), (1, K + 1)), parallel=True, compact=True)).ravel()  # fmt: skip
                picks = [int(np.argmin(np.where(owners == g, v / thr, np.inf)))
                         for g, v in ((a, theirs), (b, ours))]  # fmt: skip
                comparable.append(bool(np.allclose(ours[picks], theirs[picks], rtol=1e-9)))
            same = [s for s, c in zip(same, comparable, strict=True) if c]
            note += f"; bands agree on {sum(comparable)} of {len(qs)} queries"
        agree = float(np.mean(same)) if same else float("nan")
        if agree < 1.0:
            note += "; DISAGREES on the nearest gesture"
        result.methods.append(MethodTiming(name, ms, agree, False, note))
    stats = [store.search(q, band, per_slot=False) for q in qs]
    result.pruned_share = float(np.mean([1 - s.evaluated / K for s in stats]))
    result.cells_share = float(np.mean([s.cells / s.full_cells for s in stats]))
    return result


def time_calibration(gestures: int, rng: np.random.Generator) -> tuple[float, float, int]:
    """Seconds to calibrate a library of ``gestures`` × 1 example (every negative against
    every template), seconds to recalibrate after one learned example, and the DTW pairs
    of the first calibration."""
    from ..recognition.calibration import MAX_SPLICES

    rec, _, _, _ = _api_library(rng, gestures, 1)
    t0 = time.perf_counter()
    rec.calibration()
    first = time.perf_counter() - t0
    rec.learn("g0", _walk(rng, 60))
    t0 = time.perf_counter()
    rec.calibration()
    again = time.perf_counter() - t0
    pairs = (gestures + min(MAX_SPLICES, gestures * (gestures - 1))) * (gestures - 1)
    return first, again, pairs


def _startup(cache_dir: str, engine: bool) -> float:
    """Seconds from the start of a new process to its first recognition (4 gestures)."""
    code = (
        "import time; t0 = time.perf_counter()\n"
        "import numpy as np\n"
        "from gesturebot.recognition import Recognizer\n"
        "from gesturebot.synthetic import PAPER_GESTURES, perform\n"
        f"rng = np.random.default_rng(0); rec = Recognizer(pruning={engine})\n"
        "for g in PAPER_GESTURES: rec.teach(g, perform(g, rng))\n"
        "rec.recognize(perform('move_left', rng))\n"
        "print(time.perf_counter() - t0)\n"
    )
    env = {**os.environ, "NUMBA_CACHE_DIR": cache_dir}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, check=True, timeout=600)  # fmt: skip
    return float(out.stdout.strip().splitlines()[-1])


def realistic_library(users: int, seed: int) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Templates from many simulated users (each taught the four gestures and used them
    until they held 5 examples), and one fresh execution per user as the queries."""
    memories = population_memories(users, np.random.default_rng(seed))
    # writable copies: dtaidistance refuses read-only arrays
    templates = [np.array(e.sequence) for examples, _ in memories
                 for exs in examples.values() for e in exs]  # fmt: skip
    return templates, [probe for _, probe in memories]


def run_bench(
    sizes: tuple[int, ...] = (10, 100, 1000, 10000),
    queries: int = 20,
    band: int = 10,
    seed: int = 0,
    dtw_python_max: int = 100,
    realistic_users: int = 200,
    startup: bool = True,
    out: TextIO | None = None,
    interleave: bool = False,
    settle: float = _SETTLE_S,
    api: tuple[tuple[int, int], ...] = ((1000, 1), (10, 100)),
) -> dict:
    """Run everything, print the tables to ``out``, return the figures as a dict.

    ``settle``: seconds of pause before each method is timed (back-to-back mode); ``api``:
    the (gestures, examples each) libraries timed through ``Recognizer.classify``."""
    out = sys.stdout if out is None else out
    rng = np.random.default_rng(seed)
    peers = _peers()
    say = lambda *a: print(*a, file=out, flush=True)  # noqa: E731
    say(f"gesturebot bench: R = {band}, {queries} queries per case, "
        f"{nb.get_num_threads()} numba threads, "
        f"{'interleaved' if interleave else 'back-to-back'} timing")  # fmt: skip
    missing = [p for p in ("dtaidistance", "dtw-python") if p not in peers]
    if missing:
        say(f"  peers not installed, skipped: {', '.join(missing)} (pip install -e '.[bench]')")
    report: dict = {"band": band, "queries": queries, "interleave": interleave, "cases": []}

    cases = []
    fixed = [_walk(rng, 100) for _ in range(1000)]
    cases.append(("acceptance: 1000 templates of 100 x 6, queries of 100 frames", fixed,
                  [_walk(rng, 100) for _ in range(queries)], True))  # fmt: skip
    for k in sizes:
        templates = [_walk(rng, int(rng.integers(30, 101))) for _ in range(k)]
        qs = [_walk(rng, int(rng.integers(30, 101))) for _ in range(queries)]
        cases.append((f"{k} templates of 30-100 x 6 frames", templates, qs, False))
    real_t, real_q = realistic_library(realistic_users, seed + 1)
    cases.append((f"realistic: {len(real_t)} gesture executions of {realistic_users} "
                  "simulated users", real_t, real_q[:queries], False))  # fmt: skip

    limit = machine_cell_limit(fixed[:200], cases[0][2][0], band)
    say(f"  machine limit: {limit / 1e6:,.0f} M band cells/s (local costs only, both cores)")
    for title, templates, qs, equal in cases:
        say(f"\n== {title}")
        exact_peers = {"gesturebot engine, float32", "gesturebot, no pruning",
                       "plain kernel in a loop", "dtw-python"}  # fmt: skip
        if equal:
            exact_peers |= {"dtaidistance distance_fast loop", "dtaidistance distance_matrix_fast"}
        case = run_case(title, templates, qs, band, peers, dtw_python_max, exact_peers,
                        interleave, settle)  # fmt: skip
        engine_ms = case.methods[0].median_ms
        say(f"  {'method':<36} {'median ms/query':>16} {'x engine':>9} {'same nearest':>13}")
        for m in case.methods:
            est = " est." if m.estimated else ""
            ratio = m.median_ms / engine_ms
            say(f"  {m.name:<36} {m.median_ms:>12.3f}{est:<4} {ratio:>9.1f} {m.agree:>12.0%}"
                f"{'  (' + m.note + ')' if m.note else ''}")  # fmt: skip
        say(f"  pruning: {case.pruned_share:.1%} of templates without a full DTW, "
            f"{case.cells_share:.1%} of band cells computed")  # fmt: skip
        say(f"  cells/s: {case.computed_cells_per_s / 1e6:,.0f} M computed, "
            f"{case.effective_cells_per_s / 1e6:,.0f} M effective "
            f"({case.effective_cells_per_s / limit:.1f}x the machine limit)")  # fmt: skip
        row = asdict(case)
        row["equal_lengths"] = equal
        report["cases"].append(row)
    report["machine_limit_cells_per_s"] = limit

    report["api_cases"] = []
    for gestures, examples in api:
        title = (f"the public API: {gestures} gestures x {examples} example"
                 f"{'s' if examples > 1 else ''} of 30-100 x 6, queries of 100 frames")  # fmt: skip
        say(f"\n== {title}")
        case = run_api_case(title, gestures, examples, rng, queries, peers, interleave, settle)
        api_ms = case.methods[0].median_ms
        say(f"  {'method':<38} {'median ms/query':>16} {'x classify':>11} {'same gesture':>13}")
        for m in case.methods:
            say(f"  {m.name:<38} {m.median_ms:>12.3f}    {m.median_ms / api_ms:>11.2f} "
                f"{m.agree:>12.0%}{'  (' + m.note + ')' if m.note else ''}")  # fmt: skip
        engine_ms = case.methods[1].median_ms
        line = (f"  classify / engine search: {case.overhead:.2f}x (median over queries, the "
                f"two in turn on each; of the medians {api_ms / engine_ms:.2f}x)")  # fmt: skip
        if len(case.methods) > 2:
            line += f"; dtaidistance block / classify: {case.methods[2].median_ms / api_ms:.1f}x"
        say(line)
        say(f"  pruning: {case.pruned_share:.1%} of templates without a full DTW, "
            f"{case.cells_share:.1%} of band cells computed")  # fmt: skip
        row = asdict(case)
        row["gestures"], row["examples"] = gestures, examples
        report["api_cases"].append(row)
    if api:
        gestures = max(g for g, _ in api)
        first, again, pairs = time_calibration(gestures, rng)
        say(f"  calibration (calibrated rules) of {gestures} gestures: {first:.2f} s "
            f"(~{pairs:,} DTWs, {pairs / first / 1e3:,.0f} k DTW/s), after one learned "
            f"example {again * 1e3:.1f} ms")  # fmt: skip
        report["calibration_s"] = {"gestures": gestures, "first": first, "after_learn": again}

    if startup:
        say("\nstartup, import to first answer in a new process (cold: empty numba cache)")
        report["startup_s"] = {}
        for engine, what in ((None, "a robot's library (plain kernel below 32 examples)"),
                             (True, "the batch engine")):  # fmt: skip
            with tempfile.TemporaryDirectory() as tmp:
                cold = _startup(tmp, engine)
                warm = _startup(tmp, engine)
            say(f"  {what:<52} cold {cold:5.2f} s   warm {warm:5.2f} s")
            report["startup_s"]["engine" if engine else "small_library"] = {
                "cold": cold,
                "warm": warm,
            }
    return report


def main_bench(args) -> int:
    """CLI glue: ``gesturebot bench``."""
    sizes = tuple(int(s) for s in args.sizes.split(",") if s)
    report = run_bench(sizes=sizes, queries=args.queries, band=args.band, seed=args.seed,
                       dtw_python_max=args.dtw_python_max, realistic_users=args.users,
                       startup=not args.no_startup, interleave=args.interleave,
                       api=args.api)  # fmt: skip
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=2)
    return 0
