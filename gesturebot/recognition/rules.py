"""Acceptance rules: from the best cost J per known gesture to a decision.

A rule is any object with a ``name``, a ``params()`` dict (JSON-serialisable, so the
rule can be stored in a :class:`~gesturebot.recognition.GestureLibrary`) and
``decide(costs) -> Decision``. Rules are registered by name so that scenario files and
stored libraries can refer to them; the paper's rule is the default.

``costs`` maps every known gesture, in teaching order, to its best (lowest) normalised
cost J over its examples. Ties in J are broken by that order.

A rule that looks only at the lowest J sets ``needs_all_costs = False``: the recogniser
then computes only the lowest J exactly and gives every other gesture a lower bound of
its J (always above the lowest), which lets the search skip most of the work. A rule
without that attribute is given every gesture's exact J.

A rule that sets ``needs_calibration = True`` is called as ``decide(costs, calibration)``:
``calibration`` maps every known gesture to the lowest J that any *negative* of the
library reaches against it — the other gestures' stored examples and synthetic unknown
gestures spliced from their demonstrations (the first half of one, the second half of
another, as Jackknife calibrates its rejection threshold) — computed by the recogniser
from its memory and kept up to date as it learns (:meth:`Recognizer.calibration`).

Rules shipped:

* ``paper`` — the lowest J, accepted iff J < ``bound`` (the paper's);
* ``margin`` — also requires the best J to be at most ``ratio`` × the second-best
  gesture's J: an input about as close to two gestures is rejected, not guessed;
* ``calibrated`` — the margin test, and the best J below ``factor`` × the lowest J any
  negative reaches against that gesture: a gesture with a close neighbour in the library
  accepts only inputs closer than the neighbour's own examples come;
* ``jackknife`` — the peer's method (:mod:`.jackknife`): a rule that sets ``needs_scores``
  brings its own matcher (``make_index(band=…, slope=…, offset=…)``, given the
  recogniser's band and threshold line), which the recogniser uses instead of the paper's
  DTW and thresholds; it is called as ``decide(costs, scores)``;
* ``paper_jackknife`` — the paper's J × Jackknife's score over the lowest, on the
  ``paper_jackknife`` features (:class:`.jackknife.PaperJackknifeRule`), accepted iff below
  ``bound``: a rule with its own matcher too.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from itertools import islice
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ._validate import finite_float

__all__ = [
    "AcceptanceRule",
    "CalibratedRule",
    "Decision",
    "MarginRule",
    "PaperRule",
    "available_rules",
    "make_rule",
    "register_rule",
]


@dataclass(frozen=True, slots=True)
class Decision:
    """What a rule decided.

    ``candidate`` is the gesture the rule considered (None when nothing is known);
    ``accepted`` says whether it is taken; ``reason`` is one human-readable sentence.
    """

    candidate: str | None
    accepted: bool
    reason: str


@runtime_checkable
class AcceptanceRule(Protocol):
    """Protocol of an acceptance rule (see the module docstring)."""

    name: str

    def decide(self, costs: Mapping[str, float]) -> Decision:  # pragma: no cover - protocol
        ...

    def params(self) -> dict[str, Any]:  # pragma: no cover - protocol
        ...


def lowest(costs: Mapping[str, float]) -> tuple[str | None, float]:
    """The gesture with the lowest J (first in order on ties) and that J; (None, inf) if empty.

    A NaN cost counts as ``inf``, so it can never hide a finite one.
    """
    as_array = getattr(costs, "as_array", None)  # the engine's costs (templates.CostArray)
    if as_array is not None or len(costs) > 64:
        # one numpy pass (argmin keeps the first of ties)
        values = (np.array(as_array()) if as_array is not None
                  else np.fromiter(costs.values(), dtype=float, count=len(costs)))  # fmt: skip
        if not len(values):
            return None, math.inf
        values[np.isnan(values)] = math.inf
        i = int(np.argmin(values))
        label = costs.label_at(i) if as_array is not None else next(islice(costs, i, None))
        return label, float(values[i])
    best_label: str | None = None
    best = math.inf
    for label, cost in costs.items():
        cost = math.inf if math.isnan(cost) else cost
        if best_label is None or cost < best:
            best_label, best = label, cost
    return best_label, best


@dataclass(frozen=True, slots=True)
class PaperRule:
    """The paper's rule (§III): take the gesture with the lowest J; accept iff J < bound.

    ``bound`` is 1.0 in the paper (the DTW distance is below the template's threshold).
    """

    bound: float = 1.0
    name: str = "paper"
    #: It looks at the lowest J only (see the module docstring).
    needs_all_costs: bool = False

    def __post_init__(self) -> None:
        finite_float(self.bound, "bound", minimum=0.0, strict=True)

    def decide(self, costs: Mapping[str, float]) -> Decision:
        label, best = lowest(costs)
        if label is None:
            return Decision(None, False, "no gesture is known yet")
        if best < self.bound:
            return Decision(label, True, f"J = {best:.3f} < {self.bound:g} for {label!r}")
        return Decision(
            label, False, f"lowest J = {best:.3f} (for {label!r}) is not below {self.bound:g}"
        )

    def params(self) -> dict[str, Any]:
        return {"bound": self.bound}


def _two_lowest(costs: Mapping[str, float]) -> tuple[str | None, float, float]:
    """The best gesture, its J and the second-best gesture's J (inf when alone)."""
    label, best = lowest(costs)
    second = math.inf
    for other, cost in costs.items():
        cost = math.inf if math.isnan(cost) else cost
        if other != label and cost < second:
            second = cost
    return label, best, second


def _with_margin(label: str, best: float, second: float, limit: float, ratio: float,
                 over: str) -> Decision:  # fmt: skip
    """Accept ``label`` iff ``best < limit`` (else ``over`` is the reason) and ``best <=
    ratio · second``."""
    if not best < limit:
        return Decision(label, False, over)
    if best > ratio * second:
        return Decision(label, False, f"J = {best:.3f} for {label!r} is not clear of the next "
                                      f"gesture's {second:.3f}")  # fmt: skip
    return Decision(label, True, f"J = {best:.3f} < {limit:.3f} for {label!r}, next {second:.3f}")


def _ratio(value: float) -> None:
    finite_float(value, "ratio", minimum=0.0, strict=True)
    if value > 1.0:
        raise ValueError(f"ratio must be in (0, 1], got {value}")


@dataclass(frozen=True, slots=True)
class MarginRule:
    """The paper's test, and a margin: accept the lowest J iff ``J < bound`` and
    ``J <= ratio · J_second`` (the second-best gesture's best J). ``ratio`` 1 is the
    paper's rule; lower rejects inputs that are nearly as close to another gesture."""

    bound: float = 1.0
    ratio: float = 0.8
    name: str = "margin"
    needs_all_costs: bool = True

    def __post_init__(self) -> None:
        finite_float(self.bound, "bound", minimum=0.0, strict=True)
        _ratio(self.ratio)

    def decide(self, costs: Mapping[str, float]) -> Decision:
        label, best, second = _two_lowest(costs)
        if label is None:
            return Decision(None, False, "no gesture is known yet")
        over = f"lowest J = {best:.3f} (for {label!r}) is not below {self.bound:g}"
        return _with_margin(label, best, second, self.bound, self.ratio, over)

    def params(self) -> dict[str, Any]:
        return {"bound": self.bound, "ratio": self.ratio}


@dataclass(frozen=True, slots=True)
class CalibratedRule:
    """Calibrated per library: accept the lowest J iff ``J < bound``, ``J <= ratio ·
    J_second`` and ``J < factor · N_g``, where ``N_g`` is the lowest J that any negative
    of the library (other gestures' examples, splices of their demonstrations) reaches
    against gesture g (see the module docstring)."""

    bound: float = 1.0
    factor: float = 0.8
    ratio: float = 0.8
    name: str = "calibrated"
    needs_all_costs: bool = True
    needs_calibration: bool = True

    def __post_init__(self) -> None:
        finite_float(self.bound, "bound", minimum=0.0, strict=True)
        finite_float(self.factor, "factor", minimum=0.0, strict=True)
        _ratio(self.ratio)

    def decide(self, costs: Mapping[str, float],
               calibration: Mapping[str, float] | None = None) -> Decision:  # fmt: skip
        label, best, second = _two_lowest(costs)
        if label is None:
            return Decision(None, False, "no gesture is known yet")
        negative = math.inf if calibration is None else calibration.get(label, math.inf)
        limit = min(self.bound, self.factor * negative)
        over = (f"J = {best:.3f} for {label!r} is not below {limit:.3f} (nearest negative "
                f"{negative:.3f})")  # fmt: skip
        return _with_margin(label, best, second, limit, self.ratio, over)

    def params(self) -> dict[str, Any]:
        return {"bound": self.bound, "factor": self.factor, "ratio": self.ratio}


def _jackknife(**params: Any) -> AcceptanceRule:
    """The peer's rule (:mod:`.jackknife`); integral parameters written as numbers on a
    command line (``jackknife:points=16``) arrive as floats and are taken as integers."""
    from .jackknife import JackknifeRule

    for key in ("points", "band", "seed"):
        value = params.get(key)
        if isinstance(value, float) and value.is_integer():
            params[key] = int(value)
    return JackknifeRule(**params)


def _paper_jackknife(**params: Any) -> AcceptanceRule:
    """The paper's DTW and Jackknife together (:class:`.jackknife.PaperJackknifeRule`);
    integral parameters written as numbers on a command line arrive as floats."""
    from .jackknife import PaperJackknifeRule

    for key in ("points", "direction_band"):
        v = params.get(key)
        if isinstance(v, float) and v.is_integer():
            params[key] = int(v)
    if params.get("peer") in (0, 1, 0.0, 1.0) and not isinstance(params.get("peer"), bool):
        params["peer"] = bool(params["peer"])  # peer=1 on a command line
    return PaperJackknifeRule(**params)


_REGISTRY: dict[str, Callable[..., AcceptanceRule]] = {
    "paper": PaperRule,
    "margin": MarginRule,
    "calibrated": CalibratedRule,
    "jackknife": _jackknife,
    "paper_jackknife": _paper_jackknife,
}


def register_rule(name: str, factory: Callable[..., AcceptanceRule]) -> None:
    """Make a rule available by ``name`` (``factory(**params)`` must build it)."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"a rule name must be a non-empty string, got {name!r}")
    if name in _REGISTRY and _REGISTRY[name] is not factory:
        raise ValueError(f"an acceptance rule named {name!r} is already registered")
    _REGISTRY[name] = factory


def available_rules() -> list[str]:
    """Names of the registered acceptance rules, sorted."""
    return sorted(_REGISTRY)


def make_rule(rule: str | AcceptanceRule, **params: Any) -> AcceptanceRule:
    """Build a rule from its registered name (and params), or return a rule object as is."""
    if isinstance(rule, str):
        try:
            factory = _REGISTRY[rule]
        except KeyError:
            raise KeyError(
                f"unknown acceptance rule {rule!r}; known rules: {', '.join(available_rules())}"
            ) from None
        try:
            return factory(**params)
        except TypeError as exc:
            raise ValueError(f"bad parameters for acceptance rule {rule!r}: {exc}") from None
    if params:
        raise ValueError("params can only be given with a rule name")
    if not isinstance(rule, AcceptanceRule):
        raise TypeError(
            f"an acceptance rule needs name, decide(costs) and params(); got {type(rule).__name__}"
        )
    return rule
