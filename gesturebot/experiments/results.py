"""The results of a simulated study: one :class:`CommandResult` per command, gathered in a
:class:`StudyResult` with the paper's Table I (:meth:`StudyResult.rates`), Table II
(:meth:`StudyResult.table_ii`) and Fig. 4 (:meth:`StudyResult.fig4`). Outcomes are those of
:func:`~gesturebot.experiments.outcomes.outcome`."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .outcomes import mean_cost_table

__all__ = ["CommandResult", "StudyResult"]


@dataclass
class CommandResult:
    user: int
    index: int  # the command's number for this user, from 1
    gesture: str  # what was performed
    expected: str | None  # the behaviour it means (None: an everyday motion)
    outcome: str  # "tp", "fp", "fn", "tn" (everyday motion not recognised)
    label: str | None  # what was recognised
    cost: float | None
    costs: dict[str, float]
    examples_before: int  # stored examples of the expected gesture before the command
    time: float
    reason: str | None = None  # why nothing ran (None: a behaviour ran)
    bystander: bool = False  # a bystander's command: a negative, whoever it meant

    @property
    def everyday(self) -> bool:
        """The user's own negative: an everyday motion, a half or never-taught gesture."""
        return self.expected is None and not self.bystander


@dataclass
class StudyResult:
    scenario: str
    seed: int
    users: int
    commands: list[CommandResult] = field(default_factory=list)
    taught: dict[int, list[str]] = field(default_factory=dict)
    user_lost: int = 0
    reacquired: int = 0
    collisions: int = 0  # control steps in which the robot touched a person
    path_stops: int = 0  # behaviours the path guard stopped (someone in the way)
    everyday_seconds: float = 0.0
    simulated_seconds: float = 0.0

    def rates(self) -> dict[str, float]:
        cmds = [c for c in self.commands if c.expected is not None]
        n = len(cmds)
        count = {k: sum(c.outcome == k for c in cmds) for k in ("tp", "fp", "fn")}
        return {
            "commands": n,
            "true_positive": count["tp"] / n if n else math.nan,
            "false_positive": count["fp"] / n if n else math.nan,
            "false_negative": count["fn"] / n if n else math.nan,
        }

    def table_ii(self, gestures: list[str]) -> np.ndarray:
        """Mean J by executed gesture (rows) and known gesture (columns), (G, G)."""
        return mean_cost_table(((c.gesture, c.costs) for c in self.commands if not c.bystander),
                               gestures)  # fmt: skip

    def fig4(self) -> dict[str, dict[int, float]]:
        """Mean J of the right gesture by the number of its stored examples."""
        out: dict[str, dict[int, list[float]]] = {}
        for c in self.commands:
            if c.expected is None or c.expected not in c.costs:
                continue
            j = c.costs[c.expected]
            if math.isfinite(j):
                out.setdefault(c.gesture, {}).setdefault(c.examples_before, []).append(j)
        return {g: {k: float(np.mean(v)) for k, v in sorted(d.items())} for g, d in out.items()}

    def negatives(self) -> dict[str, int]:
        """The acts that ask for nothing — everyday motions, half and untaught gestures
        (``everyday``) and bystanders' commands (``bystander``) — and how many of them the
        robot acted on; ``false_positives`` is the one count of every behaviour run that
        nobody asked for: commands answered with the wrong behaviour, negatives included."""
        everyday = [c for c in self.commands if c.everyday]
        bystander = [c for c in self.commands if c.bystander]
        return {
            "everyday": len(everyday),
            "everyday_accepted": sum(c.outcome == "fp" for c in everyday),
            "bystander": len(bystander),
            "bystander_accepted": sum(c.outcome == "fp" for c in bystander),
            "false_positives": sum(c.outcome == "fp" for c in self.commands),
        }

    def everyday_false_positives_per_hour(self) -> float | None:
        fp = sum(c.outcome == "fp" for c in self.commands if c.everyday)
        if self.everyday_seconds <= 0:
            return None
        return fp / (self.everyday_seconds / 3600.0)
