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
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

from ._validate import finite_float

__all__ = [
    "AcceptanceRule",
    "Decision",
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


_REGISTRY: dict[str, Callable[..., AcceptanceRule]] = {"paper": PaperRule}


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
