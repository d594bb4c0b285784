"""What the experiments count, defined once: a command's outcome and the paper's Table II.

Every experiment — the simulated study, the soak, the sweep, the demo, drift — scores a
command the same way, on what the robot *did*: the behaviour that ran (the study and the
soak: a ``behaviour_started`` event of the loop) or, where no loop runs (the sweep, the
demo, drift: the recogniser on segments), the gesture the recogniser accepted.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence

import numpy as np

__all__ = ["OUTCOMES", "mean_cost_table", "outcome"]

#: The four outcomes: true positive, false positive, false negative, true negative.
OUTCOMES = ("tp", "fp", "fn", "tn")


def outcome(expected: str | None, done: str | None) -> str:
    """The outcome of one command.

    ``expected``: what the person meant (a gesture or behaviour name), None for a motion
    that means nothing (an everyday motion, a never-taught look-alike); ``done``: what the
    robot did — the behaviour that ran, or the gesture accepted — None for nothing.

    * ``"tp"``: the expected one was done;
    * ``"fp"``: something else was done (for a motion meaning nothing: anything);
    * ``"fn"``: nothing was done for a command;
    * ``"tn"``: nothing was done for a motion meaning nothing.
    """
    if done is None:
        return "fn" if expected is not None else "tn"
    return "tp" if done == expected else "fp"


def mean_cost_table(samples: Iterable[tuple[str, Mapping[str, float]]],
                    gestures: Sequence[str]) -> np.ndarray:  # fmt: skip
    """The paper's Table II: mean normalised cost J by executed gesture (rows) and known
    gesture (columns), shape (G, G) for the G ``gestures``; NaN where no finite J was seen.

    ``samples``: (executed gesture, {known gesture: J}) for every command measured.
    """
    index = {g: i for i, g in enumerate(gestures)}
    total = np.zeros((len(gestures), len(gestures)))
    count = np.zeros((len(gestures), len(gestures)), dtype=np.int64)
    for executed, costs in samples:
        i = index.get(executed)
        if i is None:
            continue
        for known, j in costs.items():
            k = index.get(known)
            if k is not None and j is not None and math.isfinite(j):
                total[i, k] += j
                count[i, k] += 1
    with np.errstate(invalid="ignore"):
        return np.where(count > 0, total / np.maximum(count, 1), np.nan)
