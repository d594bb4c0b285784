"""The paper's DTW and Jackknife together: the ``paper_jackknife`` features and rule.

What a user relies on: the features are the paper's six columns and Jackknife's 42 at the
same samples; a gesture ranks by exactly the least paper J × Jackknife score over the
lowest one of its examples, and costs the paper's J (its examples' least), so a gesture the
paper's method would accept is accepted whenever it is chosen; of two gestures the hands
alone cannot tell apart, the one whose whole body moves as the input's does wins; the rule
persists with a library and refuses features of another shape with a clear error.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gesturebot.recognition import GestureLibrary, Recognizer
from gesturebot.recognition.dtw import dtw_distance
from gesturebot.recognition.jackknife import PAPER_COLUMNS, prepare, scores
from gesturebot.recognition.thresholds import threshold
from gesturebot.sensing.features import features

from .test_importers import take

RULE = {"features": "paper_jackknife", "rule": "paper_jackknife"}


def body(n: int, hands: int, legs: int, rng=None) -> np.ndarray:
    """A 48-column take: the paper's hands (a shape ``hands``, 0.2 m) and 14 joints whose
    motion is the shape ``legs`` (0.3 m), optionally noisy."""
    t = np.linspace(0.0, 2 * np.pi, n)
    shapes = [np.stack([np.cos(t), np.sin(t), 0 * t], 1),
              np.stack([t / 3, np.sin(2 * t), 0 * t], 1),
              np.stack([0 * t, np.abs(np.sin(t)), t / 3], 1)]  # fmt: skip
    h = 0.2 * np.concatenate([shapes[hands], shapes[(hands + 1) % 3]], axis=1)
    joints = 0.3 * np.tile(shapes[legs], (1, 14)) * np.repeat(np.linspace(0.2, 1, 14), 3)
    x = np.concatenate([h, joints], axis=1)
    return x if rng is None else x + rng.normal(0.0, 0.005, x.shape)


def test_the_features_are_the_papers_then_jackknifes_at_the_same_samples():
    frames = take(60, seed=3)
    both = features(frames, "paper_jackknife")
    assert both.shape[1] == PAPER_COLUMNS + 42
    assert np.array_equal(both[:, :PAPER_COLUMNS], features(frames, "paper"))
    assert np.array_equal(both[:, PAPER_COLUMNS:], features(frames, "jackknife"))


def test_gestures_rank_by_paper_j_times_jackknife_ratio_and_cost_the_papers_j():
    rng = np.random.default_rng(0)
    rec = Recognizer(**RULE, max_examples=3)
    demos = {"a": body(30, 0, 0), "b": body(34, 1, 1), "c": body(28, 2, 2)}
    for label, x in demos.items():
        rec.teach(label, x)
    rec.learn("a", body(32, 0, 0, rng))
    probe = body(31, 0, 0, rng)
    r = rec.classify(probe)
    stored = [(g, e.sequence) for g in rec.gestures for e in rec.examples(g)]
    p = prepare(probe[:, PAPER_COLUMNS:])
    s = np.array([scores(p, *(np.stack([a]) for a in (q.vectors, q.abs_length, q.extent)))[0]
                  for q in (prepare(x[:, PAPER_COLUMNS:]) for _, x in stored)])  # fmt: skip
    ratio = (s + 1e-6) / (s.min() + 1e-6)
    rank: dict[str, float] = {}  # gesture -> least J × ratio of its examples
    cost: dict[str, float] = {}  # gesture -> least J of its examples (the paper's)
    for (g, x), f in zip(stored, ratio, strict=True):
        j = dtw_distance(probe[:, :PAPER_COLUMNS], x[:, :PAPER_COLUMNS], 10)
        j = j / threshold(x[:, :PAPER_COLUMNS])
        rank[g] = min(rank.get(g, math.inf), j * f)
        cost[g] = min(cost.get(g, math.inf), j)
    assert set(r.costs) == set(cost)
    for g, j in cost.items():
        assert math.isclose(r.costs[g], j, rel_tol=1e-9)
    assert r.label == min(rank, key=rank.get) == "a" and r.accepted and r.cost < 1
    assert math.isclose(r.cost, r.distance / r.threshold, rel_tol=1e-12)


def test_of_two_gestures_the_hands_cannot_tell_apart_the_bodys_motion_decides():
    rng = np.random.default_rng(1)
    paper = Recognizer(max_examples=1)
    fused = Recognizer(**RULE, max_examples=1)
    a, b = body(30, 0, 0), body(30, 0, 2)  # the same hands, the body moving otherwise
    for rec, cols in ((paper, slice(0, PAPER_COLUMNS)), (fused, slice(None))):
        rec.teach("a", a[:, cols])
        rec.teach("b", b[:, cols])
    for truth, legs in (("a", 0), ("b", 2)):
        probe = body(33, 0, legs, rng)
        by_hands = paper.classify(probe[:, :PAPER_COLUMNS])
        assert math.isclose(by_hands.costs["a"], by_hands.costs["b"], rel_tol=0.05)
        r = fused.classify(probe)
        assert r.label == truth and r.accepted
        assert math.isclose(r.costs["a"], r.costs["b"], rel_tol=0.05)  # J: the hands' alone


def test_the_papers_threshold_rejects_and_the_rule_persists(tmp_path):
    rng = np.random.default_rng(2)
    rec = Recognizer(**RULE, count_correction=0.2, learn_margin=0.9)
    rec.teach("a", body(30, 0, 0))
    rec.teach("b", body(30, 1, 1))
    far = body(30, 2, 2) * 4.0  # hands far from both, moving otherwise
    assert rec.classify(far).label is None
    r = rec.recognize(body(31, 1, 1, rng))
    assert r.label == "b" and r.learned is not None
    with GestureLibrary.open(tmp_path / "lib.sqlite") as lib:
        lib.save(rec)
        again = lib.load()
    assert again.settings() == rec.settings()
    assert again.settings()["rule_params"] == {"bound": 1.0, "points": 16, "direction_band": 2}
    probe = body(29, 0, 0, rng)
    x, y = rec.classify(probe), again.classify(probe)
    assert x.label == y.label == "a" and dict(x.costs) == dict(y.costs)


def test_features_of_another_shape_are_refused_by_name():
    rec = Recognizer(**RULE)
    rec.teach("a", body(30, 0, 0)[:, :PAPER_COLUMNS])  # the paper's six columns only
    with pytest.raises(ValueError, match="paper_jackknife features"):
        rec.classify(body(30, 0, 0)[:, :PAPER_COLUMNS])
    for bad in ({"bound": 0}, {"points": 2}, {"direction_band": -1}):
        with pytest.raises(ValueError):
            Recognizer(rule="paper_jackknife", rule_params=bad)


def test_the_margin_and_the_count_correction_act_on_the_papers_j():
    rng = np.random.default_rng(3)
    a, b = body(30, 0, 0), body(30, 0, 2)  # the same hands: J alone cannot separate them
    probe = body(32, 0, 2, rng)
    learned = {}
    for m in (None, 0.9):
        rec = Recognizer(**RULE, learn_margin=m)
        rec.teach("a", a)
        rec.teach("b", b)
        r = rec.recognize(probe)
        assert r.label == "b"  # the body's motion chose it
        learned[m] = r.learned is not None
    # won by Jackknife's ratio alone, not by a clear J: acted on, learned only without a margin
    assert learned == {None: True, 0.9: False}
    plain, corrected = Recognizer(**RULE), Recognizer(**RULE, count_correction=0.3)
    more = [body(31, 0, 0, rng) for _ in range(3)]
    for rec in (plain, corrected):
        rec.teach("a", a)
        rec.teach("c", body(30, 1, 1))
        for x in more:
            rec.learn("a", x)
    x = body(33, 1, 1, rng)
    p, c = plain.classify(x), corrected.classify(x)
    for g, j in p.costs.items():
        n = len(plain.examples(g))
        assert math.isclose(c.costs[g], j * (1 + 0.3 * math.log(n)), rel_tol=1e-12)
    assert p.label == c.label == "c"


def test_an_example_whose_frames_change_under_the_same_id_is_prepared_again():
    """A library replaced whole by another process may reuse ids for other frames: both
    indexes of rules with their own matcher match against the frames held now."""
    from types import SimpleNamespace

    from gesturebot.recognition.jackknife import FusedIndex, JackknifeIndex

    a, b = body(30, 0, 0), body(30, 1, 1)
    before = {"g": [SimpleNamespace(id=0, sequence=a)], "h": [SimpleNamespace(id=1, sequence=b)]}
    after = {"g": [SimpleNamespace(id=0, sequence=b)], "h": [SimpleNamespace(id=1, sequence=a)]}
    fused = FusedIndex(band=10, slope=0.47, offset=11.0)
    peer = JackknifeIndex()
    for index, cols in ((fused, slice(None)), (peer, slice(PAPER_COLUMNS, None))):
        for version, memory in enumerate((before, after)):
            index.sync({g: [SimpleNamespace(id=e.id, sequence=e.sequence[:, cols])
                            for e in exs] for g, exs in memory.items()}, version)  # fmt: skip
            found = index.search(a[:, cols])
            nearest = min(found, key=lambda g: found[g][0] / found[g][3])
            assert nearest == ("g" if version == 0 else "h")


# -- the peer's check (rule parameter peer) ------------------------------------------------


def test_with_the_peers_check_every_input_the_peer_accepts_is_answered_as_the_peer_answers():
    """``paper_jackknife:peer=1`` holds the peer (Jackknife trained as published, on the
    same 42 columns) beside the fused ranking: each probe the peer alone accepts is
    accepted with the peer's answer; every other acceptance is a gesture both matchers put
    first, with its paper J below the bound."""
    from gesturebot.recognition.jackknife import FusedScore

    rng = np.random.default_rng(4)
    checked = Recognizer(**RULE, rule_params={"peer": True}, max_examples=1)
    peer = Recognizer(features="jackknife", rule="jackknife", max_examples=1)
    demos = {"a": body(30, 0, 0), "b": body(34, 1, 1), "c": body(28, 2, 2), "d": body(32, 0, 1)}
    for label, x in demos.items():
        checked.teach(label, x)
        peer.teach(label, x[:, PAPER_COLUMNS:])

    def probe(noise: float, hands: float = 1.0) -> np.ndarray:
        x = body(30, 0, 0).copy()
        x[:, :PAPER_COLUMNS] *= hands
        x[:, PAPER_COLUMNS:] += rng.normal(0.0, noise, x[:, PAPER_COLUMNS:].shape)
        return x

    outcomes = []
    for x in (probe(0.02), probe(0.02, hands=4.0), probe(0.08), probe(0.08, hands=4.0)):
        mine, theirs = checked.classify(x), peer.classify(x[:, PAPER_COLUMNS:])
        if theirs.accepted:
            assert (mine.accepted, mine.label) == (True, theirs.label)
            outcomes.append("peer")
        elif mine.accepted:
            assert mine.label == theirs.candidate and mine.cost < 1.0
            outcomes.append("both first")
        else:
            assert mine.cost >= 1.0 or mine.candidate != theirs.candidate
            outcomes.append("rejected")
    # the peer's answer stands even where the hands are far (Jackknife sees directions);
    # with the body too noisy for the peer, the hands decide, as the paper's rule would
    assert outcomes == ["peer", "peer", "both first", "rejected"]
    rule = checked.settings()["rule_params"]
    assert rule["peer"] is True
    decision = checked._rule.decide(
        {"a": 0.5, "b": 0.9}, {"a": FusedScore(1.0, 5.0, 2.0), "b": FusedScore(1.2, 1.0, 0.5)}
    )
    assert (decision.candidate, decision.accepted) == ("b", True)  # the peer's answer
    decision = checked._rule.decide(
        {"a": 0.5, "b": 0.9}, {"a": FusedScore(1.0, 5.0, 2.0), "b": FusedScore(1.2, 1.0, 1.5)}
    )
    assert not decision.accepted and "peer's nearest is 'b'" in decision.reason


def test_the_peers_check_persists_and_is_written_on_a_command_line(tmp_path):
    from gesturebot.recognition.configs import config_from_text

    _, settings = config_from_text("recommended:rule=paper_jackknife:peer=1")
    assert settings["rule"] == "paper_jackknife" and settings["rule_params"]["peer"] is True
    assert settings["count_correction"] == 0.2  # the rest of recommended kept
    with pytest.raises(ValueError, match="peer must be true or false"):
        Recognizer(**RULE, rule_params={"peer": "yes"})
    rec = Recognizer(**RULE, rule_params={"peer": True})
    rec.teach("a", body(30, 0, 0))
    with GestureLibrary.open(tmp_path / "lib.gbl") as lib:
        lib.save(rec)
        again = lib.load()
    assert again.settings() == rec.settings() and again.settings()["rule_params"]["peer"]
