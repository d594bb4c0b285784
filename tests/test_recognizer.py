"""The recogniser, tested as the paper's claims (§III, §V.B)."""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gesturebot.recognition import (
    Decision,
    Recognizer,
    available_rules,
    dtw_distance,
    make_rule,
    register_rule,
)
from gesturebot.synthetic import PAPER_GESTURES, UserStyle, perform, random_user


def snapshot(rec: Recognizer):
    """Everything a user can read of a recogniser's memory, for before/after comparisons."""
    return [
        (g.label, [(e.id, e.source, e.accepted_cost, e.sequence.tobytes()) for e in g.examples])
        for g in rec
    ]


# ---------------------------------------------------------------- the paper's claims
def test_a_gesture_demonstrated_once_is_recognised_from_a_warped_noisy_execution():
    rng = np.random.default_rng(7)
    recognised = 0
    for _ in range(20):
        style = random_user(rng)
        for name in PAPER_GESTURES:
            rec = Recognizer()
            demo = perform(name, rng, style)
            rec.teach(name, demo)
            execution = perform(name, rng, style)
            # the execution really is warped and noisy: other length, no equal frame
            assert not np.array_equal(execution[: len(demo)], demo[: len(execution)])
            r = rec.classify(execution)
            recognised += r.accepted and r.label == name
    # the paper's novices reached 92.5 % (Table I); a fair synthetic user does better
    assert recognised / 80 >= 0.95


