"""A small demonstration of the recogniser on synthetic hand trajectories.

It follows the paper's protocol (§V.A) without a simulator: each simulated user teaches
the four gestures once, then gives 16 commands (each gesture four times, in a seeded
random order); every accepted command is learned. It prints each decision, then the
analogues of the paper's Table I (classification ratios), Table II (average cost J of
each executed gesture against each known gesture) and Fig. 4 (average cost of the right
gesture against the number of examples it had).

The trajectories come from :mod:`gesturebot.synthetic`, not from a tracker, so these
numbers check the recogniser's logic, not the paper's claim about robots; the
simulated study of a later issue replaces this as the project's main job.
"""

from __future__ import annotations

import sys
from collections import defaultdict
from dataclasses import dataclass, field
from typing import TextIO

import numpy as np

from ..paper import PAPER_TABLE_I, PAPER_TABLE_II
from ..recognition import DEFAULT_BAND, Recognizer
from ..synthetic import PAPER_GESTURES, perform, random_user
from .outcomes import mean_cost_table, outcome


@dataclass
class DemoResult:
    """Counts and averages of one demonstration run."""

    commands: int = 0
    true_positive: int = 0
    false_negative: int = 0
    false_positive: int = 0
    # (executed gesture, {known gesture: J}) per command
    samples: list[tuple[str, dict[str, float]]] = field(default_factory=list)
    # number of examples of the executed gesture -> list of its J
    cost_by_examples: dict[int, list[float]] = field(default_factory=lambda: defaultdict(list))

    def rate(self, name: str) -> float:
        return getattr(self, name) / self.commands if self.commands else float("nan")

    def table_ii(self) -> np.ndarray:
        return mean_cost_table(self.samples, PAPER_GESTURES)


def run_demo(
    users: int = 10,
    seed: int = 0,
    commands_per_gesture: int = 4,
    band: int | None = DEFAULT_BAND,
    out: TextIO | None = None,
    verbose: bool = True,
) -> DemoResult:
    """Run the synthetic protocol for ``users`` users from ``seed``; print to ``out``."""
    out = sys.stdout if out is None else out
    rng = np.random.default_rng(seed)
    result = DemoResult()
    for user in range(users):
        style = random_user(rng)
        recognizer = Recognizer(band=band, clock=lambda: 0.0, exact_costs=True)  # Table II
        for name in PAPER_GESTURES:
            recognizer.teach(name, perform(name, rng, style))
        order = [g for g in PAPER_GESTURES for _ in range(commands_per_gesture)]
        rng.shuffle(order)
        if verbose:
            print(f"user {user + 1}: taught {', '.join(PAPER_GESTURES)}", file=out)
        for k, name in enumerate(order, start=1):
            x = perform(name, rng, style)
            before = len(recognizer.examples(name))
            r = recognizer.recognize(x)
            result.commands += 1
            result.samples.append((name, dict(r.costs)))
            result.cost_by_examples[before].append(r.costs[name])
            verdict = outcome(name, r.label if r.accepted else None)
            if verdict == "tp":
                result.true_positive += 1
                verdict = "recognised"
            elif verdict == "fp":
                result.false_positive += 1
                verdict = f"WRONG: taken as {r.label}"
            else:
                result.false_negative += 1
                verdict = "not recognised"
            if verbose:
                print(
                    f"  command {k:2d}: performed {name:<20} J = {r.cost:5.3f}  {verdict}"
                    f"{'  (learned)' if r.learned else ''}",
                    file=out,
                )
    _print_summary(result, users, out)
    return result


def _print_summary(result: DemoResult, users: int, out: TextIO) -> None:
    print(f"\n{users} synthetic users, {result.commands} commands", file=out)
    print("Table I (ratios)       ours    paper", file=out)
    for key in ("true_positive", "false_negative", "false_positive"):
        print(f"  {key:<20} {result.rate(key):6.3f}  {PAPER_TABLE_I[key]:6.3f}", file=out)
    print("Table II (average J; rows executed, columns known; paper in brackets)", file=out)
    ours = result.table_ii()
    for i, name in enumerate(PAPER_GESTURES):
        cells = "  ".join(f"{ours[i, j]:4.2f} [{PAPER_TABLE_II[i, j]:4.2f}]" for j in range(4))
        print(f"  {i + 1} {name:<20} {cells}", file=out)
    print("Fig. 4 (average J of the right gesture by examples held)", file=out)
    for count in sorted(result.cost_by_examples):
        costs = result.cost_by_examples[count]
        plural = "s" if count != 1 else " "
        print(f"  {count} example{plural}: {np.mean(costs):5.3f}  (n={len(costs)})", file=out)
