"""The one-shot, online-learning 1-NN DTW recogniser of the paper (§III).

A gesture is known once it has been demonstrated once (:meth:`Recognizer.teach`). An input
is compared with every stored example of every gesture; the cost against an example is
``J = DTW(input, example) / threshold(example)`` (eqs. 3–5); each gesture's cost is its
best example's; an acceptance rule (the paper's by default: lowest J, accepted iff J < 1)
makes the decision. :meth:`Recognizer.recognize` keeps an accepted input as a new example
of its gesture (online learning), up to ``max_examples`` per gesture.

This module holds the :class:`Recognizer` and its settings; its parts are beside it:
the values it hands out (:mod:`.values`), the index of templates it searches
(:mod:`.templates`, over the engine of :mod:`.engine`), the calibration of calibrated
rules (:mod:`.calibration`), the replacement policies (:mod:`.replacement`).

Dependencies run one way, from the library to the recogniser: :mod:`.library` imports
this module (it saves, loads and updates a :class:`Recognizer` through its public
methods :meth:`~Recognizer.restore`, :meth:`~Recognizer.adopt`,
:meth:`~Recognizer.held_examples`, :meth:`~Recognizer.set_aside_examples`,
:attr:`~Recognizer.next_id` and :meth:`~Recognizer.settings`), and this module does not
import :mod:`.library` at module level: a bound recogniser commits its changes through
the public interface named by :mod:`.binding` (``write``, ``refresh``, ``unsync``,
``close``), and only :meth:`Recognizer.open`, the convenience constructor that opens a
:class:`~gesturebot.recognition.GestureLibrary`, imports :mod:`.library`, when called.
The recogniser is the core and knows nothing of SQLite; persistence is built on it.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager, suppress
from dataclasses import replace
from types import MappingProxyType
from typing import Any

import numpy as np

from ._validate import as_band, as_sequence, finite_float, positive_int
from .binding import BoundLibrary, ChangeWriter
from .calibration import MAX_SPLICES, Calibration
from .engine import SearchResult
from .errors import LibraryLockedError
from .replacement import REPLACEMENT_POLICIES, choose_replaced
from .rules import AcceptanceRule, make_rule
from .templates import Built, TemplateIndex, read_only, search_plain
from .thresholds import PAPER_OFFSET, PAPER_SLOPE
from .values import Example, ExampleRef, Gesture, Recognition

__all__ = [
    "DEFAULT_BAND",
    "DEFAULT_MAX_EXAMPLES",
    "DEFAULT_MAX_FRAMES",
    "DEFAULT_MAX_HISTORY",
    "ENGINE_MIN_EXAMPLES",
    "MAX_SPLICES",
    "RECOMMENDED",
    "Example",
    "ExampleRef",
    "Gesture",
    "Recognition",
    "Recognizer",
    "merge_settings",
]

#: Default half-width R of the Sakoe-Chiba band, in frames (1 s at 10 Hz).
#: The paper uses a band but gives no R. Our choice: the band is slanted (it joins the
#: corners), so a uniform change of tempo costs no band width at all; R only has to
#: absorb *non-uniform* timing within one execution. Novices speed up and slow down by a
#: good part of a second inside a 2–4 s gesture, so R is 1 s = 10 frames. That is also
#: Sakoe and Chiba's classic ~10 % of the longest sequence (100 frames, paper §II), and
#: it always leaves a path between gestures of 1–10 s (a path needs R ≳ M / 2N = 5).
#: A later issue tunes R by simulation; change it there, not here.
DEFAULT_BAND = 10
#: From this many stored examples on, ``pruning=None`` (the default) classifies with the
#: batch engine (gesturebot.recognition.engine); below it, with one plain DTW per example,
#: which is as fast for a handful of templates (`gesturebot bench`, 10 templates) and
#: needs only one small kernel compiled: a robot's first answer after install then costs
#: about a second of compilation instead of several.
ENGINE_MIN_EXAMPLES = 32
#: Default cap on examples per gesture, demonstration included (paper §V.B: "four or five").
DEFAULT_MAX_EXAMPLES = 5
#: Default longest accepted sequence: 10 s at 10 Hz (paper §II/§III).
DEFAULT_MAX_FRAMES = 100
#: Set-aside examples kept per gesture as history (undo walks back through them); the
#: oldest beyond this are deleted, so months of use keep memory and the file bounded.
DEFAULT_MAX_HISTORY = 100
#: The configuration ``gesturebot sweep`` chose beyond the paper (docs/sweep.md, since
#: 2026-12-19): the paper's DTW and threshold with the gesture chosen by the paper's J ×
#: Jackknife's score too (the ``paper_jackknife`` features and rule), online learning
#: balanced by the count correction (a gesture's J × (1 + 0.2 · ln n), n its stored
#: examples) and guarded by a margin (an accepted input is learned only when its J is
#: below 0.9 × the next-best gesture's). On every simulated population it gets no more
#: acts wrong than the paper's method and far fewer than the peer (Jackknife), no fewer
#: true positives than the paper's, and runs no more behaviours nobody asked for. On
#: 2026-12-18 it was the paper's method with the count correction alone; before,
#: body_velocity features with the calibrated rule, which lost to the paper's method on
#: the fitted novices and on real people. ``Recognizer(**RECOMMENDED)``; the paper's
#: values stay the defaults.
RECOMMENDED: dict = {
    "band": 10,
    "features": "paper_jackknife",
    "rule": "paper_jackknife",
    "count_correction": 0.2,
    "learn_margin": 0.9,
}
#: Shortest sequence the recogniser takes; a single frame is a pose, not a gesture.
DEFAULT_MIN_FRAMES = 2

#: Largest feature magnitude the recogniser takes. Hand positions are metres from the
#: torso; anything near this is a tracker or unit error, and far larger values would
#: overflow the threshold (eq. 3) and make J undefined.
MAX_ABS_VALUE = 1e6

#: Upper limits of the threshold line's coefficients (eq. 3); the paper's are 0.47 and 11.
MAX_SLOPE = 1e6
MAX_OFFSET = 1e12

_MAX_LABEL = 200


def merge_settings(stored: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Stored settings with ``overrides`` on top; a rule object replaces the stored params."""
    merged = {**stored, **overrides}
    if not isinstance(overrides.get("rule", ""), str) and "rule_params" not in overrides:
        merged.pop("rule_params", None)
    return merged