def test_a_faster_execution_of_the_same_path_costs_little():
    rng = np.random.default_rng(3)
    # the same circle, drawn at half and at 1.4 times the nominal speed, nothing else varies
    slow = perform("rotate_in_circle", rng, UserStyle(tempo=0.5, jitter=0.0, variability=0.0))
    fast = perform("rotate_in_circle", rng, UserStyle(tempo=1.4, jitter=0.0, variability=0.0))
    assert len(slow) > 2.5 * len(fast)
    rec = Recognizer()
    rec.teach("circle", slow)
    r = rec.classify(fast)
    per_step = np.linalg.norm(slow[:: len(slow) // len(fast)][: len(fast)] - fast, axis=1).sum()
    assert r.accepted and r.cost < 0.25
    assert r.distance < per_step / 3  # time warping is what makes it cheap


def test_a_different_gesture_is_rejected():
    """Table II: every other gesture is above the threshold of a taught one (clean takes)."""
    rng = np.random.default_rng(0)
    clean = UserStyle(jitter=0.0, variability=0.0)
    for taught_name in PAPER_GESTURES:
        rec = Recognizer()
        rec.teach(taught_name, perform(taught_name, rng, clean))
        for other in PAPER_GESTURES:
            r = rec.classify(perform(other, rng, clean))
            if other == taught_name:
                assert r.accepted and r.cost == 0.0
            else:
                assert not r.accepted and r.label is None and r.cost > 1.4


@pytest.mark.parametrize("taught_name", PAPER_GESTURES)
def test_an_untrained_gesture_is_rejected_on_average_and_mostly(taught_name):
    """Table II's reading: "even if the system was not trained on a gesture, it would not
    have misclassified" — on average; noisy users sometimes fall below (§V.B)."""
    rng = np.random.default_rng(11)
    others = [g for g in PAPER_GESTURES if g != taught_name]
    rejected = total = 0
    costs = []
    for _ in range(20):
        style = random_user(rng)
        rec = Recognizer()
        rec.teach(taught_name, perform(taught_name, rng, style))
        for other in others:
            r = rec.classify(perform(other, rng, style))
            costs.append(r.cost)
            rejected += not r.accepted
            total += 1
            if not r.accepted:
                assert r.label is None and r.candidate == taught_name
    # Table II: every inter-class average is above 1. Our synthetic users, like the
    # paper's, are occasionally below it (gestures 1 and 4 share a hand, §V.B).
    assert np.mean(costs) > 1.2
    assert rejected / total >= 0.75


def test_with_all_four_known_no_command_is_taken_for_another(taught, rng, style):
    for _ in range(8):
        for name in PAPER_GESTURES:
            r = taught.recognize(perform(name, rng, style))
            assert r.label in (name, None)


def test_an_accepted_input_is_learned_and_the_cost_falls_as_examples_accumulate():
    """Fig. 4: the average cost of the right gesture falls with the examples held."""
    rng = np.random.default_rng(2015)
    by_count: dict[int, list[float]] = {1: [], 2: [], 3: [], 4: [], 5: []}
    for _ in range(80):
        style = random_user(rng)
        name = PAPER_GESTURES[int(rng.integers(4))]
        rec = Recognizer()
        rec.teach(name, perform(name, rng, style))
        while (count := len(rec.examples(name))) <= 4:
            r = rec.recognize(perform(name, rng, style))
            by_count[count].append(r.cost)
            if r.accepted:  # learned: one more example next time
                learned = rec.examples(name)[-1]
                assert r.learned.example_id == learned.id
                assert learned.source == "learned" and learned.accepted_cost == r.cost
            else:  # a false negative teaches nothing
                assert r.learned is None and len(rec.examples(name)) == count
    means = [np.mean(by_count[c]) for c in (1, 2, 3, 4)]
    assert min(len(by_count[c]) for c in (1, 2, 3, 4)) >= 80
    # falls once a second example is there, and keeps falling or levels out (§V.B)
    assert means[1] < 0.95 * means[0]
    assert means[2] < means[1]
    assert means[3] < 1.02 * means[2]


def test_a_learned_example_lowers_the_cost_of_the_next_similar_execution(rng, style):
    rec = Recognizer()
    rec.teach("circle", perform("rotate_in_circle", rng, style, amplitude=0.8))
    wide = perform("rotate_in_circle", rng, style, amplitude=1.2)
    wider = perform("rotate_in_circle", rng, style, amplitude=1.3)
    before = rec.classify(wider).cost
    first = rec.recognize(wide)
    assert first.accepted and first.learned is not None
    after = rec.classify(wider)
    assert after.cost < before
    assert after.nearest.example_id == first.learned.example_id


def test_classify_learns_nothing_and_recognize_learn_false_neither(taught, rng, style):
    before = snapshot(taught)
    x = perform("move_left", rng, style)
    assert taught.classify(x).accepted
    assert taught.recognize(x, learn=False).learned is None
    assert snapshot(taught) == before


def test_a_rejected_input_is_never_learned(taught, rng, style):
    before = snapshot(taught)
    r = taught.recognize(np.full((30, 6), 2.0))  # hands far from anything known
    assert not r.accepted and r.learned is None
    assert snapshot(taught) == before


# ---------------------------------------------------------------- the Recognition value
def test_recognition_reports_label_costs_and_the_nearest_example(taught, rng, style):
    r = taught.classify(perform("turn_back_and_forth", rng, style))
    assert r.accepted and r.label == r.candidate == "turn_back_and_forth"
    assert list(r.costs) == list(PAPER_GESTURES)
    assert r.cost == min(r.costs.values()) == r.costs["turn_back_and_forth"]
    assert r.nearest.label == "turn_back_and_forth" and r.nearest.index == 0
    assert r.nearest.example_id == taught.examples("turn_back_and_forth")[0].id
    assert r.cost == pytest.approx(r.distance / r.threshold, rel=1e-15)
    assert "J =" in r.reason
    with pytest.raises(TypeError):
        r.costs["move_right"] = 0.0  # read-only


def test_nothing_known_gives_a_rejection_not_an_error():
    r = Recognizer().recognize(np.zeros((10, 6)))
    assert not r.accepted and r.label is None and r.candidate is None
    assert math.isinf(r.cost) and dict(r.costs) == {}
    assert "no gesture" in r.reason


# ---------------------------------------------------------------- cap and replacement
def accept_all(n: int, rec: Recognizer, label: str, rng, style, name="move_right") -> list[int]:
    """Perform gesture `name` n times; each must be accepted as `label` and learned."""
    ids = []
    for _ in range(n):
        r = rec.recognize(perform(name, rng, style))
        assert r.label == label
        assert r.accepted
        ids.append(r.learned.example_id)
    return ids


@pytest.mark.parametrize("cap", [2, 3, 5])
def test_the_cap_holds_and_the_oldest_learned_example_makes_room(cap, rng, style):
    rec = Recognizer(max_examples=cap)
    demo = rec.teach("wave", perform("move_right", rng, style))
    learned = accept_all(8, rec, "wave", rng, style)
    examples = rec.examples("wave")
    assert len(examples) == cap
    assert examples[0] is demo  # the demonstration is never dropped
    assert [e.id for e in examples[1:]] == learned[-(cap - 1) :]


def test_the_nearest_policy_replaces_the_learned_example_nearest_the_new_one(rng, style):
    rec = Recognizer(max_examples=3, replacement="nearest")
    demo = rec.teach("wave", perform("move_right", rng, style))
    accept_all(2, rec, "wave", rng, style)
    olds = rec.examples("wave")[1:]
    x = perform("move_right", rng, style)
    nearest_old = min(olds, key=lambda e: dtw_distance(x, e.sequence, rec.band))
    r = rec.recognize(x)
    kept = rec.examples("wave")
    assert r.accepted and kept[0] is demo and len(kept) == 3
    assert nearest_old not in kept and r.learned.example_id == kept[-1].id


def test_a_cap_of_one_keeps_only_the_demonstration(rng, style):
    rec = Recognizer(max_examples=1)
    demo = rec.teach("wave", perform("move_right", rng, style))
    r = rec.recognize(perform("move_right", rng, style))
    assert r.accepted and r.learned is None
    assert rec.examples("wave") == (demo,)


# ---------------------------------------------------------------- undo and forget
def test_undo_last_learned_walks_back_and_restores_what_was_set_aside(rng, style):
    rec = Recognizer(max_examples=3)
    rec.teach("a", perform("move_right", rng, style))
    rec.teach("b", perform("move_left", rng, style))
    states = [snapshot(rec)]
    for name in ("a", "b", "a", "a", "a"):  # the last two set older ones aside
        accept_all(1, rec, name, rng, style, {"a": "move_right", "b": "move_left"}[name])
        states.append(snapshot(rec))
    for expected in reversed(states[:-1]):
        removed = rec.undo_last_learned()
        assert removed is not None and removed.source == "learned"
        assert snapshot(rec) == expected
    assert rec.undo_last_learned() is None  # only demonstrations are left
    assert [len(rec.examples(g)) for g in rec.gestures] == [1, 1]


def test_forget_removes_a_gesture_and_an_unknown_label_is_a_key_error(taught, rng, style):
    removed = taught.forget("move_left")
    assert removed.label == "move_left" and len(removed.examples) == 1
    assert "move_left" not in taught and taught.gestures == (
        "move_right", "turn_back_and_forth", "rotate_in_circle",
    )  # fmt: skip
    with pytest.raises(KeyError, match="move_left"):
        taught.forget("move_left")
    with pytest.raises(KeyError, match="'nope'"):
        taught.examples("nope")
    assert "move_left" not in taught.classify(perform("move_left", rng, style)).costs
    taught.teach("move_left", perform("move_left", rng, style))  # may be taught anew
    assert taught.gestures[-1] == "move_left"


def test_teaching_a_known_label_again_is_refused(taught, rng, style):
    before = snapshot(taught)
    with pytest.raises(ValueError, match="already known"):
        taught.teach("move_right", perform("move_right", rng, style))
    assert snapshot(taught) == before


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "sequence, message",
    [
        (np.zeros(30), "2-D"),
        (np.zeros((30, 6, 1)), "2-D"),
        (np.zeros((30, 3)), "3 dimensions per frame, but the known gestures have 6"),
        (np.zeros((1, 6)), "1 frame"),
        (np.zeros((0, 6)), "0 frames"),
        (np.zeros((101, 6)), "101 frames, more than the limit of 100"),
        (np.where(np.eye(30, 6) > 0, np.nan, 0.0), "non-finite"),
        (np.where(np.eye(30, 6) > 0, -np.inf, 0.0), "non-finite"),
        ([[1, 2, 3], [4, 5]], "not a numeric array"),
        (np.array([["x"] * 6] * 5), "numeric"),
        (np.zeros((10, 6), dtype=complex), "real"),
    ],
)
def test_bad_sequences_are_refused_by_name_and_nothing_is_lost(taught, sequence, message):
    before = snapshot(taught)
    for call in (taught.classify, taught.recognize, lambda s: taught.teach("new", s)):
        with pytest.raises(ValueError, match=message):
            call(sequence)
    assert snapshot(taught) == before


def test_the_frame_limit_is_configurable():
    rec = Recognizer(max_frames=300)
    ramp = lambda n: np.repeat(np.linspace(0.0, 1.0, n)[:, None], 6, axis=1)  # noqa: E731
    rec.teach("long", ramp(250))
    assert rec.classify(ramp(280)).accepted
    with pytest.raises(ValueError, match="limit of 300"):
        rec.classify(np.zeros((301, 6)))


@pytest.mark.parametrize("label", ["", "   ", 3, None, "a\nb", "x" * 201])
def test_bad_labels_are_refused(label):
    with pytest.raises(ValueError, match="label"):
        Recognizer().teach(label, np.zeros((5, 6)))


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"band": -1}, "band"),
        ({"band": 1.5}, "band"),
        ({"max_examples": 0}, "max_examples"),
        ({"slope": -1.0}, "slope"),
        ({"offset": 0.0}, "offset"),
        ({"replacement": "random"}, "replacement"),
        ({"min_frames": 1}, "min_frames"),
        ({"max_frames": 1}, "max_frames"),
        ({"rule_params": {"bound": -1.0}}, "bound"),
        ({"rule_params": {"nonsense": 1}}, "bad parameters"),
    ],
)
def test_bad_settings_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        Recognizer(**kwargs)


