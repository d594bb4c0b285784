"""The recogniser's values: stored examples, gestures and the outcome of a decision.

Plain frozen dataclasses with no behaviour beyond checking and describing themselves, so
that every other module of the recognition core (the recogniser, its calibration, its
template index, the library, the replacement policies) can use them without importing
the recogniser.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

__all__ = ["SOURCES", "Example", "ExampleRef", "Gesture", "Recognition"]

#: Where an example came from: the take that taught its gesture, or an accepted input.
SOURCES = ("demonstration", "learned")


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
        Set by :meth:`~gesturebot.recognition.Recognizer.recognize` when the input was
        kept as a new example.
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