def _check_label(label: object) -> str:
    if not isinstance(label, str):
        raise ValueError(f"a gesture label must be a string, got {type(label).__name__}")
    if not label.strip():
        raise ValueError("a gesture label must not be empty")
    if len(label) > _MAX_LABEL:
        raise ValueError(f"a gesture label must be at most {_MAX_LABEL} characters")
    if any(not ch.isprintable() for ch in label):
        raise ValueError(f"a gesture label must be printable text, got {label!r}")
    return label


class Recognizer:
    """One-shot 1-NN DTW gesture recogniser with online learning (paper §III).

    Parameters
    ----------
    band : int or None
        Sakoe-Chiba half-width R in frames (see :data:`DEFAULT_BAND`); None for no band.
    max_examples : int
        Cap on stored examples per gesture, demonstration included. 1 means the
        recogniser never learns.
    rule : str or AcceptanceRule
        The acceptance rule, by registered name (``"paper"``) or as an object.
    rule_params : dict, optional
        Parameters for a rule given by name (e.g. ``{"bound": 1.0}``).
    slope, offset : float
        Threshold line of eq. 3: ``threshold = slope · movement + offset``.
    replacement : str
        Which learned example makes room when a gesture is full: ``"oldest"`` or
        ``"nearest"`` (see :mod:`gesturebot.recognition.replacement`).
    min_frames, max_frames : int
        Shortest and longest sequence accepted (defaults: 2 and 100 = 10 s at 10 Hz).
    storage : str
        ``"float64"`` or ``"float32"``: how the search engine stores frames.
    clock : callable returning float, optional
        Source of time stamps (seconds since the epoch); simulations pass their own clock
        so that runs replay exactly.
    exact_costs : bool
        Compute every gesture's best J exactly, not only the lowest (see
        :attr:`Recognition.exact`).
    pruning : bool or None
        ``None``: the batch engine from :data:`ENGINE_MIN_EXAMPLES` examples on, plain
        DTW per example below; ``True``: always the engine; ``False``: never.
    learn_below : float or None
        Online learning's guard: an accepted input becomes an example only when its J is
        below this. None (default, the paper's): every accepted input is learned. E.g.
        0.7: inputs accepted with little margin are acted on but not learned, so a
        confusable gesture accepted once does not become a template that accepts more
        (``gesturebot drift`` measures it).
    max_history : int or None
        Set-aside examples kept per gesture (default :data:`DEFAULT_MAX_HISTORY`), in
        memory and in the bound library, so that :meth:`undo_last_learned` can bring them
        back; when a gesture has more, the oldest are deleted in the same transaction as
        the learning that set the newest aside. None keeps all (memory and file then grow
        with every learned input); 0 keeps none.
    features : str
        The name of the feature set the sequences are (e.g. one of
        ``gesturebot.sensing.features.FEATURE_SETS``): kept with the library so that a
        controller recording other features is refused rather than compared with the wrong
        kind of template. Default ``"paper"``.
    count_correction : float
        Online learning's balance (default 0, the paper's): a gesture's cost is its best
        example's J × (1 + count_correction · ln n), n the gesture's stored examples. The
        least of n costs is lower by chance the more examples there are, so without it a
        gesture that has learned often draws the inputs of gestures that have not (and the
        negatives), and learning makes recognition worse (docs/recognition.md, "Learning
        that helps"). With it, every gesture's cost is computed exactly.
    learn_margin : float or None
        Online learning's margin guard: an accepted input becomes an example only when its
        gesture's cost is below ``learn_margin`` × the next-best gesture's (a clear winner;
        costs as the rule saw them, count correction included). None (default, the
        paper's): no margin asked. E.g. 0.8: an input that nearly matched another gesture
        as well is acted on but not learned, so neither a confusion nor a negative taken
        for a gesture becomes a template (docs/recognition.md, "Learning that helps"). With
        it, every gesture's cost is computed exactly. With one gesture known, every
        accepted input has a clear margin. With a rule that chooses by more than J
        (``paper_jackknife``, ``jackknife``) the margin is still on J: an input its rule won
        by its other score alone is acted on, not learned.

    Sequences are float arrays of shape (N, D): N frames of D features. The first taught
    gesture fixes D. Thread safety: one recogniser is used from one thread at a time.
    """

    def __init__(
        self,
        band: int | None = DEFAULT_BAND,
        max_examples: int = DEFAULT_MAX_EXAMPLES,
        rule: str | AcceptanceRule = "paper",
        rule_params: Mapping[str, Any] | None = None,
        *,
        slope: float = PAPER_SLOPE,
        offset: float = PAPER_OFFSET,
        replacement: str = "oldest",
        min_frames: int = DEFAULT_MIN_FRAMES,
        max_frames: int = DEFAULT_MAX_FRAMES,
        storage: str = "float64",
        clock: Callable[[], float] = time.time,
        exact_costs: bool = False,
        pruning: bool | None = None,
        learn_below: float | None = None,
        max_history: int | None = DEFAULT_MAX_HISTORY,
        features: str = "paper",
        count_correction: float = 0.0,
        learn_margin: float | None = None,
    ) -> None:
        #: R as the kernels take it (-1: no band), converted once
        self._kernel_band = as_band(band)
        # online learning's guard: an accepted input is kept as an example only when its J
        # is below this (None: every accepted input, the paper's behaviour)
        self._learn_below = None
        if learn_below is not None:
            self._learn_below = finite_float(learn_below, "learn_below", minimum=0.0, strict=True)
        self._band = band if band is None else int(band)
        self._max_examples = positive_int(max_examples, "max_examples")
        # a name only: the recogniser compares sequences of any D; which features they are
        # is the controller's business (it checks this name against its own)
        if not isinstance(features, str) or not features.isidentifier():
            raise ValueError(f"features must be a feature-set name, got {features!r}")
        self._features = features
        self._max_history = None
        if max_history is not None:
            if isinstance(max_history, bool) or not isinstance(max_history, int | np.integer):
                raise ValueError(f"max_history must be an integer or None, got {max_history!r}")
            if max_history < 0:
                raise ValueError(f"max_history must be ≥ 0, got {max_history}")
            self._max_history = int(max_history)
        self._rule = make_rule(rule, **dict(rule_params or {}))
        self._count_correction = finite_float(count_correction, "count_correction", minimum=0.0)
        if self._count_correction > 10.0:
            raise ValueError(f"count_correction must be ≤ 10, got {self._count_correction:g}")
        self._learn_margin = None
        if learn_margin is not None:
            self._learn_margin = finite_float(learn_margin, "learn_margin", minimum=0.0,
                                              strict=True)  # fmt: skip
            if self._learn_margin > 1.0:
                raise ValueError(f"learn_margin must be in (0, 1], got {self._learn_margin:g}")
        self._slope = finite_float(slope, "slope", minimum=0.0)
        self._offset = finite_float(offset, "offset", minimum=0.0, strict=True)
        # a rule with its own matcher (Jackknife) keeps its templates here, in step with memory
        # (given the recogniser's band and threshold line, which a rule may ignore)
        self._rule_index = (
            self._rule.make_index(band=self._kernel_band, slope=self._slope, offset=self._offset)
            if getattr(self._rule, "needs_scores", False) else None
        )  # fmt: skip
        # far beyond any sensible value, yet every threshold (and so J) stays a normal float
        if self._slope > MAX_SLOPE or self._offset > MAX_OFFSET:
            raise ValueError(
                f"slope must be ≤ {MAX_SLOPE:g} and offset ≤ {MAX_OFFSET:g} "
                f"(got {self._slope:g}, {self._offset:g}); thresholds would overflow"
            )
        if replacement not in REPLACEMENT_POLICIES:
            raise ValueError(
                f"unknown replacement policy {replacement!r}; "
                f"known: {', '.join(sorted(REPLACEMENT_POLICIES))}"
            )
        self._replacement = replacement
        self._min_frames = positive_int(min_frames, "min_frames", minimum=2)
        self._max_frames = positive_int(max_frames, "max_frames", minimum=self._min_frames)
        if not callable(clock):
            raise ValueError("clock must be callable")
        if storage not in ("float64", "float32"):
            raise ValueError(f"storage must be 'float64' or 'float32', got {storage!r}")
        self._storage = storage
        self._clock = clock
        self._exact_costs = bool(exact_costs)
        if pruning not in (None, True, False):
            raise ValueError(f"pruning must be None, True or False, got {pruning!r}")
        self._pruning = pruning
        # the engine's store, kept in step with memory (built on the first pruned search)
        self._index = TemplateIndex(storage, self._kernel_band)
        # memory changes bump the version; the calibration (for calibrated rules) is
        # recomputed for a new version, reusing the DTW distances it already has
        self._version = 0
        self._calibration = Calibration()
        #: Diagnostics of the last pruned search (a :class:`SearchResult`), or None.
        self.last_search: SearchResult | None = None
        self._memory: dict[str, list[Example]] = {}
        # example id of a learned example -> the example it set aside (for undo)
        self._set_aside: dict[int, Example] = {}
        self._thresholds: dict[int, float] = {}
        self._next_id = 1
        self._library: BoundLibrary | None = None

    # ------------------------------------------------------------------ settings
    @property
    def band(self) -> int | None:
        """Sakoe-Chiba half-width R in frames, or None."""
        return self._band

    @property
    def features(self) -> str:
        """The feature set the examples were made with (a label the recogniser keeps with
        the library; :class:`~gesturebot.interaction.InteractionController` checks it)."""
        return self._features

    @property
    def max_examples(self) -> int:
        """Cap on examples per gesture, demonstration included."""
        return self._max_examples

    @property
    def rule(self) -> AcceptanceRule:
        """The acceptance rule."""
        return self._rule

    @property
    def dims(self) -> int | None:
        """D, the number of features per frame of the known gestures (None if none known)."""
        for examples in self._memory.values():
            return examples[0].sequence.shape[1]
        return None

    @property
    def library(self) -> BoundLibrary | None:
        """The library every change is written to, if the recogniser is bound to one
        (a :class:`~gesturebot.recognition.GestureLibrary`)."""
        return self._library

    @property
    def next_id(self) -> int:
        """The id the next stored example gets (ids only grow; the library stores it)."""
        return self._next_id

    def settings(self) -> dict[str, Any]:
        """The settings as a JSON-serialisable dict; ``Recognizer(**settings)`` rebuilds them."""
        return {
            "band": self._band,
            "max_examples": self._max_examples,
            "rule": self._rule.name,
            "rule_params": dict(self._rule.params()),
            "slope": self._slope,
            "offset": self._offset,
            "replacement": self._replacement,
            "min_frames": self._min_frames,
            "max_frames": self._max_frames,
            "storage": self._storage,
            "learn_below": self._learn_below,
            "max_history": self._max_history,
            "features": self._features,
            "count_correction": self._count_correction,
            "learn_margin": self._learn_margin,
        }

    # ------------------------------------------------------------------ read access
    @property
    def gestures(self) -> tuple[str, ...]:
        """Labels of the known gestures, in teaching order."""
        return tuple(self._memory)

    def __contains__(self, label: object) -> bool:
        return label in self._memory

    def __len__(self) -> int:
        return len(self._memory)

    def __iter__(self) -> Iterator[Gesture]:
        for label in self._memory:
            yield self.gesture(label)

    def gesture(self, label: str) -> Gesture:
        """The gesture called ``label``; ``KeyError`` naming it when unknown."""
        return Gesture(label, tuple(self._examples_of(label)))

    def examples(self, label: str) -> tuple[Example, ...]:
        """The stored examples of ``label``, the demonstration first, then oldest first."""
        return tuple(self._examples_of(label))

    def threshold_of(self, example: Example) -> float:
        """Threshold (eq. 3) of a stored example, in the units of the DTW distance."""
        return self._slope * example.movement + self._offset

    def __repr__(self) -> str:
        counts = ", ".join(f"{k!r}: {len(v)}" for k, v in self._memory.items())
        bound = f", library={str(self._library.path)!r}" if self._library is not None else ""
        return (
            f"Recognizer(band={self._band}, rule={self._rule.name!r}, gestures={{{counts}}}{bound})"
        )

    # ------------------------------------------------------------------ changes
    def teach(self, label: str, sequence: np.typing.ArrayLike) -> Example:
        """Make ``label`` known from one demonstration, shape (N, D); returns the stored example.

        Raises ``ValueError`` if the label is already known (``forget`` it first), or if
        the sequence is malformed (see :meth:`classify`). Nothing is stored on error.
        """
        label = _check_label(label)
        self._check_sequence(sequence, "the demonstration", early=True)  # before a turn
        with self._writing() as tx:  # a bound recogniser is now up to date with the file
            seq = self._check_sequence(sequence, "the demonstration")
            if label in self._memory:
                raise ValueError(
                    f"gesture {label!r} is already known; forget({label!r}) first to teach it anew"
                )
            example = Example(self._next_id, label, seq, "demonstration", float(self._clock()))
            if tx is not None:
                tx.teach(example, position=len(self._memory), next_id=self._next_id + 1)
        with self._applying():
            self._memory[label] = [example]
            self._thresholds[example.id] = self.threshold_of(example)
            self._store_add(example)
            self._next_id += 1
        return example

    def forget(self, label: str) -> Gesture:
        """Remove gesture ``label`` and all its examples; returns what was removed.

        Raises ``KeyError`` naming the label when it is not known.
        """
        with self._writing() as tx:  # a bound recogniser is now up to date with the file
            gesture = self.gesture(label)
            if tx is not None:
                tx.forget(label)
        with self._applying():
            self._index.clear()
            self._version += 1
            for example in self._memory.pop(label):
                self._thresholds.pop(example.id, None)
            self._set_aside = {k: v for k, v in self._set_aside.items() if v.label != label}
        return gesture

    def undo_last_learned(self) -> Example | None:
        """Remove the most recently learned example still in memory; returns it.

        If learning it had set an older example aside (the gesture was full), that one is
        restored. Repeated calls walk further back. Returns None when no learned example
        is left; demonstrations are never removed by undo.
        """
        with self._writing() as tx:
            learned = [e for exs in self._memory.values() for e in exs if e.source == "learned"]
            if not learned:
                return None
            last = max(learned, key=lambda e: e.id)
            restored = self._set_aside.get(last.id)
            if tx is not None:
                tx.undo(last.id, None if restored is None else restored.id)
        with self._applying():
            examples = self._memory[last.label]
            examples.remove(last)
            self._store_remove(last)
            self._thresholds.pop(last.id, None)
            self._set_aside.pop(last.id, None)
            if restored is not None:
                examples.append(restored)
                examples.sort(key=lambda e: e.id)
                self._thresholds[restored.id] = self.threshold_of(restored)
                self._store_add(restored)
        return last

    # ------------------------------------------------------------------ decisions
    def classify(self, sequence: np.typing.ArrayLike) -> Recognition:
        """Compare ``sequence`` (N, D) with every stored example; decide; learn nothing.

        Raises ``ValueError`` naming the problem when the sequence is not 2-D, has a D
        other than the known gestures', has fewer than ``min_frames`` or more than
        ``max_frames`` frames, or holds NaN or inf. With no gesture known it returns a
        rejection (``cost == inf``) rather than raising. A bound recogniser first takes in
        what other processes wrote to its library (:meth:`refresh`); if another program
        holds the file locked beyond ``write_timeout``, it decides on the memory it holds.
        """
        if self._library is not None:
            # locked: decide on what is held (a change would wait for the lock and say so)
            with suppress(LibraryLockedError):
                self._library.refresh(self)
        seq = self._check_sequence(sequence, "the input")
        band = self._kernel_band
        if not self._memory:
            costs: dict[str, float] = {}
            nearest: dict[str, tuple[int, Example, float]] = {}
            exact: frozenset[str] = frozenset()
        elif self._rule_index is not None:
            costs, nearest, exact, rule_thresholds, rule_scores = self._rule_search(seq)
        elif self._pruning or (
            self._pruning is None and len(self._thresholds) >= ENGINE_MIN_EXAMPLES
        ):
            per_gesture = (self._exact_costs or self._count_correction > 0
                           or self._learn_margin is not None
                           or getattr(self._rule, "needs_all_costs", True))  # fmt: skip
            (costs, nearest, exact), self.last_search = self._index.search(
                self._memory, self._thresholds, seq, band, per_gesture
            )
        else:
            costs, nearest, exact = search_plain(self._memory, self._thresholds, seq, band)
            self.last_search = None
        if self._count_correction > 0 and costs:
            costs = self._corrected(costs)
        if self._rule_index is not None:
            scores = MappingProxyType({g: rule_scores[g] for g in costs})
            decision = self._rule.decide(read_only(costs), scores)
        elif getattr(self._rule, "needs_calibration", False):
            calibration = MappingProxyType(self.calibration())
            decision = self._rule.decide(read_only(costs), calibration)
        else:
            decision = self._rule.decide(read_only(costs))
        if decision.candidate is None:
            return Recognition(
                None, False, math.inf, read_only(costs), None, None, math.inf, math.nan,
                decision.reason, exact=exact,
            )  # fmt: skip
        if decision.candidate not in costs:
            raise RuntimeError(
                f"acceptance rule {self._rule.name!r} chose unknown gesture {decision.candidate!r}"
            )
        if decision.candidate not in exact:
            raise RuntimeError(
                f"acceptance rule {self._rule.name!r} chose {decision.candidate!r}, whose cost "
                "was pruned; give the rule needs_all_costs = True"
            )
        index, example, distance = nearest[decision.candidate]
        return Recognition(
            label=decision.candidate if decision.accepted else None,
            accepted=bool(decision.accepted),
            cost=costs[decision.candidate],
            costs=read_only(costs),
            candidate=decision.candidate,
            nearest=ExampleRef(decision.candidate, example.id, index),
            distance=distance,
            threshold=(
                self._thresholds[example.id]
                if self._rule_index is None
                else rule_thresholds[decision.candidate]
            ),
            reason=decision.reason,
            exact=exact,
        )

    def _corrected(self, costs: Mapping[str, float]) -> dict[str, float]:
        """Costs × (1 + count_correction · ln n), n each gesture's stored examples."""
        c = self._count_correction
        return {g: v * (1.0 + c * math.log(len(self._memory[g]))) for g, v in costs.items()}

    def _rule_search(self, seq: np.ndarray):
        """Costs, nearest templates, exact set, thresholds and the scores the rule decides
        with, from the rule's own matcher (``needs_scores``): J = distance / the chosen
        template's threshold; the score is the index's fifth value when it gives one, the
        distance otherwise."""
        self._rule_index.sync(self._memory, self._version)
        best = self._rule_index.search(seq)
        costs = {g: best[g][0] / best[g][3] if best[g][3] > 0 else math.inf for g in self._memory}
        nearest = {g: (best[g][1], best[g][2], best[g][0]) for g in self._memory}
        scores = {g: best[g][4] if len(best[g]) > 4 else best[g][0] for g in self._memory}
        return costs, nearest, frozenset(costs), {g: best[g][3] for g in self._memory}, scores

    def calibration(self) -> dict[str, float]:
        """Per known gesture, the lowest J that any negative of the library reaches against
        it: the other gestures' stored examples, and unknown gestures spliced from the other
        gestures' demonstrations (the first half of one's, the second half of another's; at
        most :data:`MAX_SPLICES`, chosen deterministically). For calibrated acceptance rules
        (:mod:`gesturebot.recognition.rules`); ``inf`` for a gesture with no negative.

        Recomputed after each change of memory; DTW distances already computed are reused,
        so learning one example costs about (examples + splices) DTWs.
        """
        return self._calibration.of(
            self._memory, self._thresholds, self._kernel_band, self._version
        )

    @property
    def _store(self) -> Built | None:
        """The engine's store as built (None: built by the next pruned search)."""
        return self._index.built

    def _template_store(self) -> Built:
        """The examples as one contiguous store, built now if need be (see
        :class:`~.templates.TemplateIndex`)."""
        return self._index.store(self._memory, self._thresholds)

    def _store_add(self, example: Example) -> None:
        """A change of memory: ``example`` (its threshold known) joins the store."""
        self._version += 1
        if self._index.built is not None:
            slot = list(self._memory).index(example.label)
            self._index.add(example, slot, self._thresholds[example.id])

    def _store_remove(self, example: Example) -> None:
        """A change of memory: ``example`` leaves the store."""
        self._version += 1
        self._index.remove(example)

    def recognize(self, sequence: np.typing.ArrayLike, learn: bool = True) -> Recognition:
        """Classify ``sequence``; if accepted and ``learn``, keep it as a new example.

        When the gesture already holds ``max_examples`` examples, one learned example is
        set aside by the replacement policy to make room (the demonstration never is);
        with ``max_examples == 1`` nothing is learned. ``Recognition.learned`` says which
        example was added. Raises as :meth:`classify`; if the bound library cannot be
        written, raises :class:`~gesturebot.recognition.LibraryError` and memory is
        unchanged. If another process forgot the recognised gesture between the decision
        and the write, the decision stands and nothing is learned.
        """
        seq = self._check_sequence(sequence, "the input", early=True)
        result = self.classify(seq)
        if not (learn and result.accepted and result.label is not None):
            return result
        if self._learn_below is not None and not result.cost < self._learn_below:
            return result  # acted on, not learned from (the guard)
        if self._learn_margin is not None and not self._clear_margin(result):
            return result  # acted on, not learned from: another gesture was nearly as close
        ref = self._learn(result.label, seq, result.cost, missing_ok=True)
        return result if ref is None else replace(result, learned=ref)

    def _clear_margin(self, result: Recognition) -> bool:
        """Whether ``result``'s gesture won by ``learn_margin``: its cost below that × the
        next-best gesture's (True when no other gesture has a finite cost)."""
        others = [v for g, v in result.costs.items() if g != result.label and math.isfinite(v)]
        return not others or result.cost < self._learn_margin * min(others)

    def learn(self, label: str, sequence: np.typing.ArrayLike, cost: float = math.nan):
        """Keep ``sequence`` as a learned example of the known gesture ``label``, as
        :meth:`recognize` does after accepting it — for callers that make the decision
        themselves (e.g. a learned acceptance rule). Returns the example's reference, or
        None when nothing is kept (``max_examples == 1``). Unknown labels raise KeyError."""
        if self._library is None and label not in self._memory:  # bound: after the update
            raise KeyError(f"unknown gesture {label!r}; known: {', '.join(self._memory)}")
        seq = self._check_sequence(sequence, "the input", early=True)
        return self._learn(label, seq, float(cost))

    def _learn(self, label: str, seq: np.ndarray, cost: float, missing_ok: bool = False):
        with self._writing() as tx:  # a bound recogniser is now up to date with the file
            if label not in self._memory:  # forgotten by another process meanwhile
                if missing_ok:
                    return None
                raise KeyError(f"unknown gesture {label!r}; known: {', '.join(self._memory)}")
            if tx is not None:
                seq = self._check_sequence(seq, "the input")
            examples = self._memory[label]
            new = Example(self._next_id, label, seq, "learned", float(self._clock()), cost)
            set_aside: Example | None = None
            if len(examples) >= self._max_examples:
                candidates = [e for e in examples if e.source == "learned"]
                if not candidates:  # max_examples == 1: only the demonstration fits
                    return None
                set_aside = choose_replaced(self._replacement, candidates, new, self._kernel_band)
            expired = self._expired_history(label, set_aside is not None)
            if tx is not None:
                tx.learned(
                    new,
                    None if set_aside is None else set_aside.id,
                    next_id=self._next_id + 1,
                    expired=[self._set_aside[k].id for k in expired],
                    keep=self._max_history != 0,
                )
        with self._applying():
            for k in expired:
                del self._set_aside[k]
            if set_aside is not None:
                examples.remove(set_aside)
                self._store_remove(set_aside)
                self._thresholds.pop(set_aside.id, None)
                if self._max_history != 0:
                    self._set_aside[new.id] = set_aside
            examples.append(new)
            self._thresholds[new.id] = self.threshold_of(new)
            self._store_add(new)
            self._next_id += 1
        return ExampleRef(label, new.id, examples.index(new))

    def _expired_history(self, label: str, adding: bool) -> list[int]:
        """Keys of ``_set_aside`` (replacer ids) of ``label``'s history that learning one
        more example (``adding``: one more set aside) pushes past ``max_history``: the
        oldest first."""
        if self._max_history is None:
            return []
        keys = sorted(k for k, e in self._set_aside.items() if e.label == label)
        excess = len(keys) + int(adding) - self._max_history
        return keys[: max(0, min(excess, len(keys)))]

    @property
    def history(self) -> dict[str, int]:
        """Set-aside examples kept per gesture (see ``max_history``)."""
        counts = dict.fromkeys(self._memory, 0)
        for example in self._set_aside.values():
            counts[example.label] = counts.get(example.label, 0) + 1
        return counts

    # ------------------------------------------------------------------ state (for the library)
    def held_examples(self) -> dict[int, Example]:
        """Every example in memory, active or set aside, by id (a new dict)."""
        held = {e.id: e for examples in self._memory.values() for e in examples}
        held.update((e.id, e) for e in self._set_aside.values())
        return held

    def set_aside_examples(self) -> dict[int, Example]:
        """The history :meth:`undo_last_learned` can bring back: the id of each learned
        example that set another aside -> the example it set aside (a new dict, in the
        order they were set aside)."""
        return dict(self._set_aside)

    def adopt(
        self,
        order: list[str],
        active: list[Example],
        set_aside: dict[int, Example],
        next_id: int,
    ) -> None:
        """Make memory ``active`` (examples of the gestures in teaching ``order``) and
        ``set_aside`` (replacer id -> example), with ``next_id`` the next example's id: as
        another process left the library (:class:`~gesturebot.recognition.GestureLibrary`
        calls it to take in others' changes). The examples kept (same objects) keep their
        place in the engine's store, the others are added or removed one by one. Raises
        ``ValueError`` (memory unchanged) if the state is not one a recogniser can hold:
        a gesture without its demonstration first, more than ``max_examples`` examples,
        examples of different D."""
        memory: dict[str, list[Example]] = {label: [] for label in order}
        for example in sorted(active, key=lambda e: e.id):
            memory[example.label].append(example)
        for label, examples in memory.items():
            if not examples or examples[0].source != "demonstration":
                raise ValueError(f"gesture {label!r} has no demonstration first")
            if len(examples) > self._max_examples:
                raise ValueError(
                    f"gesture {label!r} holds {len(examples)} examples, more than "
                    f"max_examples={self._max_examples}"
                )
        dims = {e.sequence.shape[1] for e in active}
        if len(dims) > 1:
            raise ValueError(f"examples have different D: {sorted(dims)}")
        old = {e.id: e for examples in self._memory.values() for e in examples}
        new = {e.id: e for e in active}
        removed = [e for k, e in old.items() if new.get(k) is not e]
        added = [e for k, e in new.items() if old.get(k) is not e]
        # the store's slots are gesture positions: kept only if the old order is a prefix
        kept_order = list(self._memory) == order[: len(self._memory)]
        if not kept_order:
            self._index.clear()
        for example in removed:
            self._store_remove(example)
            self._thresholds.pop(example.id, None)
        self._memory = memory
        for example in added:
            self._thresholds[example.id] = self.threshold_of(example)
            self._store_add(example)
        self._set_aside = dict(set_aside)
        self._next_id = next_id
        self._version += 1

    def restore(self, active: list[Example], set_aside: dict[int, Example], next_id: int) -> None:
        """Install loaded state: ``active`` examples in teaching order (the gestures' order
        is that of their first example), ``set_aside`` and ``next_id`` as for
        :meth:`adopt`, which this is from the memory held (for a fresh recogniser: an
        empty one). :meth:`GestureLibrary.load <gesturebot.recognition.GestureLibrary.load>`
        uses it. Raises ``ValueError`` as :meth:`adopt`."""
        order = list(dict.fromkeys(example.label for example in active))
        self.adopt(order, active, set_aside, next_id)

    # the test suite builds memories straight from examples through this name
    _restore = restore

    # ------------------------------------------------------------------ persistence
    @classmethod
    def open(
        cls,
        path: str | os.PathLike[str],
        *,
        readonly: bool = False,
        write_timeout: float | None = None,
        **settings: Any,
    ) -> Recognizer:
        """A recogniser bound to the library at ``path``: every change is committed to it.

        A new (or empty) file is created with ``settings``. An existing library is loaded
        with the settings it was built with; a setting passed here that differs from the
        stored one raises ``ValueError`` (copy the memory with
        :meth:`GestureLibrary.load` and :meth:`GestureLibrary.save` to change it).
        Use as a context manager, or call :meth:`close`.

        Several processes may bind recognisers to one library: each takes in the others'
        changes before its decisions and changes (:meth:`refresh`), and their writes take
        turns, first come, first served. ``write_timeout``: seconds a change waits for its
        turn before it raises ``LibraryError`` and changes nothing (default
        ``gesturebot.recognition.library.DEFAULT_WRITE_TIMEOUT``, 10 s).
        """
        # the one use of the library module here, deferred: the library is built on the
        # recogniser (it imports this module), not the other way round
        from .library import DEFAULT_WRITE_TIMEOUT, GestureLibrary

        timeout = DEFAULT_WRITE_TIMEOUT if write_timeout is None else write_timeout
        library = GestureLibrary.open(path, readonly=readonly, write_timeout=timeout)
        try:
            fresh = cls(**settings)  # validates the settings before anything is written
            if readonly and library.is_empty():
                raise ValueError(f"{library.path} holds no gesture library to open read-only")
            # an existing library is read without a write (its folder may be read-only);
            # an empty one is created in one transaction (two processes racing: one wins)
            if readonly or not library.is_empty() or not library.initialise(fresh):
                # options that are not stored with the memory (how this process searches
                # and tells the time) are this process's to choose: pass them on
                recognizer = library.load(
                    clock=fresh._clock, exact_costs=fresh._exact_costs, pruning=fresh._pruning
                )
                if settings:
                    stored = recognizer.settings()
                    wanted = cls(**merge_settings(stored, settings)).settings()
                    diff = [k for k in stored if stored[k] != wanted[k]]
                    if diff:
                        raise ValueError(
                            f"{library.path} was built with "
                            + ", ".join(f"{k}={stored[k]!r}" for k in diff)
                            + "; asked for "
                            + ", ".join(f"{k}={wanted[k]!r}" for k in diff)
                        )
            else:
                recognizer = fresh
        except BaseException:
            library.close()
            raise
        recognizer._library = library
        return recognizer

    def refresh(self) -> bool:
        """Take in what other processes wrote to the bound library; True if anything
        changed. :meth:`classify`, :meth:`recognize` and every change do it themselves;
        call it to see others' changes in :attr:`gestures` or :meth:`examples` between
        decisions. Cheap when nothing changed (one query); otherwise only the examples
        this recogniser does not hold are read. Unbound: False. Raises
        ``LibraryError`` if the file cannot be read or was replaced by a library of
        other settings."""
        if self._library is None:
            return False
        return self._library.refresh(self)

    def close(self) -> None:
        """Close the bound library, if any (the recogniser stays usable in memory)."""
        if self._library is not None:
            self._library.close()
            self._library = None

    def __enter__(self) -> Recognizer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ internals
    @contextmanager
    def _writing(self) -> Iterator[ChangeWriter | None]:
        """The change of a bound recogniser as one library transaction (its turn, then the
        others' changes taken in, then the rows through the yielded writer); None when
        unbound. The caller changes memory after the block: a raise leaves it as it was."""
        if self._library is None:
            yield None
            return
        with self._library.write(self) as tx:
            yield tx

    @contextmanager
    def _applying(self) -> Iterator[None]:
        """The memory side of a change the bound library has committed. Should it fail
        midway (it has no reason to: MemoryError, say), memory is emptied and the library
        told, so that the next refresh or change reads the whole file back."""
        try:
            yield
        except BaseException:
            if self._library is not None:
                self._memory, self._set_aside, self._thresholds = {}, {}, {}
                self._index.clear()
                self._version += 1
                self._library.unsync()
            raise

    def _examples_of(self, label: str) -> list[Example]:
        try:
            return self._memory[label]
        except KeyError:
            known = ", ".join(repr(k) for k in self._memory) or "none"
            raise KeyError(f"unknown gesture {label!r} (known: {known})") from None

    def _check_sequence(self, sequence: object, name: str, *, early: bool = False) -> np.ndarray:
        """``sequence`` as a checked (N, D) array. ``early``: a check before a bound
        recogniser has taken in the file, so D is not held against the gestures it holds
        (another process may have changed them); the check after it does."""
        return as_sequence(
            sequence,
            name,
            min_frames=self._min_frames,
            max_frames=self._max_frames,
            dims=None if early and self._library is not None else self.dims,
            max_abs=MAX_ABS_VALUE,
        )