# ---------------------------------------------------------------- pluggable rules
def test_the_paper_rule_is_the_default_and_is_available_by_name():
    assert "paper" in available_rules()
    rec = Recognizer()
    assert rec.rule.name == "paper" and rec.rule.params() == {"bound": 1.0}
    assert make_rule("paper", bound=0.5).decide({"a": 0.6}).accepted is False


def test_a_stricter_bound_rejects_what_the_paper_accepts(taught, rng, style):
    x = perform("move_right", rng, style)
    j = taught.classify(x).cost
    strict = Recognizer(rule="paper", rule_params={"bound": j})
    strict.teach("move_right", taught.examples("move_right")[0].sequence)
    r = strict.classify(x)
    assert r.cost == j and not r.accepted  # J < bound is strict


class MarginRule:
    """Accept the lowest J only if the runner-up is at least `margin` higher."""

    name = "test-margin"

    def __init__(self, margin: float = 0.3):
        self.margin = margin

    def decide(self, costs: Mapping[str, float]) -> Decision:
        ranked = sorted(costs.items(), key=lambda kv: kv[1])
        if not ranked:
            return Decision(None, False, "nothing known")
        best, j = ranked[0]
        second = ranked[1][1] if len(ranked) > 1 else math.inf
        ok = j < 1.0 and second - j >= self.margin
        return Decision(best, ok, f"margin {second - j:.2f}")

    def params(self):
        return {"margin": self.margin}


