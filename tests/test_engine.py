"""The batch engine: pruning changes no decision and no reported best J (issue: DTW engine)."""

from __future__ import annotations

import math
import threading

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from gesturebot.recognition import Recognizer, band_limits
from gesturebot.recognition.dtw import dtw_kernel
from gesturebot.recognition.engine import EXACT, TemplateStore
from gesturebot.recognition.kernels import band_columns
from gesturebot.synthetic import perform, population_memories


def plain_twin(rec: Recognizer) -> Recognizer:
    """The same memory and settings, classified by the plain per-example loop."""
    twin = Recognizer(**rec.settings(), pruning=False)
    twin._restore([e for g in rec for e in g.examples], {}, rec._next_id)
    return twin


def random_library(rng, dims, band, storage="float64"):
    rec = Recognizer(band=band, max_examples=5, storage=storage, max_frames=120, pruning=True)
    gestures = int(rng.integers(1, 6))
    for g in range(gestures):
        walk = np.cumsum(rng.normal(0, 0.05, size=(int(rng.integers(2, 101)), dims)), axis=0)
        rec.teach(f"g{g}", walk)
    # fill with learned examples straight into memory (the rule would reject random walks)
    examples = [e for g in rec for e in g.examples]
    extra = int(rng.integers(0, 4 * gestures + 1))
    from gesturebot.recognition import Example

    next_id = rec._next_id
    for _ in range(extra):
        label = f"g{int(rng.integers(gestures))}"
        if sum(e.label == label for e in examples) >= 5:
            continue
        seq = np.cumsum(rng.normal(0, 0.05, size=(int(rng.integers(2, 101)), dims)), axis=0)
        examples.append(Example(next_id, label, seq, "learned", 0.0, 0.5))
        next_id += 1
    examples.sort(key=lambda e: (int(e.label[1:]), e.id))
    rec._restore(examples, {}, next_id)
    return rec


def query(rng, rec, dims):
    """Half the queries are perturbed copies of a stored example: accepted, close calls."""
    if rng.random() < 0.5:
        ex = rng.choice([e for g in rec for e in g.examples])
        return ex.sequence + rng.normal(0, 0.01, size=ex.sequence.shape)
    return np.cumsum(rng.normal(0, 0.05, size=(int(rng.integers(2, 101)), dims)), axis=0)


@pytest.mark.parametrize("chunk", range(4))
def test_pruned_and_plain_paths_agree_on_1200_random_libraries(chunk):
    rng = np.random.default_rng(1000 + chunk)
    accepted = one_example = unequal = no_band = 0
    for _ in range(300):
        dims = int(rng.choice([1, 3, 6]))
        band = [None, 0, 1, 3, 5, 10, 30][int(rng.integers(7))]
        rec = random_library(rng, dims, band)
        twin = plain_twin(rec)
        x = query(rng, rec, dims)
        for exact_costs in (False, True):
            rec._exact_costs = exact_costs
            a, b = rec.classify(x), twin.classify(x)
            assert (a.label, a.accepted, a.candidate, a.nearest) == (
                b.label, b.accepted, b.candidate, b.nearest,
            )  # fmt: skip
            assert a.cost == b.cost  # bit-for-bit
            assert (a.distance, a.threshold) == (b.distance, b.threshold)
            for label, cost in a.costs.items():
                if label in a.exact:
                    assert cost == b.costs[label]
                else:  # a lower bound of the true J, above the best
                    assert a.cost <= cost <= b.costs[label]
            if exact_costs:
                assert a.exact == set(rec.gestures)
                assert dict(a.costs) == dict(b.costs)
        accepted += a.accepted
        one_example += sum(len(g.examples) for g in rec) == 1
        unequal += any(len(e.sequence) != len(x) for g in rec for e in g.examples)
        no_band += band is None
    assert accepted > 50 and one_example > 5 and unequal > 250 and no_band > 20


def test_parallel_and_serial_searches_agree():
    rng = np.random.default_rng(5)
    seqs = [np.cumsum(rng.normal(0, 0.05, (int(rng.integers(20, 101)), 6)), 0) for _ in range(600)]
    thresholds = rng.uniform(5, 15, 600)
    slots = np.arange(600) // 5
    store = TemplateStore(seqs, thresholds, slots)
    for _ in range(10):
        x = np.cumsum(rng.normal(0, 0.05, (int(rng.integers(20, 101)), 6)), 0)
        for per_slot in (False, True):
            a = store.search(x, 10, per_slot, parallel=True)
            b = store.search(x, 10, per_slot, parallel=False)
            use = slots if per_slot else np.zeros(600, np.int64)
            for s in range(int(use.max()) + 1):
                assert a.best(use, s) == b.best(use, s)
            exact = a.states == EXACT
            full = np.array([dtw_kernel(x, q, 10) for q in seqs]) / thresholds
            assert np.array_equal(a.costs[exact], full[exact])
            assert (a.costs[~exact] <= full[~exact]).all()


