"""The cue oracle of ``gesturebot evaluate``: what a rejection that sees many cues reaches.

What a user relies on: the cues describe how an input differs from its nearest example
(zero where they do not differ), the logistic regression is the penalised optimum, every
person is scored by a model that never saw them, and a cue that separates commands from
negatives lifts the oracle far above J's own cut-off.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gesturebot.experiments.cueoracle import (
    cue_oracle,
    fit_logistic,
    sequence_cues,
    tradeoff,
    trial_cues,
)
from gesturebot.experiments.evaluate import (
    Config,
    evaluate_takes,
    operating_point,
    report_markdown,
)
from gesturebot.recognition import configuration
from gesturebot.sensing.takefolder import load_takes

from .test_evaluate import TAKES, folder  # noqa: F401  (the fixture)


def _line(n: int, length: float, start=(0.0, 0.0, 0.0)) -> np.ndarray:
    """One joint moving ``length`` m along x in ``n`` samples, and one still."""
    t = np.linspace(0.0, 1.0, n)[:, None]
    moving = np.asarray(start) + t * np.array([length, 0.0, 0.0])
    return np.hstack([moving, np.zeros((n, 3)) + 0.1])


def test_cues_are_zero_where_the_input_is_its_example_and_measure_what_differs():
    e = _line(20, 0.4)
    c = sequence_cues(e, e)
    assert c.shape == (1 + 6 * 2,)
    assert np.allclose(c[:11], 0.0)  # length, path, extent, centroid, first, last: same
    assert c[11] == pytest.approx(math.log(0.4 + 0.02)) and c[12] == pytest.approx(
        math.log(0.02)
    )  # the example's own movement: the first joint moves, not the second
    # half as long, twice the path, shifted 0.1 m up
    q = _line(10, 0.8, start=(0.0, 0.0, 0.1))
    c = sequence_cues(q, e)
    assert c[0] == pytest.approx(math.log(10 / 20))
    assert c[1] == pytest.approx(math.log(0.82 / 0.42)) and c[2] == pytest.approx(0.0)
    assert c[3] == pytest.approx(math.log(0.82 / 0.42))  # extent, the moving joint
    assert c[5] == pytest.approx(math.hypot(0.2, 0.1))  # centroids 0.2 m along, 0.1 up
    assert c[7] == pytest.approx(0.1) and c[9] == pytest.approx(math.hypot(0.4, 0.1))
    with pytest.raises(ValueError, match="same J"):
        sequence_cues(q[:, :3], e)
    with pytest.raises(ValueError, match="at least one frame"):
        sequence_cues(q[:0], e)


def test_trial_cues_carry_j_and_the_margin_against_every_other_gesture():
    e = _line(12, 0.3)
    costs = {"a": 0.5, "b": 1.0, "c": 0.8, "d": math.inf}
    cues = trial_cues(e, e, "a", 0.5, costs)
    assert cues[:2] == [0.5, pytest.approx(math.log(0.8 / 0.5))]  # the lowest other, c
    assert cues[2:] == sequence_cues(e, e).tolist()
    # a rule that chose a gesture that is not the lowest J: the margin is negative
    assert trial_cues(e, e, "b", 1.0, costs)[1] == pytest.approx(math.log(0.5 / 1.0))
    assert trial_cues(e, e, "a", 0.5, {"a": 0.5})[1] == 5.0  # no other gesture: capped
    assert trial_cues(e, e, "a", 0.5, {"a": 0.5, "b": 0.0})[1] == -5.0  # no log(0)
    assert trial_cues(e, e, "a", 0.0, {"a": 0.0, "b": 0.0})[1] == 5.0
    assert trial_cues(e, e, "a", 1e-300, {"a": 1e-300, "b": 1e300})[1] == 5.0  # clipped
    assert trial_cues(e, e, "a", math.inf, {"a": math.inf}) is None


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), l2=st.floats(0.1, 10.0))
def test_the_logistic_fit_is_the_penalised_optimum(seed, l2):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(80, 3)) * np.array([1.0, 5.0, 0.1])
    y = (x[:, 0] + rng.normal(size=80) > 0).astype(float)
    mean, scale, w = fit_logistic(x, y, l2=l2)
    z = np.hstack([(x - mean) / scale, np.ones((80, 1))])
    p = 1 / (1 + np.exp(-(z @ w)))
    grad = z.T @ (p - y) + np.r_[np.full(3, l2), 0.0] * w
    assert np.max(np.abs(grad)) < 1e-6  # the gradient of the penalised loss vanishes
    assert w[0] > 0 and abs(w[0]) > abs(w[1])  # the cue that tells is weighted most
    with pytest.raises(ValueError, match="must be"):
        fit_logistic(x, y[:-1])


def _trials(rng, persons, flip=()):
    """Commands (right) and negatives of each person with the same J, told apart only by
    a second cue: positive for commands, negative for negatives — reversed for the
    persons in ``flip``."""
    out = []
    for p in persons:
        sign = -1.0 if p in flip else 1.0
        for k in range(40):
            negative = k >= 30
            j = rng.uniform(0.2, 1.0)
            tell = sign * (-2.0 if negative else 2.0) + rng.normal(scale=0.3)
            out.append({"person": p, "negative": negative, "truth": "n" if negative else "a",
                        "candidate": "a", "cost": j, "cues": [j, tell]})  # fmt: skip
    return out


def test_a_cue_that_separates_lifts_the_oracle_far_above_js_cut_off():
    rng = np.random.default_rng(0)
    trials = _trials(rng, ["p1", "p2", "p3", "p4", "p5"])
    b = cue_oracle(trials)
    o = operating_point(trials)
    assert b["cues"] == 2 and b["folds"] == 5
    assert b["tp_rate"] == 1.0 and b["negatives_accepted"] <= b["negatives_allowed"] == 1
    assert o["tp_rate"] < 0.2  # J alone: commands and negatives alike
    assert b["negatives_at_keep"] == {"n": [0, 50]}  # keeping 95 %: no negative gets in
    # nothing to tell them apart: the oracle is no better than chance at the same rate
    for t in trials:
        t["cues"] = [t["cost"], rng.normal()]
    blind = cue_oracle(trials)
    assert blind["tp_rate"] < 0.3
    assert blind["negatives_at_keep"]["n"][0] > 25  # most get in beside 95 % of commands


def test_each_person_is_scored_by_a_model_that_never_saw_them():
    rng = np.random.default_rng(1)
    persons = ["p1", "p2", "p3", "p4"]
    # each person's commands and negatives differ only in a cue of their own (noise in
    # everyone else's trials): a model that had seen the person would keep their commands;
    # one that never did cannot tell them from their negatives
    trials = []
    for i, p in enumerate(persons):
        for k in range(40):
            negative = k >= 30
            cues = list(rng.normal(scale=0.5, size=len(persons)))
            cues[i] = (-2.0 if negative else 2.0) + rng.normal(scale=0.3)
            trials.append({"person": p, "negative": negative, "truth": "n" if negative else "a",
                           "candidate": "a", "cost": 0.5, "cues": [0.5, *cues]})  # fmt: skip
    b = cue_oracle(trials)
    assert b["folds"] == 4
    assert b["tp_rate"] < 0.3
    # the same model fitted on everyone (what leaking the person in would give) orders
    # nearly every command above every negative
    x = np.array([t["cues"] for t in trials])
    is_neg = np.array([t["negative"] for t in trials])
    mean, scale, w = fit_logistic(x, (~is_neg).astype(float))
    seen = ((x - mean) / scale) @ w[:-1]
    auc = (seen[~is_neg][:, None] > seen[is_neg][None, :]).mean()
    assert auc > 0.9
    assert cue_oracle(trials[:40]) is None  # one person: nobody else to learn from
    assert cue_oracle([t for t in trials if not t["negative"]]) is None  # no negatives


def test_evaluate_reports_the_oracle_beside_js_cut_off_and_keeps_the_cues_out(folder):  # noqa: F811
    takes, _ = load_takes(folder)
    configs = [Config(n, configuration(n)) for n in ("paper", "recommended")]
    rep = evaluate_takes(takes, configs, ["one-shot", "stream"])
    oracled = {
        (r["config"], r["protocol"]) for r in rep["results"] if r["summary"].get("cue_oracle")
    }
    assert oracled == {(c.name, p) for c in configs for p in ("one-shot", "stream, no learning")}
    assert not any("cues" in t for r in rep["results"] for t in r["trials"])
    text = report_markdown(rep)
    assert "## A rejection that sees many cues" in text
    # the paper's features are the two hands: 2 + 1 + 6 × 2 cues
    assert "| paper | one-shot | 15 (" in text
    assert "| configuration | protocol | still |" in text  # the look-alikes' table


def test_with_j_for_its_score_the_oracle_counts_as_js_cut_off_does(monkeypatch):
    """The cut, the commands taken for another, the cut with none, unusable trials and
    ties: with the fitted model replaced by a score of −J, :func:`cue_oracle` gives what
    :func:`operating_point` gives for J."""
    import gesturebot.experiments.cueoracle as cb

    monkeypatch.setattr(cb, "fit_logistic", lambda x, y, l2=1.0: (np.zeros(x.shape[1]),
                        np.ones(x.shape[1]), np.r_[-1.0, np.zeros(x.shape[1])]))  # fmt: skip
    rng = np.random.default_rng(3)
    trials = []
    for p in ("p1", "p2", "p3"):
        for k in range(60):
            negative = k >= 45
            truth = "n" if negative else "ab"[k % 2]
            candidate = truth if (negative or k % 7) else "ba"["ab".index(truth)]
            j = round(float(rng.uniform(0.1, 1.5)), 1)  # ties, on purpose
            t = {"person": p, "negative": negative, "truth": truth, "candidate": candidate,
                 "cost": j, "cues": [j, 0.0]}  # fmt: skip
            if k in (5, 50):  # unusable: no candidate, no cues
                t.update(candidate=None, cost=None, cues=None)
            trials.append(t)
    for rate in (0.02, 0.05, 0.2):
        b, o = cue_oracle(trials, negatives_rate=rate, l2s=(1.0,)), operating_point(trials, rate)
        assert (b["tp"], b["fp"], b["tp_zero_fp"], b["negatives_allowed"]) == (
            o["tp"], o["fp"], o["tp_zero_fp"], o["negatives_allowed"])  # fmt: skip
        assert b["tp_rate"] == o["tp_rate"]  # over every command, the unusable included
    at = cue_oracle(trials, l2s=(1.0,))["negatives_at_keep"]
    assert at["n"][1] == 3 * 15  # every negative, the unusable included
    right = sorted(
        -t["cost"]
        for t in trials
        if t["cues"] and not t["negative"] and t["candidate"] == t["truth"]
    )
    cut = right[math.floor(0.05 * len(right))]
    assert at["n"][0] == sum(1 for t in trials if t["negative"] and t["cues"]
                             and -t["cost"] >= cut)  # fmt: skip


def test_the_cues_of_a_ceiling_trial_describe_its_nearest_stored_example(folder):  # noqa: F811
    from gesturebot.experiments.evaluate import _features, run_protocol

    takes, _ = load_takes(folder)
    config = Config("paper", configuration("paper"))
    trials = run_protocol("ceiling", config, takes)
    cache: dict = {}
    indices = set()
    for person in ("p1", "p2"):
        by: dict = {}
        for t in takes:
            if t.person == person and not t.label.startswith("negative"):
                by.setdefault(t.label, []).append(t)
        for k in range(1, TAKES):
            # the ceiling's library for the k-th showing: the demonstration and every other
            # command of each gesture
            rec = config.recognizer(max_examples=TAKES)
            for label, ts in by.items():
                rec.teach(label, _features(ts[0], "paper", cache))
                for j, t in enumerate(ts[1:], start=1):
                    if j != k:
                        rec.learn(label, _features(t, "paper", cache))
            for t in trials:
                if t["person"] != person or t["kth"] != k or t["negative"]:
                    continue
                take = next(x for ts in by.values() for x in ts if x.source == t["source"])
                seq = _features(take, "paper", cache)
                r = rec.classify(seq)
                example = next(e for e in rec.examples(r.nearest.label)
                               if e.id == r.nearest.example_id).sequence  # fmt: skip
                assert r.nearest.label == t["candidate"]
                assert t["cues"] == trial_cues(seq, example, r.candidate, r.cost, r.costs)
                indices.add(r.nearest.index)
    assert indices == {0, 1}  # the demonstration nearest for some, a later take for others


def test_the_trade_off_runs_from_the_strictest_cut_to_none_through_the_operating_point():
    rng = np.random.default_rng(4)
    trials = _trials(rng, ["p1", "p2", "p3", "p4", "p5"])
    for t in trials[::9]:
        t["candidate"] = "b" if not t["negative"] else t["candidate"]  # some wrong nearest
    trials[3].update(candidate=None, cues=None, cost=None)  # unusable
    b = cue_oracle(trials, l2s=(1.0,))
    for curve in (b["curve"], b["curve_j"]):
        xs, ys = zip(*curve, strict=True)
        assert xs[0] == 0.0 and list(xs) == sorted(xs) and list(ys) == sorted(ys)
        right = sum(not t["negative"] and t["candidate"] == t["truth"] for t in trials)
        assert curve[-1] == [1.0, right / sum(not t["negative"] for t in trials)]
    # where the curve has let in the allowed negatives, its true positives are the oracle's
    allowed = b["negatives_allowed"] / sum(t["negative"] for t in trials)
    assert max(y for x, y in b["curve"] if x <= allowed) == b["tp_rate"]
    o = operating_point(trials)
    assert max(y for x, y in b["curve_j"] if x <= allowed) == o["tp_rate"]
    assert tradeoff(trials, [], np.array([])) == [[0.0, 0.0]]


def test_the_oracle_keeps_the_penalty_with_the_most_true_positives(monkeypatch):
    """Each penalty of ``l2s`` is its own oracle; the one keeping the most true positives
    at the allowed negatives is kept (the first of equals), with every penalty's count."""
    import gesturebot.experiments.cueoracle as co

    real = co.fit_logistic

    def fit(x, y, l2=1.0):  # λ = 10 reads the cue that tells; every other reads noise
        mean, scale, w = real(x, y, l2=1.0)
        if l2 != 10.0:
            w = np.r_[0.0, 0.0, 1.0, 0.0]
        return mean, scale, w

    monkeypatch.setattr(co, "fit_logistic", fit)
    rng = np.random.default_rng(5)
    trials = _trials(rng, ["p1", "p2", "p3", "p4", "p5"])
    for t in trials:
        t["cues"] = [*t["cues"], float(rng.normal())]
    b = cue_oracle(trials, l2s=(0.1, 10.0, 100.0))
    assert b["l2"] == 10.0 and b["tp_rate"] == 1.0
    for lam in (0.1, 10.0, 100.0):
        alone = cue_oracle(trials, l2s=(lam,))
        assert b["tp_by_l2"][str(lam)] == alone["tp"]
    assert b["negatives_accepted"] == b["negatives_allowed"] == 1  # 2 % of 50
    # equals: the first is kept
    tie = cue_oracle(trials, l2s=(0.1, 100.0))
    assert tie["tp_by_l2"]["0.1"] == tie["tp_by_l2"]["100.0"] and tie["l2"] == 0.1


def test_the_negatives_kept_beside_the_right_commands_are_counted_at_their_cut():
    from gesturebot.experiments.cueoracle import score_point

    # 41 right commands scored 0, 1, …, 40 and negatives 0.5, 1.5, …: keeping 95 % of the
    # commands cuts at the 3rd lowest (index floor(0.05 · 41) = 2, score 2)
    cmds = [{"person": "p", "negative": False, "truth": "a", "candidate": "a"}] * 41
    negs = [{"person": "p", "negative": True, "truth": "negative_x", "candidate": "a"}] * 10
    scores = np.r_[np.arange(41.0), np.arange(10.0) + 0.5]
    out = score_point(cmds + negs, cmds + negs, scores, keep=0.95)
    assert out["negatives_at_keep"] == {"negative_x": [8, 10]}  # 2.5 … 9.5
    assert score_point(cmds + negs, cmds + negs, scores, keep=1.0)["negatives_at_keep"] == {
        "negative_x": [10, 10]}  # fmt: skip