def test_a_custom_rule_plugs_in_as_an_object_or_by_registered_name(taught, rng, style):
    register_rule("test-margin", MarginRule)
    assert "test-margin" in available_rules()
    x = perform("move_right", rng, style)
    exact = Recognizer(exact_costs=True)
    for g in taught:
        exact.teach(g.label, g.demonstration.sequence)
    r_paper = exact.classify(x)
    assert r_paper.exact == set(PAPER_GESTURES)
    costs = sorted(r_paper.costs.values())
    margin_needed = costs[1] - costs[0] + 0.01  # just more than this input has
    for rule in (MarginRule(margin_needed), "test-margin"):
        params = {} if not isinstance(rule, str) else {"margin": margin_needed}
        rec = Recognizer(rule=rule, rule_params=params or None)
        for g in taught:
            rec.teach(g.label, g.demonstration.sequence)
        r = rec.classify(x)
        assert r.candidate == "move_right" and not r.accepted and r.label is None
        assert r.reason.startswith("margin")
    with pytest.raises(ValueError, match="already registered"):
        register_rule("test-margin", lambda: MarginRule())


def test_unknown_rule_names_and_non_rules_are_refused():
    with pytest.raises(KeyError, match="no-such-rule"):
        Recognizer(rule="no-such-rule")
    with pytest.raises(TypeError, match="acceptance rule"):
        Recognizer(rule=object())