def test_band_columns_are_exactly_the_band_rows_transposed():
    for n in range(1, 25):
        for m in range(1, 25):
            for band in (-1, 0, 1, 2, 3, 7, 30):
                rows = band_limits(n, m, None if band < 0 else band)
                cells_by_rows = {
                    (i, j) for i in range(n) for j in range(rows[i, 0], rows[i, 1] + 1)
                }
                cells_by_cols = set()
                for j in range(m):
                    lo, hi = band_columns(j, n, m, band)
                    cells_by_cols |= {(i, j) for i in range(lo, hi + 1)}
                assert cells_by_rows == cells_by_cols, (n, m, band)


def synthetic_library(users: int, seed: int, storage: str = "float64") -> tuple[Recognizer, list]:
    """Many users' memories side by side: each user taught the paper's four gestures and
    used them until they held 5 examples; labels are "<gesture>/user<k>". Returns the
    merged recogniser and one fresh execution per user."""
    from gesturebot.recognition import Example

    merged, probes, next_id = [], [], 1
    for u, (examples, probe) in enumerate(
        population_memories(users, np.random.default_rng(seed), uses=12)
    ):
        for label, exs in examples.items():
            for e in exs:
                merged.append(Example(next_id, f"{label}/user{u}", e.sequence, e.source,
                                      e.created, e.accepted_cost))  # fmt: skip
                next_id += 1
        probes.append(probe)
    rec = Recognizer(storage=storage)
    rec._restore(merged, {}, next_id)
    return rec, probes


def test_float32_storage_changes_no_decision():
    rec64, probes = synthetic_library(12, seed=3)
    rec32 = Recognizer(**{**rec64.settings(), "storage": "float32"})
    rec32._restore([e for g in rec64 for e in g.examples], {}, rec64._next_id)
    assert rec32._template_store()[0].frames_t.dtype == np.float32
    rng = np.random.default_rng(4)
    probes += [rng.normal(0, 0.3, (40, 6)) for _ in range(10)]
    for x in probes:
        a, b = rec64.classify(x), rec32.classify(x)
        assert (a.label, a.accepted, a.candidate, a.nearest) == (
            b.label,
            b.accepted,
            b.candidate,
            b.nearest,
        )
        assert b.cost == pytest.approx(a.cost, rel=1e-5)


def test_on_a_realistic_library_pruning_skips_most_full_evaluations():
    rec, probes = synthetic_library(30, seed=8)  # 30 users x 4 gestures x up to 5 examples
    assert sum(len(g.examples) for g in rec) >= 400
    fractions = []
    for x in probes:
        rec.classify(x)
        result = rec.last_search
        fractions.append(result.evaluated / len(result.states))
        assert result.cells < result.full_cells
    assert np.mean(fractions) <= 0.2


def test_small_libraries_use_the_plain_kernel_and_large_ones_the_engine(rng, style):
    from gesturebot.recognition.recognizer import ENGINE_MIN_EXAMPLES

    rec = Recognizer(max_examples=ENGINE_MIN_EXAMPLES)
    rec.teach("a", perform("move_right", rng, style))
    x = perform("move_right", rng, style)
    rec.classify(x)
    assert rec.last_search is None  # the plain path
    while len(rec.examples("a")) < ENGINE_MIN_EXAMPLES:
        assert rec.recognize(perform("move_right", rng, style)).accepted
    r = rec.classify(x)
    assert rec.last_search is not None  # the engine
    assert r == plain_twin(rec).classify(x)


def test_the_store_follows_every_change_of_memory(rng, style):
    rec = Recognizer(max_examples=3, exact_costs=True, pruning=True)
    x = perform("move_right", rng, style)
    assert rec.classify(x).candidate is None
    rec.teach("a", perform("move_right", rng, style))
    first = rec.classify(x)
    rec.teach("b", perform("move_left", rng, style))
    for _ in range(4):
        rec.recognize(perform("move_right", rng, style))
    assert rec.classify(x) == plain_twin(rec).classify(x)
    rec.undo_last_learned()
    assert rec.classify(x) == plain_twin(rec).classify(x)
    rec.forget("b")
    while rec.undo_last_learned():
        pass
    assert rec.classify(x) == first


