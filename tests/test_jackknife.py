"""The peer, Jackknife (Taranta et al., CHI 2017), as implemented from its paper — and the
count correction that makes online learning help.

Properties a user relies on: Jackknife's score does not see the speed, size or place of a
gesture (it compares directions along the path); its DTW is an exact least-cost path; its
threshold is the F1-best one; as a rule of the recogniser it decides, persists and replays
like any other. The count correction multiplies each gesture's J by exactly
1 + c·ln(examples), changes nothing at c = 0, and is computed exactly whichever search runs.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gesturebot.recognition import GestureLibrary, Recognizer, configuration
from gesturebot.recognition.jackknife import (
    batch_dtw,
    best_threshold,
    direction_vectors,
    prepare,
    resample_path,
    scores,
)


def path(n: int, kind: int, rng=None) -> np.ndarray:
    t = np.linspace(0.0, 2 * np.pi, n)
    shapes = [np.stack([np.cos(t), np.sin(t), 0 * t], 1),
              np.stack([t, np.sin(2 * t), 0 * t], 1),
              np.stack([0 * t, np.abs(np.sin(t)), t / 3], 1)]  # fmt: skip
    x = np.concatenate([shapes[kind], 0.3 * shapes[(kind + 1) % 3]], axis=1)
    return x if rng is None else x + rng.normal(0, 0.01, x.shape)


def test_resampling_spaces_points_evenly_along_the_path():
    x = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 3.0]])  # length 4
    p = resample_path(x, 5)
    assert np.allclose(p, [[0, 0], [1, 0], [1, 1], [1, 2], [1, 3]])
    assert np.allclose(np.linalg.norm(direction_vectors(p), axis=1), 1.0)
    assert np.all(resample_path(np.zeros((4, 3)), 16) == 0.0)  # a still take: no NaN


def _dp(cost: np.ndarray, band: int) -> float:
    n, m = cost.shape
    acc = np.full((n + 1, m + 1), np.inf)
    acc[0, 0] = 0.0
    for i in range(n):
        for j in range(m):
            if abs(j - i * (m - 1) / (n - 1)) <= band + 1e-9:
                acc[i + 1, j + 1] = cost[i, j] + min(acc[i, j], acc[i, j + 1], acc[i + 1, j])
    return float(acc[n, m])


@given(st.integers(2, 9), st.integers(2, 9), st.integers(0, 4), st.integers(0, 2**31 - 1))
@settings(max_examples=60, deadline=None)
def test_the_batch_dtw_is_the_least_cost_path_in_the_band(n, m, band, seed):
    cost = np.random.default_rng(seed).uniform(0, 2, (3, n, m))
    got = batch_dtw(cost, band)
    for k in range(3):
        want = _dp(cost[k], band)
        assert (math.isinf(want) and math.isinf(got[k])) or math.isclose(got[k], want)


@given(st.floats(0.3, 3.0), st.floats(-2, 2), st.integers(20, 90), st.integers(0, 2))
@settings(max_examples=40, deadline=None)
def test_the_score_does_not_see_the_size_place_or_speed_of_a_take(scale, shift, n, kind):
    template = prepare(path(60, kind))
    moved = prepare(scale * path(n, kind) + shift)
    s = scores(moved, template.vectors[None], template.abs_length[None], template.extent[None])
    assert s[0] < 0.05  # the same path: DTW over matching directions, factors 1


def test_the_threshold_is_the_f1_best_one():
    rng = np.random.default_rng(3)
    pos, neg = rng.normal(2, 0.5, 30), rng.normal(4, 0.8, 80)
    th = best_threshold(pos, neg)

    def f1(t):
        tp, fp = np.sum(pos < t), np.sum(neg < t)
        return 2 * tp / (2 * tp + (len(pos) - tp) + fp)

    grid = np.sort(np.concatenate([pos, neg])) + 1e-9
    assert f1(th) >= max(f1(t) for t in grid) - 1e-12
    assert best_threshold(pos, []) > pos.max()


def test_as_a_rule_it_classifies_rejects_persists_and_replays(tmp_path):
    rng = np.random.default_rng(0)
    settings_ = configuration("jackknife")
    assert settings_["max_examples"] == 1 and settings_["rule"] == "jackknife"
    rec = Recognizer(**{**settings_, "features": "paper"})
    for k in range(3):
        rec.teach(f"g{k}", path(50, k, rng))
    results = [rec.recognize(path(40 + 5 * k, k, rng)) for k in range(3)]
    assert [r.label for r in results] == ["g0", "g1", "g2"]
    assert all(r.cost < 1 and math.isclose(r.cost, r.distance / r.threshold) for r in results)
    assert not any(r.learned for r in results)  # the peer as published does not learn
    noise = rng.normal(0, 1.0, (40, 6))
    assert rec.recognize(noise).label is None
    with GestureLibrary.open(tmp_path / "lib.sqlite") as lib:
        lib.save(rec)
        again = lib.load()
    assert again.settings() == rec.settings()
    probe = path(45, 1, rng)
    a, b = rec.classify(probe), again.classify(probe)
    assert a.label == b.label and a.cost == b.cost and dict(a.costs) == dict(b.costs)


def test_it_keeps_a_threshold_per_template_in_step_with_learning():
    rng = np.random.default_rng(1)
    rec = Recognizer(features="paper", rule="jackknife", max_examples=3)
    for k in range(2):
        rec.teach(f"g{k}", path(50, k, rng))
    r = rec.recognize(path(50, 0, rng))
    assert r.label == "g0" and r.learned is not None
    assert len(rec.examples("g0")) == 2
    rec.forget("g1")
    r = rec.classify(path(50, 0, rng))
    assert set(r.costs) == {"g0"}


@pytest.mark.parametrize("pruning", [False, True])
def test_the_count_correction_multiplies_j_by_one_plus_c_ln_n_exactly(pruning):
    rng = np.random.default_rng(2)
    kw = dict(max_examples=5, pruning=pruning, exact_costs=True)
    plain, corrected = Recognizer(**kw), Recognizer(**kw, count_correction=0.3)
    learned = [path(30, 0, rng) for _ in range(3)]
    for rec in (plain, corrected):
        for k in range(3):
            rec.teach(f"g{k}", path(30, k))
        for x in learned:
            rec.learn("g0", x)
    probe = path(30, 1, rng)
    a, b = plain.classify(probe), corrected.classify(probe)
    for g, cost in a.costs.items():
        n = len(plain.examples(g))
        assert math.isclose(b.costs[g], cost * (1 + 0.3 * math.log(n)), rel_tol=1e-12)
    assert b.label == "g1"
    assert Recognizer(count_correction=0).settings() == {**Recognizer().settings(),
                                                         "count_correction": 0.0}  # fmt: skip
    for bad in (-0.1, math.nan, 11.0):
        with pytest.raises(ValueError, match="count_correction"):
            Recognizer(count_correction=bad)


def test_with_the_correction_a_gesture_that_learned_often_no_longer_draws_the_others():
    rng = np.random.default_rng(4)
    # g0 learns four noisy copies; an input between g0 and g1, a little nearer g1's one
    # demonstration than g0's, goes to g0 by chance alone without the correction
    a, b = path(30, 0), path(30, 1)
    outcomes = {}
    for c in (0.0, 0.5):
        wins = 0
        for _trial in range(20):
            rec = Recognizer(max_examples=5, count_correction=c, exact_costs=True)
            rec.teach("g0", a)
            rec.teach("g1", b)
            for _ in range(4):
                rec.learn("g0", a + rng.normal(0, 0.15, a.shape))
            probe = 0.45 * a + 0.55 * b + rng.normal(0, 0.02, a.shape)
            wins += rec.classify(probe).candidate == "g1"
        outcomes[c] = wins
    assert outcomes[0.5] > outcomes[0.0]


def test_a_library_made_before_the_count_correction_is_checked_as_the_paper_used_it():
    from gesturebot.recognition.configs import setting_differences

    old = configuration("paper")
    del old["count_correction"]  # stored by the code of before 2026-12-18
    assert setting_differences(old, {"count_correction": 0.2}) == {"count_correction": (0.0, 0.2)}
    assert setting_differences(old, configuration("paper")) == {}