def test_a_rule_that_names_an_unknown_gesture_is_reported(rng, style):
    class Broken:
        name = "broken"

        def decide(self, costs):
            return Decision("ghost", True, "")

        def params(self):
            return {}

    rec = Recognizer(rule=Broken())
    rec.teach("a", perform("move_right", rng, style))
    with pytest.raises(RuntimeError, match="ghost"):
        rec.classify(perform("move_right", rng, style))


def test_examples_are_immutable_copies(rng, style):
    demo = perform("move_right", rng, style)
    rec = Recognizer()
    stored = rec.teach("a", demo)
    demo[:] = 0.0  # the caller's buffer changes; memory does not
    assert not np.array_equal(stored.sequence, demo)
    with pytest.raises(ValueError):
        stored.sequence[0, 0] = 1.0


# ---------------------------------------------------------------- review regressions
def test_implausibly_large_values_are_refused_and_nan_costs_never_hide_a_match(rng, style):
    rec = Recognizer()
    with pytest.raises(ValueError, match="not plausible"):
        rec.teach("big", np.full((10, 6), 1e200))
    from gesturebot.recognition.rules import lowest

    assert lowest({"a": math.nan, "b": 0.5}) == ("b", 0.5)
    assert make_rule("paper").decide({"a": math.nan, "b": 0.5}).candidate == "b"


def test_a_read_only_view_of_a_callers_buffer_is_copied(rng, style):
    buf = perform("move_right", rng, style)
    view = buf[:]
    view.flags.writeable = False
    stored = Recognizer().teach("a", view)
    buf[:] = 100.0
    assert stored.sequence.max() < 10.0
    assert stored.movement == pytest.approx(float(np.abs(np.diff(stored.sequence, axis=0)).sum()))


def test_the_reported_cost_is_the_chosen_gestures_under_any_rule(rng, style):
    class Last:
        name = "last"

        def decide(self, costs):
            label = list(costs)[-1]
            return Decision(label, True, "always the last")

        def params(self):
            return {}

    rec = Recognizer(rule=Last())
    rec.teach("a", perform("move_right", rng, style))
    rec.teach("b", perform("rotate_in_circle", rng, style))
    r = rec.recognize(perform("move_right", rng, style))
    assert r.label == "b"
    assert r.cost == r.costs["b"] == pytest.approx(r.distance / r.threshold)
    assert rec.examples("b")[-1].accepted_cost == r.costs["b"]


def test_a_huge_band_is_no_band_and_does_not_hang():
    import sys

    from gesturebot.recognition import band_limits

    x, y = np.zeros((5, 2)), np.ones((7, 2))
    assert dtw_distance(x, y, band=sys.maxsize) == dtw_distance(x, y, band=None)
    assert (band_limits(5, 7, 2**63) == [[0, 6]] * 5).all()


