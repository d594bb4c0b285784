"""The one-shot, online-learning 1-NN DTW recogniser of the paper (§III).

A gesture is known once it has been demonstrated once (:meth:`Recognizer.teach`). An input
is compared with every stored example of every gesture; the cost against an example is
``J = DTW(input, example) / threshold(example)`` (eqs. 3–5); each gesture's cost is its
best example's; an acceptance rule (the paper's by default: lowest J, accepted iff J < 1)
makes the decision. :meth:`Recognizer.recognize` keeps an accepted input as a new example
of its gesture (online learning), up to ``max_examples`` per gesture.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager, suppress
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np

from ._validate import as_band, as_sequence, finite_float, positive_int
from .dtw import _dtw_kernel
from .engine import SearchResult, TemplateStore
from .errors import LibraryLockedError
from .replacement import REPLACEMENT_POLICIES, choose_replaced
from .rules import AcceptanceRule, make_rule
from .thresholds import PAPER_OFFSET, PAPER_SLOPE

if TYPE_CHECKING:
    from .library import GestureLibrary, LibraryWrite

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
#: The configuration ``gesturebot sweep`` chose beyond the paper (docs/sweep.md): body-frame
#: hands and their motion, the rule calibrated on the library's own negatives.
#: ``Recognizer(**RECOMMENDED)``; the paper's values stay the defaults.
RECOMMENDED: dict = {"band": 10, "features": "body_velocity", "rule": "calibrated",
                     "rule_params": {"factor": 1.0, "ratio": 0.9}}  # fmt: skip
#: Spliced negatives a calibrated rule's calibration uses at most (:meth:`Recognizer.calibration`).
MAX_SPLICES = 200
#: Shortest sequence the recogniser takes; a single frame is a pose, not a gesture.
DEFAULT_MIN_FRAMES = 2

#: Largest feature magnitude the recogniser takes. Hand positions are metres from the
#: torso; anything near this is a tracker or unit error, and far larger values would
#: overflow the threshold (eq. 3) and make J undefined.
MAX_ABS_VALUE = 1e6

#: Upper limits of the threshold line's coefficients (eq. 3); the paper's are 0.47 and 11.
MAX_SLOPE = 1e6
MAX_OFFSET = 1e12

SOURCES = ("demonstration", "learned")
_MAX_LABEL = 200


@dataclass(frozen=True, eq=False, slots=True)
class Example:
    """One stored example of a gesture.

    Attributes
    ----------
    id : int
        Unique and increasing within a recogniser (and its library); later is larger.
    label : str
        The gesture it belongs to.
    sequence : float64 array (N, D), read-only
        The frames, in the units of the features (metres for the paper's).
    source : str
        ``"demonstration"`` (the take that taught the gesture) or ``"learned"``.
    created : float
        When it was stored, in seconds since the Unix epoch (from the recogniser's clock).
    accepted_cost : float or None
        The J at which it was accepted; None for the demonstration.
    """

    id: int
    label: str
    sequence: np.ndarray
    source: str
    created: float
    accepted_cost: float | None = None
    movement: float = field(init=False)

    def __post_init__(self) -> None:
        if self.source not in SOURCES:
            raise ValueError(f"source must be one of {SOURCES}, got {self.source!r}")
        # always a private copy: a view of the caller's buffer could change under us
        seq = np.array(self.sequence, dtype=np.float64, order="C", copy=True)
        seq.flags.writeable = False
        object.__setattr__(self, "sequence", seq)
        object.__setattr__(self, "movement", float(np.abs(np.diff(seq, axis=0)).sum()))

    @property
    def frames(self) -> int:
        """Number of frames N."""
        return int(self.sequence.shape[0])

    def __repr__(self) -> str:
        cost = "" if self.accepted_cost is None else f", accepted_cost={self.accepted_cost:.3f}"
        return (
            f"Example(id={self.id}, label={self.label!r}, source={self.source!r}, "
            f"shape={self.sequence.shape}{cost})"
        )


@dataclass(frozen=True, slots=True)
class ExampleRef:
    """Which stored example: its gesture, its id, and its index among the gesture's examples."""

    label: str
    example_id: int
    index: int


@dataclass(frozen=True, slots=True)
class Gesture:
    """A known gesture: its label and its examples (the demonstration first, then by age)."""

    label: str
    examples: tuple[Example, ...]

    @property
    def demonstration(self) -> Example:
        """The example that taught the gesture (never dropped)."""
        return self.examples[0]


@dataclass(frozen=True, slots=True)
class Recognition:
    """The outcome of classifying one input.

    Attributes
    ----------
    label : str or None
        The recognised gesture; None when the input is rejected.
    accepted : bool
        Whether the acceptance rule took the candidate.
    cost : float
        The normalised cost J of ``candidate``'s nearest example: for the paper's rule the
        lowest J over all examples (``inf`` when nothing is known).
    costs : Mapping[str, float]
        Best J per known gesture, in teaching order.
    candidate : str or None
        The gesture the rule considered (the lowest J for the paper's rule), even when
        rejected; None when nothing is known.
    nearest : ExampleRef or None
        The stored example of ``candidate`` with the lowest J.
    distance : float
        DTW distance to ``nearest`` (units of the features).
    threshold : float
        Threshold of ``nearest`` (eq. 3), so ``cost == distance / threshold``.
    reason : str
        One sentence saying why it was accepted or rejected.
    learned : ExampleRef or None
        Set by :meth:`Recognizer.recognize` when the input was kept as a new example.
    exact : frozenset of str
        The gestures whose entry in ``costs`` is their exact best J. The candidate's always
        is. With the default pruning and the paper's rule only the lowest J is computed
        exactly; every other gesture's entry is then a lower bound of its best J (its
        true J is at least that, and above ``cost``). Pass ``exact_costs=True`` to the
        recogniser to have every cost exact.
    """

    label: str | None
    accepted: bool
    cost: float
    costs: Mapping[str, float]
    candidate: str | None
    nearest: ExampleRef | None
    distance: float
    threshold: float
    reason: str
    learned: ExampleRef | None = None
    exact: frozenset[str] = frozenset()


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
    ) -> None:
        as_band(band)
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
        self._slope = finite_float(slope, "slope", minimum=0.0)
        self._offset = finite_float(offset, "offset", minimum=0.0, strict=True)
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
        # the engine's store, kept in step with memory (None: build on next search)
        self._store: tuple[TemplateStore, list[Example | None], dict[int, int]] | None = None
        # memory changes bump the version; the calibration (for calibrated rules) and its
        # DTW distances (negative key, template id) -> distance are reused across versions
        self._version = 0
        self._calibrated: tuple[int, dict[str, float]] | None = None
        self._negative_distances: dict[tuple, float] = {}
        #: Diagnostics of the last pruned search (a :class:`SearchResult`), or None.
        self.last_search: SearchResult | None = None
        self._memory: dict[str, list[Example]] = {}
        # example id of a learned example -> the example it set aside (for undo)
        self._set_aside: dict[int, Example] = {}
        self._thresholds: dict[int, float] = {}
        self._next_id = 1
        self._library: GestureLibrary | None = None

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
    def library(self) -> GestureLibrary | None:
        """The library every change is written to, if the recogniser is bound to one."""
        return self._library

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
            self._store = None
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
        band = as_band(self._band)
        if not self._memory:
            costs: dict[str, float] = {}
            nearest: dict[str, tuple[int, Example, float]] = {}
            exact: frozenset[str] = frozenset()
        elif self._pruning or (
            self._pruning is None and len(self._thresholds) >= ENGINE_MIN_EXAMPLES
        ):
            costs, nearest, exact = self._search_pruned(seq, band)
        else:
            costs, nearest, exact = self._search_plain(seq, band)
        if getattr(self._rule, "needs_calibration", False):
            calibration = MappingProxyType(self.calibration())
            decision = self._rule.decide(MappingProxyType(costs), calibration)
        else:
            decision = self._rule.decide(MappingProxyType(costs))
        if decision.candidate is None:
            return Recognition(
                None, False, math.inf, MappingProxyType(costs), None, None, math.inf, math.nan,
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
            costs=MappingProxyType(costs),
            candidate=decision.candidate,
            nearest=ExampleRef(decision.candidate, example.id, index),
            distance=distance,
            threshold=self._thresholds[example.id],
            reason=decision.reason,
            exact=exact,
        )

    def calibration(self) -> dict[str, float]:
        """Per known gesture, the lowest J that any negative of the library reaches against
        it: the other gestures' stored examples, and unknown gestures spliced from the other
        gestures' demonstrations (the first half of one's, the second half of another's; at
        most :data:`MAX_SPLICES`, chosen deterministically). For calibrated acceptance rules
        (:mod:`gesturebot.recognition.rules`); ``inf`` for a gesture with no negative.

        Recomputed after each change of memory; DTW distances already computed are reused,
        so learning one example costs about (examples + splices) DTWs.
        """
        if self._calibrated is not None and self._calibrated[0] == self._version:
            return self._calibrated[1]
        band = as_band(self._band)
        negatives = [(("e", e.id), (e.label,), e.sequence)
                     for exs in self._memory.values() for e in exs]  # fmt: skip
        negatives += self._splices()
        old, fresh = self._negative_distances, {}
        result: dict[str, float] = {}
        for label, templates in self._memory.items():
            best = math.inf
            for key, source, seq in negatives:
                if label in source:  # its own examples, and splices holding half of it
                    continue
                for t in templates:
                    k = (key, t.id)
                    d = old.get(k)
                    if d is None:
                        d = float(_dtw_kernel(seq, t.sequence, band))
                    fresh[k] = d
                    best = min(best, d / self._thresholds[t.id])
            result[label] = best
        self._negative_distances = fresh
        self._calibrated = (self._version, result)
        return result

    def _splices(self) -> list[tuple[tuple, tuple[str, str], np.ndarray]]:
        """Synthetic negatives: first half of one demonstration, second half of another's."""
        demos = [exs[0] for exs in self._memory.values()]
        pairs = [(a, b) for a in demos for b in demos if a.label != b.label]
        if len(pairs) > MAX_SPLICES:
            rng = np.random.default_rng(len(pairs))  # deterministic for a set of gestures
            pairs = [pairs[i] for i in sorted(rng.choice(len(pairs), MAX_SPLICES, False))]
        out = []
        for a, b in pairs:
            seq = np.concatenate([a.sequence[: max(1, len(a.sequence) // 2)],
                                  b.sequence[len(b.sequence) // 2 :]])  # fmt: skip
            out.append((("s", a.id, b.id), (a.label, b.label), seq))
        return out

    def _search_plain(
        self, seq: np.ndarray, band: int
    ) -> tuple[dict[str, float], dict[str, tuple[int, Example, float]], frozenset[str]]:
        """Reference path: every example's full DTW, one call each; every cost exact."""
        costs: dict[str, float] = {}
        nearest: dict[str, tuple[int, Example, float]] = {}
        for label, examples in self._memory.items():
            best_j = math.inf
            best: tuple[int, Example, float] | None = None
            for index, example in enumerate(examples):
                distance = float(_dtw_kernel(seq, example.sequence, band))
                j = distance / self._thresholds[example.id]
                if best is None or j < best_j:
                    best_j, best = j, (index, example, distance)
            assert best is not None  # every gesture has its demonstration
            costs[label], nearest[label] = best_j, best
        self.last_search = None
        return costs, nearest, frozenset(costs)

    def _search_pruned(
        self, seq: np.ndarray, band: int
    ) -> tuple[dict[str, float], dict[str, tuple[int, Example, float]], frozenset[str]]:
        """The batch engine: exact best J (per gesture, or overall when the rule allows)."""
        store, refs, _ = self._template_store()
        per_gesture = self._exact_costs or getattr(self._rule, "needs_all_costs", True)
        result = store.search(seq, band, per_slot=per_gesture)
        self.last_search = result
        labels = list(self._memory)
        costs: dict[str, float] = {}
        nearest: dict[str, tuple[int, Example, float]] = {}
        if per_gesture:
            for g, label in enumerate(labels):
                k, j = result.best(store.slots, g)
                costs[label] = j
                nearest[label] = self._nearest_of(refs[k], float(result.distances[k]))
            return costs, nearest, frozenset(labels)
        k, best = result.best(store.scope_all, 0)
        winner = store.slots[k]
        for g, label in enumerate(labels):
            if g == winner:
                costs[label] = best
                nearest[label] = self._nearest_of(refs[k], float(result.distances[k]))
                continue
            # Not computed exactly: report a lower bound of its true best J that keeps the
            # winner first. A gesture taught before the winner lost the tie-break, so its J
            # is strictly above the best; one taught after may equal it.
            bound = float(result.bounds[store.slots == g].min())
            floor = best if g > winner else math.nextafter(best, math.inf)
            costs[label] = max(bound, floor)
        return costs, nearest, frozenset((labels[winner],))

    def _nearest_of(self, example: Example | None, distance: float) -> tuple[int, Example, float]:
        assert example is not None  # a removed template is never the best
        return self._memory[example.label].index(example), example, distance

    def _template_store(self) -> tuple[TemplateStore, list[Example | None], dict[int, int]]:
        """The examples as one contiguous store: built on first use, then kept in step.

        Teaching, learning and undo add and remove single templates (O(M·D)); ``forget``
        and loading rebuild it, and so does a store whose dead slots pile up.
        """
        if self._store is None:
            sequences, thresholds, slots, ranks, refs = [], [], [], [], []
            for g, examples in enumerate(self._memory.values()):
                for example in examples:
                    sequences.append(example.sequence)
                    thresholds.append(self._thresholds[example.id])
                    slots.append(g)
                    ranks.append(example.id)
                    refs.append(example)
            store = TemplateStore(sequences, np.array(thresholds), np.array(slots),
                                  dtype=self._storage, band=as_band(self._band),
                                  ranks=np.array(ranks))  # fmt: skip
            self._store = (store, refs, {e.id: k for k, e in enumerate(refs)})
        return self._store

    def _store_add(self, example: Example) -> None:
        self._version += 1
        if self._store is None:
            return
        store, refs, where = self._store
        slot = list(self._memory).index(example.label)
        k = store.add(example.sequence, self._thresholds[example.id], slot, example.id)
        refs.append(example)
        where[example.id] = k

    def _store_remove(self, example: Example) -> None:
        self._version += 1
        if self._store is None:
            return
        store, refs, where = self._store
        k = where.pop(example.id)
        refs[k] = None
        if store.dead + 1 > max(16, store.count // 3) or len(where) == 0:
            self._store = None  # compact: rebuild on the next search
            return
        store.remove(k)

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
        ref = self._learn(result.label, seq, result.cost, missing_ok=True)
        return result if ref is None else replace(result, learned=ref)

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
                set_aside = choose_replaced(self._replacement, candidates, new, as_band(self._band))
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
        from .library import DEFAULT_WRITE_TIMEOUT, GestureLibrary

        timeout = DEFAULT_WRITE_TIMEOUT if write_timeout is None else write_timeout
        library = GestureLibrary.open(path, readonly=readonly, write_timeout=timeout)
        try:
            fresh = cls(**settings)  # validates the settings before anything is written
            if readonly and library.is_empty():
                raise ValueError(f"{library.path} holds no gesture library to open read-only")
            # an existing library is read without a write (its folder may be read-only);
            # an empty one is created in one transaction (two processes racing: one wins)
            if readonly or not library.is_empty() or not library._initialise(fresh):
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
    def _writing(self) -> Iterator[LibraryWrite | None]:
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
                self._store = None
                self._version += 1
                self._library._unsync()
            raise

    def _held(self) -> dict[int, Example]:
        """Every example in memory, active or set aside, by id (for the library)."""
        held = {e.id: e for examples in self._memory.values() for e in examples}
        held.update((e.id, e) for e in self._set_aside.values())
        return held

    def _adopt(
        self,
        order: list[str],
        active: list[Example],
        set_aside: dict[int, Example],
        next_id: int,
    ) -> None:
        """Make memory ``active`` (examples of the gestures in teaching ``order``) and
        ``set_aside`` (replacer id -> example), as another process left the library: the
        examples kept (same objects) keep their place in the engine's store, the others
        are added or removed one by one. Raises ``ValueError`` (memory unchanged) if the
        state is not one a recogniser can hold."""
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
            self._store = None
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

    def _restore(self, active: list[Example], set_aside: dict[int, Example], next_id: int) -> None:
        """Install loaded state (used by :class:`GestureLibrary`): examples in teaching
        order; the same as taking in a library's state (:meth:`_adopt`)."""
        order = list(dict.fromkeys(example.label for example in active))
        self._adopt(order, active, set_aside, next_id)
