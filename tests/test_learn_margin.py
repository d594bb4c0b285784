"""Online learning's margin guard (``Recognizer(learn_margin=m)``).

What a user relies on: an input accepted by a clear margin (its gesture's cost below m ×
the next-best gesture's) is learned as the paper's policy would learn it; one that nearly
matched another gesture as well is acted on — the same label, the same cost — but not
learned; the margin is judged on exact costs whichever search runs; the setting is
validated, persists with a library, and a library made before it is read as the paper's.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gesturebot.recognition import GestureLibrary, Recognizer, configuration
from gesturebot.recognition.configs import config_from_text, setting_differences

from .test_jackknife import path

#: Two gestures a and b (paths of the jackknife tests, made small enough, 0.2 m across,
#: that an input between them is accepted).
A, B = 0.2 * path(30, 0), 0.2 * path(30, 1)


def pair(**kw) -> Recognizer:
    rec = Recognizer(max_examples=5, exact_costs=False, **kw)
    rec.teach("a", A)
    rec.teach("b", B)
    return rec


def between(w: float) -> np.ndarray:
    """An input w of the way from gesture a's demonstration to b's."""
    return (1.0 - w) * A + w * B


@pytest.mark.parametrize("pruning", [False, True])
def test_a_clear_winner_is_learned_a_near_tie_is_acted_on_but_not_learned(pruning):
    plain, guarded = pair(pruning=pruning), pair(pruning=pruning, learn_margin=0.8)
    clear = between(0.1)
    near = between(0.47)  # nearer a, but b is almost as close
    for x, learned in ((clear, True), (near, False)):
        a, b = plain.recognize(x), guarded.recognize(x)
        assert a.label == b.label == "a" and a.cost == b.cost  # the same decision
        assert a.learned is not None  # the paper's policy learns every accepted input
        others = [v for g, v in b.costs.items() if g != "a"]
        assert b.exact == frozenset(b.costs)  # every cost exact, even with the engine's pruning
        assert (b.cost < 0.8 * min(others)) == learned
        assert (b.learned is not None) == learned
    assert len(guarded.examples("a")) == 2 and len(plain.examples("a")) == 3


@settings(max_examples=30, deadline=None)
@given(w=st.floats(0.0, 0.5), m=st.floats(0.05, 1.0))
def test_learning_happens_exactly_when_the_margin_is_clear(w, m):
    rec = pair(learn_margin=m)
    r = rec.recognize(between(w))
    if not r.accepted:
        assert r.learned is None
        return
    other = min(v for g, v in r.costs.items() if g != r.label)
    assert (r.learned is not None) == (r.cost < m * other)


def test_with_one_gesture_known_every_accepted_input_is_clear():
    rec = Recognizer(max_examples=5, learn_margin=0.5)
    rec.teach("a", A)
    assert rec.recognize(between(0.05)).learned is not None


def test_the_setting_is_checked_persists_and_old_libraries_read_as_the_paper(tmp_path):
    for bad in (0, -0.2, 1.5, math.nan, math.inf):
        with pytest.raises(ValueError, match="learn_margin"):
            Recognizer(learn_margin=bad)
    assert Recognizer().settings()["learn_margin"] is None  # the paper's: no margin asked
    rec = pair(learn_margin=0.9, count_correction=0.2)
    with GestureLibrary.open(tmp_path / "lib.sqlite") as lib:
        lib.save(rec)
        again = lib.load()
    assert again.settings() == rec.settings() and again.settings()["learn_margin"] == 0.9
    old = configuration("paper")
    del old["learn_margin"]  # stored by the code of before 2026-12-19
    assert setting_differences(old, configuration("paper")) == {}
    assert setting_differences(old, {"learn_margin": 0.9}) == {"learn_margin": (None, 0.9)}
    label, settings_ = config_from_text("g:learn_margin=0.8;count_correction=0.2")
    assert label == "g:learn_margin=0.8;count_correction=0.2"
    assert settings_["learn_margin"] == 0.8 and settings_["count_correction"] == 0.2
    assert config_from_text("n:learn_margin=none")[1]["learn_margin"] is None
