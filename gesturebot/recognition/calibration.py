"""The library's own negatives, for calibrated acceptance rules (:mod:`.rules`).

Per known gesture, the lowest normalised cost J that any *negative* reaches against it:
the other gestures' stored examples, and unknown gestures spliced from the other
gestures' demonstrations (the first half of one's, the second half of another's; at most
:data:`MAX_SPLICES`, chosen deterministically). :class:`Calibration` keeps the result for
one state of memory and the DTW distances behind it, so that after a change of memory
only the distances that involve new examples or splices are computed again.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from .dtw import dtw_kernel
from .values import Example

__all__ = ["MAX_SPLICES", "Calibration", "splices"]

#: Spliced negatives a calibration uses at most (:meth:`Calibration.of`).
MAX_SPLICES = 200

#: A negative: its key (for reusing distances), the gestures it must not be compared
#: with (its own), and its frames (N, D).
Negative = tuple[tuple, tuple[str, ...], np.ndarray]


def splices(memory: Mapping[str, Sequence[Example]]) -> list[Negative]:
    """Synthetic negatives: first half of one demonstration, second half of another's.

    ``memory`` maps each gesture, in teaching order, to its examples (the demonstration
    first). At most :data:`MAX_SPLICES` ordered pairs of demonstrations, chosen by a
    generator seeded with the number of pairs (so the same gestures give the same
    splices); each is keyed ``("s", first id, second id)``.
    """
    demos = [exs[0] for exs in memory.values()]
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


class Calibration:
    """The calibration of one recogniser's memory, recomputed only when memory changed.

    Holds the last result with the memory version it was computed for, and the DTW
    distances (negative key, template id) -> distance of the last computation, which the
    next one reuses.
    """

    def __init__(self) -> None:
        self._result: tuple[int, dict[str, float]] | None = None
        self._distances: dict[tuple, float] = {}

    def of(
        self,
        memory: Mapping[str, Sequence[Example]],
        thresholds: Mapping[int, float],
        band: int,
        version: int,
    ) -> dict[str, float]:
        """Per gesture of ``memory`` (label -> examples, teaching order), the lowest J any
        negative reaches against its examples; ``inf`` for a gesture with no negative.

        ``thresholds`` maps example ids to their threshold (eq. 3, units of the DTW
        distance); ``band`` is the kernels' R in frames (-1: none, see
        :func:`._validate.as_band`); ``version`` identifies the state of memory: the same
        version returns the same dict without computing anything.
        """
        if self._result is not None and self._result[0] == version:
            return self._result[1]
        negatives = [(("e", e.id), (e.label,), e.sequence)
                     for exs in memory.values() for e in exs]  # fmt: skip
        negatives += splices(memory)
        old, fresh = self._distances, {}
        result: dict[str, float] = {}
        for label, templates in memory.items():
            best = math.inf
            for key, source, seq in negatives:
                if label in source:  # its own examples, and splices holding half of it
                    continue
                for t in templates:
                    k = (key, t.id)
                    d = old.get(k)
                    if d is None:
                        d = float(dtw_kernel(seq, t.sequence, band))
                    fresh[k] = d
                    best = min(best, d / thresholds[t.id])
            result[label] = best
        self._distances = fresh
        self._result = (version, result)
        return result
