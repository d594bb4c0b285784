"""The library's own negatives, for calibrated acceptance rules (:mod:`.rules`).

Per known gesture, the lowest normalised cost J that any *negative* reaches against it:
the other gestures' stored examples, and unknown gestures spliced from the other
gestures' demonstrations (the first half of one's, the second half of another's; at most
:data:`MAX_SPLICES`, chosen deterministically). :class:`Calibration` keeps the result for
one state of memory and the DTW distances behind it, so that after a change of memory
only the distances that involve new examples or splices are computed again.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from .dtw import dtw_kernel
from .engine import pair_distances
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
    splices); each is keyed ``("s", first id, second id)``. The pairs are counted, not
    listed (pair p is demonstration p // (G − 1) with the p % (G − 1)-th of the others),
    so a library of thousands of gestures costs no more than one of ten.
    """
    demos = [exs[0] for exs in memory.values()]
    g = len(demos)
    count = g * (g - 1)
    if count > MAX_SPLICES:
        rng = np.random.default_rng(count)  # deterministic for a set of gestures
        chosen = sorted(int(p) for p in rng.choice(count, MAX_SPLICES, False))
    else:
        chosen = range(count)
    out = []
    for p in chosen:
        first, other = divmod(p, g - 1)
        a, b = demos[first], demos[other if other < first else other + 1]
        seq = np.concatenate([a.sequence[: max(1, len(a.sequence) // 2)],
                              b.sequence[len(b.sequence) // 2 :]])  # fmt: skip
        out.append((("s", a.id, b.id), (a.label, b.label), seq))
    return out


#: Below this many DTWs to compute, one kernel call each; above, one batch on all cores.
_BATCH_MIN = 64


class Calibration:
    """The calibration of one recogniser's memory, recomputed only when memory changed.

    Holds the last result with the memory version it was computed for, and the DTW
    distances of every (negative, template) pair of the last computation — a matrix with
    its row keys and column ids — which the next one reuses: after learning one example
    only its column and its own row are computed, in one batch on all cores
    (:func:`~.engine.pair_distances`). Everything else is array work, so a library of a
    thousand gestures calibrates without a Python loop over its pairs.
    """

    def __init__(self) -> None:
        self._result: tuple[int, dict[str, float]] | None = None
        self._rows: dict[tuple, int] = {}
        self._cols: dict[int, int] = {}
        self._matrix = np.empty((0, 0))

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
        labels = list(memory)
        if not labels:
            self._result = (version, {})
            return {}
        position = {label: g for g, label in enumerate(labels)}
        templates = [e for exs in memory.values() for e in exs]
        owner = np.array([position[e.label] for e in templates], dtype=np.int64)
        threshold = np.array([thresholds[e.id] for e in templates])
        negatives = [(("e", e.id), (e.label,), e.sequence) for e in templates]
        negatives += splices(memory)
        first = np.array([position[src[0]] for _, src, _ in negatives], dtype=np.int64)
        second = np.array([position[src[-1]] for _, src, _ in negatives], dtype=np.int64)
        # a negative is never compared with its own gestures' templates
        own = (owner[None, :] == first[:, None]) | (owner[None, :] == second[:, None])
        matrix = np.full(own.shape, np.nan)
        old_rows = np.array([self._rows.get(key, -1) for key, _, _ in negatives], dtype=np.int64)
        old_cols = np.array([self._cols.get(e.id, -1) for e in templates], dtype=np.int64)
        r, c = np.flatnonzero(old_rows >= 0), np.flatnonzero(old_cols >= 0)
        if r.size and c.size:
            matrix[np.ix_(r, c)] = self._matrix[np.ix_(old_rows[r], old_cols[c])]
        rows, cols = np.nonzero(np.isnan(matrix) & ~own)
        if rows.size >= _BATCH_MIN:
            matrix[rows, cols] = pair_distances([q for _, _, q in negatives],
                                                [e.sequence for e in templates], rows, cols,
                                                band)  # fmt: skip
        else:
            for a, b in zip(rows.tolist(), cols.tolist(), strict=True):
                matrix[a, b] = float(dtw_kernel(negatives[a][2], templates[b].sequence, band))
        self._rows = {key: k for k, (key, _, _) in enumerate(negatives)}
        self._cols = {e.id: k for k, e in enumerate(templates)}
        self._matrix = matrix
        costs = np.where(own, np.inf, matrix / threshold[None, :])
        per_template = costs.min(axis=0) if costs.shape[0] else np.full(len(templates), np.inf)
        starts = np.flatnonzero(np.r_[True, owner[1:] != owner[:-1]])
        per_gesture = np.minimum.reduceat(per_template, starts)
        result = dict(zip(labels, per_gesture.tolist(), strict=True))
        self._result = (version, result)
        return result