def test_no_path_anywhere_is_a_rejection_with_infinite_cost():
    rec = Recognizer(band=0, min_frames=2, pruning=True)
    rec.teach("long", np.cumsum(np.ones((90, 2)), axis=0))
    r = rec.classify(np.zeros((3, 2)))
    assert not r.accepted and math.isinf(r.cost) and r.candidate == "long"


def test_concurrent_callers_get_the_same_answers():
    rec, probes = synthetic_library(20, seed=11)
    expected = [rec.classify(x) for x in probes]
    twin = Recognizer(**rec.settings())
    twin._restore([e for g in rec for e in g.examples], {}, rec._next_id)
    results: dict[int, list] = {}

    def work(k, r):
        results[k] = [r.classify(x) for x in probes]

    threads = [threading.Thread(target=work, args=(k, r)) for k, r in enumerate((rec, twin))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert results[0] == expected and results[1] == expected


def _classify_in_child(queue, rec, x):
    queue.put(rec.classify(x).candidate)


def test_a_forked_child_searches_without_the_parents_threads():
    import multiprocessing

    rec, probes = synthetic_library(25, seed=12)  # large enough for the threaded search
    expected = rec.classify(probes[0]).candidate  # the parent's pool is running now
    ctx = multiprocessing.get_context("fork")
    queue = ctx.Queue()
    child = ctx.Process(target=_classify_in_child, args=(queue, rec, probes[0]))
    child.start()
    child.join(timeout=300)
    assert child.exitcode == 0
    assert queue.get(timeout=10) == expected


def test_ties_go_to_the_gesture_taught_first_on_both_paths(rng, style):
    demo = perform("move_right", rng, style)
    for exact_costs in (False, True):
        rec = Recognizer(pruning=True, exact_costs=exact_costs)
        rec.teach("first", demo)
        rec.teach("second", demo.copy())  # the same frames: the same J
        rec.teach("third", perform("move_left", rng, style))
        x = perform("move_right", rng, style)
        r = rec.classify(x)
        assert r.candidate == "first"
        assert r.costs["second"] == r.costs["first"] == r.cost
        assert r == plain_twin(rec).classify(x) or not exact_costs


finite = st.floats(-3, 3, allow_nan=False, allow_infinity=False, width=64)


@st.composite
def libraries(draw):
    """Small adversarial libraries: constant frames, duplicates, lengths 1-12, any band."""
    dims = draw(st.integers(1, 3))
    band = draw(st.one_of(st.none(), st.integers(0, 6)))
    seq = st.integers(2, 12).flatmap(lambda n: arrays(np.float64, (n, dims), elements=finite))
    gestures = draw(st.lists(st.lists(seq, min_size=1, max_size=3), min_size=1, max_size=4))
    if draw(st.booleans()):  # a duplicated template in another gesture
        gestures.append([gestures[0][0].copy()])
    x = draw(st.one_of(seq, st.just(gestures[0][-1].copy())))
    return band, gestures, x


@settings(max_examples=300, deadline=None)
@given(libraries())
def test_engine_equals_plain_on_adversarial_libraries(case):
    from gesturebot.recognition import Example

    band, gestures, x = case
    rec = Recognizer(band=band, pruning=True, max_examples=4, min_frames=2, clock=lambda: 0.0)
    examples, next_id = [], 1
    for g, seqs in enumerate(gestures):
        for k, s in enumerate(seqs):
            examples.append(Example(next_id, f"g{g}", s, "demonstration" if k == 0 else "learned",
                                    0.0, None if k == 0 else 0.5))  # fmt: skip
            next_id += 1
    rec._restore(examples, {}, next_id)
    twin = plain_twin(rec)
    for exact_costs in (False, True):
        rec._exact_costs = exact_costs
        a, b = rec.classify(x), twin.classify(x)
        assert (a.label, a.accepted, a.candidate, a.nearest) == (
            b.label,
            b.accepted,
            b.candidate,
            b.nearest,
        )
        assert a.cost == b.cost or (math.isinf(a.cost) and math.isinf(b.cost))
        for label, cost in a.costs.items():
            if label in a.exact:
                assert cost == b.costs[label] or (math.isinf(cost) and math.isinf(b.costs[label]))
            else:
                assert cost <= b.costs[label]


def test_a_cost_that_underflows_to_zero_still_goes_to_the_right_template():
    """Found in review: J = 1e-40 / 1e300 underflows to 0; the template taught earlier must
    still win the tie instead of being pruned by a distance-space cutoff of 0."""
    x = np.array([[0.0], [1.0], [0.0]])
    far, near = x + 1.0, x + 1e-40
    seqs = [far, near, far, far, x]
    thresholds = np.array([1.0, 1e300, 1.0, 1.0, 1.0])
    store = TemplateStore(seqs, thresholds, np.zeros(5, dtype=np.int64), band=1)
    reference = np.array([dtw_kernel(x, s, 1) for s in seqs]) / thresholds
    assert reference[1] == reference[4] == 0.0
    for parallel in (False, True):
        k, j = store.search(x, 1, per_slot=False, parallel=parallel).best(np.zeros(5, int), 0)
        assert (k, j) == (1, 0.0)


def test_thresholds_that_would_overflow_are_refused():
    with pytest.raises(ValueError, match="slope must be"):
        Recognizer(slope=1e290)
    with pytest.raises(ValueError, match="offset"):
        Recognizer(offset=1e300)


def test_online_learning_updates_the_store_in_place_and_matches_a_rebuilt_one():
    rec, probes = synthetic_library(12, seed=21)
    rec._max_examples = 6  # room to learn, then to set examples aside
    rec.classify(probes[0])
    store = rec._template_store()[0]
    rng = np.random.default_rng(22)
    for step in range(30):
        x = probes[step % len(probes)] + rng.normal(0, 0.01, probes[step % len(probes)].shape)
        rec.recognize(x)
        if step % 7 == 6:
            rec.undo_last_learned()
    assert rec._store is not None and rec._template_store()[0] is store  # never rebuilt
    assert store.dead > 0  # examples were set aside and undone in place
    fresh = Recognizer(**rec.settings(), pruning=True)
    fresh._restore([e for g in rec for e in g.examples], {}, rec._next_id)
    for x in probes:
        assert rec.classify(x) == fresh.classify(x)
        assert rec.classify(x).nearest == plain_twin(rec).classify(x).nearest


def test_a_store_grows_and_removes_templates():
    rng = np.random.default_rng(3)
    seqs = [np.cumsum(rng.normal(0, 0.05, (20, 2)), 0) for _ in range(3)]
    store = TemplateStore(seqs, np.ones(3), np.array([0, 0, 1]), band=5)
    added = [store.add(np.cumsum(rng.normal(0, 0.05, (int(rng.integers(5, 40)), 2)), 0),
                       1.0, 1, 10 + i) for i in range(50)]  # fmt: skip
    assert added == list(range(3, 53))
    store.remove(0)
    with pytest.raises(KeyError):
        store.remove(0)
    x = np.cumsum(rng.normal(0, 0.05, (25, 2)), 0)
    result = store.search(x, 5, per_slot=True, parallel=False)
    assert result.states[0] == 5  # REMOVED
    live = [k for k in range(store.count) if k != 0]
    full = store.distances(x, 5)
    assert np.isinf(full[0])
    _, j = result.best(store.slots, 1)
    assert j == min(full[q] for q in live if store.slots[q] == 1)


@settings(max_examples=300, deadline=None)
@given(
    x=arrays(
        np.float64,
        st.tuples(st.integers(1, 60), st.integers(1, 3)),
        elements=st.floats(-5, 5, allow_nan=False),
    ),
    m=st.integers(1, 60),
    band=st.sampled_from([-1, 0, 1, 2, 5, 15]),
)
def test_the_input_boxes_equal_a_scan_of_each_band_column(x, m, band):
    """The sparse-table envelope (two look-ups per column) gives exactly the min and max
    of the input over every band column, as a scan of its rows does."""
    from gesturebot.recognition.kernels import prepare

    index, lower, upper, col_lo, col_hi, ok, _, _, _ = prepare(x, np.array([m]), band, 1 << 40)
    e = index[m]
    n = len(x)
    for j in range(m):
        lo, hi = band_columns(j, n, m, band)
        if lo > hi:
            assert not ok[e]
            return
        assert (col_lo[e, j], col_hi[e, j]) == (lo, hi)
        assert np.array_equal(lower[e, :, j], x[lo : hi + 1].min(axis=0))
        assert np.array_equal(upper[e, :, j], x[lo : hi + 1].max(axis=0))
    assert ok[e]


@pytest.mark.parametrize("examples", [1, 3])
def test_a_library_of_many_gestures_gives_the_plain_answers_and_costs(examples):
    """Hundreds of gestures (the grouped kernel and the lazy nearest mapping, the rule's
    one-pass minimum): the same decision, nearest example and costs as the plain path,
    including ties between gestures."""
    rng = np.random.default_rng(40 + examples)
    rec = Recognizer(pruning=True, max_examples=examples)
    seqs = []
    for g in range(150):
        for e in range(examples):
            seq = np.cumsum(rng.normal(0, 0.05, size=(int(rng.integers(30, 101)), 6)), axis=0)
            if g % 50 == 7 and e == 0:  # a duplicate of another gesture: a tie
                seq = seqs[0].copy()
            (rec.teach if e == 0 else rec.learn)(f"g{g}", seq)
            seqs.append(seq)
    twin = plain_twin(rec)
    queries = [s + rng.normal(0, 0.01, size=s.shape) for s in seqs[:: 7 * examples]]
    queries += [seqs[0], np.cumsum(rng.normal(0, 0.05, size=(80, 6)), axis=0)]
    for x in queries:
        for exact_costs in (False, True):
            rec._exact_costs = exact_costs
            a, b = rec.classify(x), twin.classify(x)
            assert (a.label, a.candidate, a.nearest, a.cost, a.distance) == (
                b.label, b.candidate, b.nearest, b.cost, b.distance,
            )  # fmt: skip
            assert list(a.costs) == list(b.costs)
            for label, cost in a.costs.items():
                if label in a.exact:
                    assert cost == b.costs[label]
                else:
                    assert a.cost <= cost <= b.costs[label]
            assert len(a.exact) == (len(rec.gestures) if exact_costs else 1)
    assert twin.classify(seqs[0]).candidate == "g0"  # ties go to the gesture taught first


@pytest.mark.parametrize("storage", ["float64", "float32"])
def test_the_warmups_stand_ins_have_the_types_of_the_arrays_a_search_passes(storage):
    """The process that compiles the search's inner loop types it from numpy stand-ins for
    ``prepare``'s and ``outputs``' arrays (so as not to compile those twice): a stand-in
    of another type would compile a loop no search uses, and the first real search would
    compile again."""
    import numba as nb

    from gesturebot.recognition.engine import _warm_args

    real, stand = _warm_args(storage), _warm_args(storage, stand_ins=True)
    for a, b in zip(real[2] + real[3], stand[2] + stand[3], strict=True):
        assert nb.typeof(a) == nb.typeof(b)


def test_the_band_geometry_kept_per_input_length_follows_new_template_lengths():
    """A store keeps the band's geometry per input length between searches; a template
    of a length not seen before (or the last of one, removed) must not be searched with
    the old geometry: every search equals a store built afresh, exact J and states."""
    rng = np.random.default_rng(3)

    def walk(n):
        return np.cumsum(rng.normal(0, 0.05, (n, 6)), axis=0)

    seqs = [walk(int(n)) for n in rng.integers(20, 40, 30)]
    slots = list(np.arange(30) % 5)
    store = TemplateStore(seqs, np.ones(30), np.array(slots), band=5)
    queries = [walk(n) for n in (30, 31, 30, 45, 30)]

    def same_as_fresh(q):
        got = store.search(q, 5, per_slot=True)
        live = [k for k in range(store.count) if store.live[k]]
        fresh = TemplateStore([seqs[k] for k in live], store.thresholds[live],
                              store.slots[live], band=5).search(q, 5, per_slot=True)  # fmt: skip
        exact = got.states[live] == EXACT
        assert np.array_equal(exact, fresh.states == EXACT)
        assert np.array_equal(got.costs[live][exact], fresh.costs[fresh.states == EXACT])
        assert np.array_equal(got.bounds[live], fresh.bounds)

    for q in queries:
        same_as_fresh(q)
    for n in (55, 12, 33):  # two new lengths, and one present already
        seqs.append(walk(n))
        store.add(seqs[-1], 1.0, len(seqs) % 5, len(seqs))
        for q in queries:
            same_as_fresh(q)
    store.remove(store.count - 3)  # the only template of 55 frames
    for q in queries:
        same_as_fresh(q)
