"""Properties of the recogniser under any sequence of operations (hypothesis, stateful)."""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, initialize, invariant, precondition, rule

from gesturebot.recognition import GestureLibrary, Recognizer
from gesturebot.synthetic import PAPER_GESTURES, UserStyle, perform

from .test_recognizer import snapshot

LABELS = {"move_right": "g1", "move_left": "g2", "turn_back_and_forth": "g3",
          "rotate_in_circle": "g4"}  # fmt: skip
STYLE = UserStyle(jitter=0.02)


def execution(name: str, seed: int) -> np.ndarray:
    return perform(name, np.random.default_rng(seed), STYLE)


class RecognizerMachine(RuleBasedStateMachine):
    """Teach, recognise, classify, undo and forget in any order; memory stays sound."""

    @initialize(cap=st.integers(1, 4), policy=st.sampled_from(["oldest", "nearest"]))
    def start(self, cap, policy):
        # the engine (pruning=True), so that its store is rebuilt after every change
        self.rec = Recognizer(max_examples=cap, replacement=policy, clock=lambda: 0.0,
                              pruning=True)  # fmt: skip
        self.demos: dict[str, int] = {}  # label -> id of its demonstration
        self.last_id = 0

    @rule(name=st.sampled_from(PAPER_GESTURES), seed=st.integers(0, 10_000))
    def teach(self, name, seed):
        label = LABELS[name]
        if label in self.rec:
            return
        example = self.rec.teach(label, execution(name, seed))
        assert example.id > self.last_id
        self.last_id = example.id
        self.demos[label] = example.id

    @rule(name=st.sampled_from(PAPER_GESTURES), seed=st.integers(0, 10_000), learn=st.booleans())
    def recognize(self, name, seed, learn):
        before = {g.label: len(g.examples) for g in self.rec}
        r = self.rec.recognize(execution(name, seed), learn=learn)
        assert (r.label is None) == (not r.accepted)
        assert r.cost == min(r.costs.values(), default=math.inf)
        assert list(r.costs) == list(self.rec.gestures)
        if r.accepted:
            assert r.cost < 1.0 and r.label == r.candidate
            assert r.cost == r.distance / r.threshold
        if r.learned is not None:
            assert learn and r.accepted and r.learned.label == r.label
            assert r.learned.example_id > self.last_id
            self.last_id = r.learned.example_id
            after = len(self.rec.examples(r.label))
            assert after == min(before[r.label] + 1, self.rec.max_examples)
        else:
            assert {g.label: len(g.examples) for g in self.rec} == before

    @rule(seed=st.integers(0, 10_000), frames=st.integers(2, 60))
    def classify_noise(self, seed, frames):
        before = snapshot(self.rec)
        x = np.random.default_rng(seed).normal(0.0, 0.5, size=(frames, 6))
        r = self.rec.classify(x)
        assert r.learned is None
        assert snapshot(self.rec) == before

    @rule()
    def undo(self):
        learned_before = sum(e.source == "learned" for g in self.rec for e in g.examples)
        removed = self.rec.undo_last_learned()
        if removed is None:
            assert learned_before == 0
        else:
            assert removed.source == "learned"
            assert removed.id not in {e.id for g in self.rec for e in g.examples}

    @precondition(lambda self: len(self.rec) > 0)
    @rule(data=st.data())
    def forget(self, data):
        label = data.draw(st.sampled_from(self.rec.gestures))
        self.rec.forget(label)
        del self.demos[label]

    @rule()
    def round_trip_through_a_library(self):
        with tempfile.TemporaryDirectory() as tmp:
            with GestureLibrary.open(Path(tmp) / "m.db") as lib:
                lib.save(self.rec)
                assert lib.check() == []
                loaded = lib.load(pruning=True)
        assert snapshot(loaded) == snapshot(self.rec)
        x = execution("rotate_in_circle", 1)
        assert loaded.classify(x) == self.rec.classify(x)
        plain = Recognizer(**self.rec.settings(), pruning=False, exact_costs=True)
        plain._restore([e for g in self.rec for e in g.examples], {}, self.rec._next_id)
        mine, theirs = self.rec.classify(x), plain.classify(x)
        assert (mine.label, mine.cost, mine.nearest) == (theirs.label, theirs.cost, theirs.nearest)

    @invariant()
    def memory_is_sound(self):
        if not hasattr(self, "rec"):
            return
        assert set(self.rec.gestures) == set(self.demos)
        for g in self.rec:
            assert 1 <= len(g.examples) <= self.rec.max_examples
            assert g.demonstration.id == self.demos[g.label]  # never dropped
            assert g.demonstration.source == "demonstration"
            assert all(e.source == "learned" for e in g.examples[1:])
            ids = [e.id for e in g.examples]
            assert ids == sorted(set(ids))

    def teardown(self):
        if hasattr(self, "rec"):
            while self.rec.undo_last_learned() is not None:
                pass
            for g in self.rec:  # undoing everything leaves the demonstrations alone
                assert [e.id for e in g.examples] == [self.demos[g.label]]


TestRecognizerMachine = RecognizerMachine.TestCase
TestRecognizerMachine.settings = settings(max_examples=60, stateful_step_count=25, deadline=None)