def test_the_learning_guard_acts_on_but_does_not_learn_inputs_accepted_with_little_margin(
    rng, style, tmp_path
):
    rec = Recognizer(learn_below=0.3)
    rec.teach("a", perform("move_right", rng, style))
    kept = skipped = 0
    for _ in range(12):
        r = rec.recognize(perform("move_right", rng, style))
        if r.accepted and r.cost < 0.3:
            assert r.learned is not None
            kept += 1
        elif r.accepted:
            assert r.learned is None  # acted on (accepted), not learned
            skipped += 1
    assert kept + 1 == len(rec.examples("a")) or len(rec.examples("a")) == rec.max_examples
    assert skipped > 0  # the guard did something on these inputs
    with Recognizer.open(tmp_path / "g.gbl", learn_below=0.3) as bound:
        assert bound.settings()["learn_below"] == 0.3
    with Recognizer.open(tmp_path / "g.gbl") as again:  # the guard travels with the memory
        assert again.settings()["learn_below"] == 0.3
    with pytest.raises(ValueError, match="learn_below"):
        Recognizer(learn_below=0.0)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.one_of(st.floats(0, 10), st.just(math.nan), st.just(math.inf)),
                min_size=1, max_size=200))  # fmt: skip
def test_the_lowest_cost_is_the_same_for_small_and_big_libraries(values):
    """``lowest`` takes a numpy pass above 64 gestures: the same gesture (first of ties,
    NaN as inf) and J as the plain loop."""
    from gesturebot.recognition.rules import lowest

    costs = {f"g{i}": v for i, v in enumerate(values)}
    clean = [math.inf if math.isnan(v) else v for v in values]
    best = min(clean)
    assert lowest(costs) == (f"g{clean.index(best)}", best)


@pytest.mark.parametrize("exact", [False, True])
def test_the_engines_costs_are_a_read_only_mapping_equal_to_the_plain_paths(exact):
    """On a library the batch engine searches, ``Recognition.costs`` is array-backed
    (templates.CostArray): the same labels, order and values as the reference path's dict
    where exact (and lower bounds that keep the winner first where not), read-only, and
    still a Mapping that ``dict``, ``json`` and comparisons take; a gesture taught or
    forgotten afterwards shows in the next search's costs."""
    import json

    rng = np.random.default_rng(4)
    walks = {f"g{i}": np.cumsum(rng.normal(0, 0.05, (int(rng.integers(20, 40)), 6)), axis=0)
             for i in range(40)}  # fmt: skip
    engine = Recognizer(pruning=True, exact_costs=exact)
    plain = Recognizer(pruning=False, exact_costs=exact)
    for label, walk in walks.items():
        engine.teach(label, walk)
        plain.teach(label, walk)
    q = walks["g7"] + rng.normal(0, 0.01, walks["g7"].shape)
    a, b = engine.classify(q), plain.classify(q)
    assert isinstance(a.costs, Mapping) and list(a.costs) == list(b.costs)
    assert (a.candidate, a.cost, a.accepted) == (b.candidate, b.cost, b.accepted)
    if exact:
        assert a.costs == b.costs and dict(a.costs) == dict(b.costs)
    else:
        assert a.costs[a.candidate] == b.costs[b.candidate]
        assert all(a.costs[g] <= b.costs[g] for g in b.costs)  # lower bounds
        assert all(a.costs[g] >= a.cost for g in a.costs)
    assert json.loads(json.dumps(dict(a.costs))) == dict(a.costs)
    assert a.costs.get("nope", -1.0) == -1.0 and "nope" not in a.costs
    with pytest.raises(TypeError):
        a.costs["g1"] = 0.0  # type: ignore[index]
    with pytest.raises(ValueError):
        a.costs.as_array()[0] = 0.0
    engine.teach("new", walks["g3"][::-1].copy())
    assert list(engine.classify(q).costs)[-1] == "new"
    engine.forget("g0")
    after = engine.classify(q).costs
    assert "g0" not in after and len(after) == 40 and next(iter(after)) == "g1"
