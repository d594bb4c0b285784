"""Jackknife (Taranta, Samiei, Maghoumi, Khaloo, Pittman, LaViola, CHI 2017), implemented
here from its paper — the peer the project is judged against on real people.

The method, as the paper describes it:

1. **Resampling.** A take (any D-dimensional trajectory: here the feature set's frames, e.g.
   ``jackknife`` — every joint minus the torso in the body frame, 42-D) is resampled to
   :data:`POINTS` points equally spaced *along its path* in D-space, as the $1 recogniser
   does: the speed of the performance is gone, only the path's shape stays.
2. **Direction vectors.** From one resampled point to the next, the unit vector
   (``POINTS − 1`` vectors of D components; a step of zero length gives the zero vector).
3. **DTW with an inner-product local cost**: ``1 − <q_i, t_j>`` between an input's and a
   template's direction vectors, steps (1,0), (0,1), (1,1), a Sakoe-Chiba band of
   :data:`BAND` (10 % of the points, rounded up).
4. **Correction factors** (after the complexity-invariant distance): the input's and the
   template's per-component absolute path length (Σ |Δ| over the resampled points, one
   number per component) and bounding-box extent (max − min per component), each
   normalised to a unit vector; the score is the DTW cost × 1 / <abs_q, abs_t> ×
   1 / <bb_q, bb_t> (the inner products are clipped at :data:`MIN_INNER` so the factors
   stay finite: a take that moves along nothing a template moves along gets a large score,
   not an infinite one). Lower is better.
5. **1-NN**: the input is the gesture of the template with the lowest score.
6. **Rejection** with a per-template threshold set from synthetic data: *negatives*
   spliced from the library's demonstrations (a random piece of one gesture's
   demonstration followed by a random piece of another's, the second moved to continue
   where the first ends) and *positives* made from the template itself by stochastic
   resampling along its path (gesture path stochastic resampling, GPSR, by the same
   authors: :data:`GPSR_POINTS` + :data:`GPSR_DROP` points at random spacing, a few
   dropped, the unit vectors between the rest laid end to end). The counts and the GPSR
   settings are the published training's (:data:`NEGATIVES`, :data:`POSITIVES`, 4 points,
   2 dropped, variance 0.25): at 4 points a variation is as coarse as a person's own from
   one take to the next (docs/recognition.md says why 16 rejected a third of real people's
   right answers). The threshold is the score that maximises F_β (β = 1) between the
   template's positive and negative scores. An input is accepted iff its best score is
   below that template's threshold.

In the project's terms the threshold plays the role of eq. 3: ``J = score / threshold``,
so "accepted iff J < 1" holds as for every other rule. Use it as
``Recognizer(features="jackknife", rule="jackknife", max_examples=1)`` (the named
configuration ``jackknife``: the peer as published does not learn online); with
``max_examples`` above 1 every learned example becomes a template with its own
threshold. The synthetic data are drawn from a generator seeded by the rule's ``seed``
and the library's content, so a run replays exactly.

Choices the paper leaves open, made here (docs/recognition.md): the joints are taken
relative to the torso in the body frame (a robot that turns does not see the gesture
change); no z-score normalisation (a still joint's noise would become as large as a
moving one's); :data:`NEGATIVES` splices are shared by every template and drawn from the
demonstrations only (so learning one example costs one template's scores, not the whole
library's); :data:`POSITIVES` per template.

numpy only (the batch DTW over fixed-length sequences is a few hundred vector steps; the
synthetic positives are made in batches and every synthetic take is resampled with every
dimension at once).
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ._validate import finite_float, positive_int
from .rules import Decision

__all__ = [
    "BAND",
    "NEGATIVES",
    "PAPER_COLUMNS",
    "POINTS",
    "POSITIVES",
    "FusedIndex",
    "JackknifeIndex",
    "JackknifeRule",
    "PaperJackknifeRule",
    "Prepared",
    "batch_dtw",
    "best_threshold",
    "correction_vectors",
    "direction_vectors",
    "prepare",
    "resample_path",
    "scores",
]

#: Points a take is resampled to along its path (the paper's default for most devices).
POINTS = 16
#: Sakoe-Chiba half-width over the direction vectors: 10 % of the points, rounded up.
BAND = 2
#: Synthetic negatives spliced from the demonstrations (shared by all templates): the
#: published training's count.
NEGATIVES = 1000
#: Synthetic positives per template (stochastic resamplings of it): the published count.
POSITIVES = 1000
#: Lowest inner product of the correction vectors (caps each factor at 1 / MIN_INNER).
MIN_INNER = 0.01
#: F_β's β for the threshold (1: precision and recall weigh the same).
BETA = 1.0
#: GPSR: the points a synthetic positive keeps (the published training's n), the variance
#: of its random spacing and the points it drops (:func:`gpsr`).
GPSR_POINTS = 4
GPSR_VARIANCE = 0.25
GPSR_DROP = 2
#: Scores of at most this many (input, template, cell) triples at once (memory bound).
_CHUNK_CELLS = 4_000_000


def resample_path(x: np.ndarray, n: int = POINTS) -> np.ndarray:
    """``n`` points (n, D) equally spaced along the polyline ``x`` (N, D), first and last
    included. A take that does not move (path length 0) gives its first point n times."""
    x = np.asarray(x, dtype=np.float64)
    return _along(x, np.linspace(0.0, 1.0, n))


def _along(x: np.ndarray, fractions: np.ndarray) -> np.ndarray:
    """Points of polyline ``x`` (N, D) at the given fractions of its length (K,)."""
    seg = np.linalg.norm(np.diff(x, axis=0), axis=1)
    total = float(seg.sum())
    if len(x) < 2 or total <= 1e-12:
        return np.repeat(x[:1], len(fractions), axis=0)
    s = np.concatenate([[0.0], np.cumsum(seg)]) / total
    out = np.empty((len(fractions), x.shape[1]))
    for d in range(x.shape[1]):
        out[:, d] = np.interp(fractions, s, x[:, d])
    return out


def _along_batch(x: np.ndarray, fractions: np.ndarray) -> np.ndarray:
    """Points of each polyline ``x`` (B, N, D) at ``fractions`` (B, K) of its length:
    (B, K, D), every dimension in one pass. For synthetic data only (its last bits may
    differ from :func:`_along`'s per-dimension ``np.interp``); a polyline of length 0
    gives its first point."""
    seg = np.linalg.norm(np.diff(x, axis=1), axis=2)  # (B, N-1)
    total = seg.sum(axis=1, keepdims=True)
    s = np.concatenate([np.zeros((len(x), 1)), np.cumsum(seg, axis=1)], axis=1)
    s = s / np.where(total > 1e-12, total, 1.0)
    n = x.shape[1]
    idx = np.empty(fractions.shape, dtype=np.int64)
    for b in range(len(x)):
        idx[b] = np.searchsorted(s[b], fractions[b], side="right") - 1
    idx = np.clip(idx, 0, n - 2)
    lo = np.take_along_axis(s, idx, axis=1)
    hi = np.take_along_axis(s, idx + 1, axis=1)
    w = np.clip(np.divide(fractions - lo, hi - lo, out=np.zeros_like(lo), where=hi > lo), 0, 1)
    a = np.take_along_axis(x, idx[..., None], axis=1)
    b = np.take_along_axis(x, idx[..., None] + 1, axis=1)
    out = a + w[..., None] * (b - a)
    still = total[:, 0] <= 1e-12
    out[still] = x[still, :1]
    return out


def _prepared_batch(points: np.ndarray) -> list[Prepared]:
    """Direction and correction vectors of resampled takes ``points`` (B, n, D)."""
    d = np.diff(points, axis=1)
    norm = np.linalg.norm(d, axis=2, keepdims=True)
    vec = np.divide(d, norm, out=np.zeros_like(d), where=norm > 1e-12)
    out = []
    for k in range(len(points)):
        a, b = correction_vectors(points[k])
        out.append(Prepared(vec[k], a, b))
    return out


def direction_vectors(points: np.ndarray) -> np.ndarray:
    """Unit vectors (n − 1, D) from each point (n, D) to the next; zero for a zero step."""
    d = np.diff(points, axis=0)
    norm = np.linalg.norm(d, axis=1, keepdims=True)
    return np.divide(d, norm, out=np.zeros_like(d), where=norm > 1e-12)


def correction_vectors(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The unit-normalised per-component absolute path length and bounding-box extent
    (each (D,)) of resampled points (n, D); zero vectors for a take that does not move."""
    out = []
    for v in (np.abs(np.diff(points, axis=0)).sum(axis=0), np.ptp(points, axis=0)):
        norm = float(np.linalg.norm(v))
        out.append(v / norm if norm > 1e-12 else np.zeros_like(v))
    return out[0], out[1]


@dataclass(frozen=True, slots=True)
class Prepared:
    """A take as Jackknife compares it: direction vectors (n − 1, D) and the two
    correction vectors (D,)."""

    vectors: np.ndarray
    abs_length: np.ndarray
    extent: np.ndarray


def prepare(sequence: np.ndarray, n: int = POINTS) -> Prepared:
    """Resample ``sequence`` (N, D) along its path to n points; its direction and
    correction vectors."""
    points = resample_path(sequence, n)
    a, b = correction_vectors(points)
    return Prepared(direction_vectors(points), a, b)


def batch_dtw(cost: np.ndarray, band: int) -> np.ndarray:
    """DTW over local-cost matrices ``cost`` (..., n, m): the least sum of local costs on a
    path of steps (1,0), (0,1), (1,1) from (0, 0) to (n−1, m−1) within the slanted band
    |j − i·(m−1)/(n−1)| ≤ band (the project's band, docs/recognition.md). Shape (...)."""
    n, m = cost.shape[-2:]
    acc = np.full(cost.shape, np.inf)
    slope = (m - 1) / (n - 1) if n > 1 else 0.0
    for i in range(n):
        centre = i * slope
        lo = max(0, math.ceil(centre - band - 1e-9))
        hi = min(m - 1, math.floor(centre + band + 1e-9))
        for j in range(lo, hi + 1):
            c = cost[..., i, j]
            if i == 0 and j == 0:
                acc[..., 0, 0] = c
                continue
            best = np.full(cost.shape[:-2], np.inf)
            if i > 0:
                best = np.minimum(best, acc[..., i - 1, j])
                if j > 0:
                    best = np.minimum(best, acc[..., i - 1, j - 1])
            if j > 0:
                best = np.minimum(best, acc[..., i, j - 1])
            acc[..., i, j] = c + best
    return acc[..., n - 1, m - 1]


def scores(
    inputs: Sequence[Prepared] | Prepared,
    vectors: np.ndarray,
    abs_length: np.ndarray,
    extent: np.ndarray,
    band: int = BAND,
) -> np.ndarray:
    """Jackknife scores (S, K) of S inputs against K templates stacked as ``vectors``
    (K, n−1, D), ``abs_length`` and ``extent`` (K, D); (K,) for one input. Lower is closer."""
    one = isinstance(inputs, Prepared)
    batch = [inputs] if one else list(inputs)
    q = np.stack([p.vectors for p in batch])  # (S, n-1, D)
    local = 1.0 - np.einsum("sid,kjd->skij", q, vectors)
    dtw = batch_dtw(local, band)  # (S, K)
    qa = np.stack([p.abs_length for p in batch])
    qb = np.stack([p.extent for p in batch])
    fa = 1.0 / np.maximum(qa @ abs_length.T, MIN_INNER)
    fb = 1.0 / np.maximum(qb @ extent.T, MIN_INNER)
    out = dtw * fa * fb
    return out[0] if one else out


def _chunked_scores(inputs: Sequence[Prepared], vectors: np.ndarray, abs_length: np.ndarray,
                    extent: np.ndarray, band: int = BAND) -> np.ndarray:  # fmt: skip
    """:func:`scores` (S, K) in chunks of inputs, so that memory stays bounded."""
    cells = max(1, len(vectors) * vectors.shape[1] ** 2)
    step = max(1, _CHUNK_CELLS // cells)
    parts = [scores(list(inputs[i : i + step]), vectors, abs_length, extent, band)
             for i in range(0, len(inputs), step)]  # fmt: skip
    return np.concatenate(parts) if parts else np.empty((0, len(vectors)))


def best_threshold(positives: np.ndarray, negatives: np.ndarray, beta: float = BETA) -> float:
    """The threshold that maximises F_β when scores below it are taken as the template's:
    midway between the score it keeps last and the next score above (ties: the lowest).
    With no negatives, just above the largest positive; with no positives, 0."""
    pos = np.sort(np.asarray(positives, dtype=np.float64))
    neg = np.sort(np.asarray(negatives, dtype=np.float64))
    if len(pos) == 0:
        return 0.0
    if len(neg) == 0:
        return float(pos[-1]) * 1.0001 + 1e-9
    values = np.unique(np.concatenate([pos, neg]))
    tp = np.searchsorted(pos, values, side="right")  # kept at threshold just above value
    fp = np.searchsorted(neg, values, side="right")
    b2 = beta * beta
    f = (1 + b2) * tp / np.maximum((1 + b2) * tp + b2 * (len(pos) - tp) + fp, 1)
    k = int(np.argmax(f))
    above = values[k + 1] if k + 1 < len(values) else values[k] * 1.0001 + 1e-9
    return float((values[k] + above) / 2.0)


def _rng(seed: int, arrays: Sequence[np.ndarray]) -> np.random.Generator:
    h = zlib.crc32(np.asarray(seed, dtype=np.int64).tobytes())
    for a in arrays:
        h = zlib.crc32(np.ascontiguousarray(a, dtype=np.float64).tobytes(), h)
    return np.random.default_rng(h)


def splice_negatives(
    demos: Sequence[np.ndarray], count: int, rng: np.random.Generator, n: int = POINTS
) -> list[Prepared]:
    """``count`` synthetic unknown gestures: a random piece (30–70 % of its frames) of one
    demonstration followed by a random piece of another's (another gesture's when there are
    two or more), the second moved to continue where the first ends."""
    out = []
    if not demos:
        return out
    for _ in range(count):
        a = int(rng.integers(len(demos)))
        b = int(rng.integers(len(demos) - 1)) if len(demos) > 1 else 0
        if len(demos) > 1 and b >= a:
            b += 1
        parts = []
        for k in (a, b):
            x = demos[k]
            length = max(2, round(len(x) * rng.uniform(0.3, 0.7)))
            start = int(rng.integers(0, max(1, len(x) - length + 1)))
            parts.append(x[start : start + length])
        second = parts[1] - parts[1][0] + parts[0][-1]
        path = np.concatenate([parts[0], second[1:]])[None]
        out += _prepared_batch(_along_batch(path, np.linspace(0.0, 1.0, n)[None]))
    return out


def gpsr(sequence: np.ndarray, count: int, rng: np.random.Generator, n: int = POINTS,
         points: int = GPSR_POINTS) -> list[Prepared]:  # fmt: skip
    """``count`` synthetic positives of ``sequence`` (N, D) by gesture path stochastic
    resampling (Taranta et al., UIST 2016): ``points`` + :data:`GPSR_DROP` points at random
    spacing along its path (gaps drawn from U(1, 1 + √(12 σ²)), σ² = :data:`GPSR_VARIANCE`,
    normalised to the path's length), :data:`GPSR_DROP` of them removed at random (an end
    too: a start or finish cut short), and the unit vectors between the rest laid end to
    end as a new path, which is prepared as any take (resampled to ``n`` points). With the
    published training's 4 points the variations are as coarse as a person's own from one
    take to the next (docs/recognition.md)."""
    x = np.asarray(sequence, dtype=np.float64)
    if count <= 0:
        return []
    top = math.sqrt(12.0 * GPSR_VARIANCE)
    k = points + GPSR_DROP
    gaps = 1.0 + rng.uniform(0.0, top, (count, k - 1))
    fractions = np.concatenate([np.zeros((count, 1)), np.cumsum(gaps, axis=1)], axis=1)
    fractions /= fractions[:, -1:]
    along = _along_batch(np.broadcast_to(x, (count, *x.shape)), fractions)  # (count, k, D)
    keep = np.ones((count, k), dtype=bool)
    for row in range(count):
        keep[row, rng.choice(k, GPSR_DROP, replace=False)] = False
    kept = along[keep].reshape(count, points, x.shape[1])
    d = np.diff(kept, axis=1)
    norm = np.linalg.norm(d, axis=2, keepdims=True)
    unit = np.divide(d, norm, out=np.zeros_like(d), where=norm > 1e-12)
    path = np.concatenate([np.zeros((count, 1, x.shape[1])), np.cumsum(unit, axis=1)], axis=1)
    return _prepared_batch(_along_batch(path, np.tile(np.linspace(0.0, 1.0, n), (count, 1))))


def _drop_stale(memory: Mapping[str, Sequence[Any]], prepared: dict, thresholds: dict,
                crcs: dict) -> list:  # fmt: skip
    """Every example of ``memory``; the templates and thresholds of examples no longer in
    it — or whose frames changed under the same id (a library replaced whole by another
    process) — removed from ``prepared`` and ``thresholds`` (dicts by example id);
    ``crcs`` (id → CRC-32 of the frames) brought up to date."""
    examples = [e for exs in memory.values() for e in exs]
    now = {e.id: _crc(e.sequence) for e in examples}
    for stale in set(prepared) | set(thresholds):
        if now.get(stale) != crcs.get(stale):
            prepared.pop(stale, None)
            thresholds.pop(stale, None)
    crcs.clear()
    crcs.update(now)
    return examples


def _crc(x: np.ndarray) -> int:
    return zlib.crc32(np.ascontiguousarray(x, dtype=np.float64).tobytes())


def _stacked(memory: Mapping[str, Sequence[Any]], prepared: Mapping[int, Prepared]) -> tuple:
    """(rows, vectors, abs_length, extent): every stored example as (label, index among its
    gesture's examples, example) and their templates stacked for :func:`scores` (None
    for an empty memory)."""
    rows = [(label, k, e) for label, exs in memory.items() for k, e in enumerate(exs)]
    if not rows:
        return (rows, None, None, None)
    ps = [prepared[e.id] for _, _, e in rows]
    return (rows, np.stack([p.vectors for p in ps]), np.stack([p.abs_length for p in ps]),
            np.stack([p.extent for p in ps]))  # fmt: skip


@dataclass
class JackknifeIndex:
    """One recogniser's Jackknife templates and thresholds, kept in step with its memory.

    Templates are prepared once per example (by id); the negatives are re-spliced when the
    set of demonstrations changes (a gesture taught or forgotten), and then every
    threshold is recomputed; a learned example only gets its own threshold.
    """

    points: int = POINTS
    band: int = BAND
    beta: float = BETA
    seed: int = 0
    _prepared: dict[int, Prepared] = field(default_factory=dict)
    _thresholds: dict[int, float] = field(default_factory=dict)
    _demo_key: tuple = ()
    _negatives: list[Prepared] = field(default_factory=list)
    _crcs: dict[int, int] = field(default_factory=dict)
    _version: int = -1
    _stack: tuple | None = None

    def sync(self, memory: Mapping[str, Sequence[Any]], version: int) -> None:
        """Bring templates and thresholds up to date with ``memory`` (label → examples,
        each with ``id`` and ``sequence``) at memory version ``version``."""
        if version == self._version:
            return
        examples = _drop_stale(memory, self._prepared, self._thresholds, self._crcs)
        demos = [exs[0] for exs in memory.values() if exs]
        key = tuple((e.id, self._crcs[e.id]) for e in demos)
        if key != self._demo_key:
            self._demo_key = key
            rng = _rng(self.seed, [e.sequence for e in demos])
            self._negatives = splice_negatives([e.sequence for e in demos], NEGATIVES, rng,
                                               self.points)  # fmt: skip
            self._thresholds.clear()
        new = [e for e in examples if e.id not in self._thresholds]
        for e in new:
            if e.id not in self._prepared:
                self._prepared[e.id] = prepare(e.sequence, self.points)
        if new:
            self._set_thresholds(new)
        self._stack = _stacked(memory, self._prepared)
        self._version = version

    def _set_thresholds(self, examples: Sequence[Any]) -> None:
        prepared = [self._prepared[e.id] for e in examples]
        vec = np.stack([p.vectors for p in prepared])
        ab = np.stack([p.abs_length for p in prepared])
        ex = np.stack([p.extent for p in prepared])
        neg = (_chunked_scores(self._negatives, vec, ab, ex, self.band) if self._negatives
               else np.empty((0, len(examples))))  # fmt: skip
        for k, e in enumerate(examples):
            rng = _rng(self.seed + 1, [e.sequence])
            pos = _chunked_scores(gpsr(e.sequence, POSITIVES, rng, self.points), vec[k : k + 1],
                                  ab[k : k + 1], ex[k : k + 1], self.band)[:, 0]  # fmt: skip
            self._thresholds[e.id] = best_threshold(pos, neg[:, k], self.beta)

    def threshold(self, example_id: int) -> float:
        """The rejection threshold of a stored example (after :meth:`sync`)."""
        return self._thresholds[example_id]

    def search(self, sequence: np.ndarray) -> dict[str, tuple[float, int, Any, float]]:
        """Per gesture, its best template: (score, index among its examples, example,
        threshold), for ``sequence`` (N, D) (after :meth:`sync`)."""
        rows, vec, ab, ex = self._stack if self._stack is not None else ([], None, None, None)
        if not rows:
            return {}
        s = scores(prepare(sequence, self.points), vec, ab, ex, self.band)
        best: dict[str, tuple[float, int, Any, float]] = {}
        for (label, k, e), v in zip(rows, s, strict=True):
            v = float(v)
            if label not in best or v < best[label][0]:
                best[label] = (v, k, e, self._thresholds[e.id])
        return best


@dataclass(frozen=True, slots=True)
class JackknifeRule:
    """Jackknife's decision (module docstring): the gesture of the template with the
    lowest score, accepted iff that score is below the template's own threshold.

    ``costs`` are J = score / threshold of each gesture's best-scoring template; the
    candidate is chosen by the raw ``scores`` (the paper's 1-NN), not by J.
    ``points``, ``band``, ``beta``, ``seed``: the matcher's parameters (module constants
    by default).
    """

    points: int = POINTS
    band: int = BAND
    beta: float = BETA
    seed: int = 0
    name: str = "jackknife"
    #: The recogniser hands this rule its own index's scores (see Recognizer.classify).
    needs_scores: bool = True

    def __post_init__(self) -> None:
        positive_int(self.points, "points", minimum=3)
        if isinstance(self.band, bool) or not isinstance(self.band, int) or self.band < 0:
            raise ValueError(f"band must be an integer ≥ 0, got {self.band!r}")
        finite_float(self.beta, "beta", minimum=0.0, strict=True)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int):
            raise ValueError(f"seed must be an integer, got {self.seed!r}")

    def make_index(self, **_recogniser: Any) -> JackknifeIndex:
        """A fresh index for one recogniser (whose band and threshold line it ignores)."""
        return JackknifeIndex(int(self.points), int(self.band), float(self.beta), int(self.seed))

    def decide(self, costs: Mapping[str, float],
               scores: Mapping[str, float] | None = None) -> Decision:  # fmt: skip
        if not costs:
            return Decision(None, False, "no gesture is known yet")
        by = scores if scores is not None else costs
        label = min(by, key=lambda g: math.inf if math.isnan(by[g]) else by[g])
        j = costs[label]
        if j < 1.0:
            return Decision(label, True, f"Jackknife score below {label!r}'s threshold "
                                         f"(J = {j:.3f})")  # fmt: skip
        return Decision(label, False, f"best Jackknife score (for {label!r}) is not below "
                                      f"its threshold (J = {j:.3f})")  # fmt: skip

    def params(self) -> dict[str, Any]:
        return {"points": self.points, "band": self.band, "beta": self.beta, "seed": self.seed}


# -- the paper's DTW and Jackknife together -----------------------------------------------
#: Columns of the ``paper_jackknife`` features that are the paper's (hands − torso, sensor
#: frame); the rest are the ``jackknife`` set's.
PAPER_COLUMNS = 6
#: Added to every Jackknife score before the ratio to the best (an input identical to a
#: template scores 0).
_SCORE_FLOOR = 1e-6


@dataclass(frozen=True, slots=True)
class FusedScore:
    """What :class:`PaperJackknifeRule` decides with for one gesture, beside its paper J:
    ``ratio``, its rank over its J (≥ 1); with the peer's check, the peer's best score for
    the gesture (``peer_score``, its own matcher and features) and that score over the
    template's trained threshold (``peer_j``: below 1, the peer accepts); NaN without."""

    ratio: float
    peer_score: float = math.nan
    peer_j: float = math.nan


@dataclass
class _Columns:
    """A stored example seen through the peer's columns (its ``id``, ``sequence`` (N, D))."""

    id: int
    sequence: np.ndarray


@dataclass
class FusedIndex:
    """One recogniser's templates for :class:`PaperJackknifeRule`, in step with its memory.

    Per stored example: the paper's threshold (eq. 3, on its first :data:`PAPER_COLUMNS`
    columns) and its Jackknife preparation (on the rest). ``band`` is the recogniser's
    Sakoe-Chiba R as the kernels take it (-1: none), ``slope`` and ``offset`` its threshold
    line; ``points`` and ``direction_band`` Jackknife's. ``peer`` (None: none): the peer's
    own index (:class:`JackknifeIndex`, trained as published) over the same columns, for
    the rule's peer check.
    """

    band: int
    slope: float
    offset: float
    points: int = POINTS
    direction_band: int = BAND
    _prepared: dict[int, Prepared] = field(default_factory=dict)
    _thresholds: dict[int, float] = field(default_factory=dict)
    _hands: dict[int, np.ndarray] = field(default_factory=dict)
    _crcs: dict[int, int] = field(default_factory=dict)
    _version: int = -1
    _stack: tuple | None = None
    peer: JackknifeIndex | None = None

    def sync(self, memory: Mapping[str, Sequence[Any]], version: int) -> None:
        """Bring the templates up to date with ``memory`` (label → examples, each with
        ``id`` and ``sequence`` (N, 6 + D)) at memory version ``version``."""
        if version == self._version:
            return
        from .thresholds import threshold

        if self.peer is not None:
            view = {
                label: [
                    _Columns(e.id, _split(e.sequence, "a stored example")[:, PAPER_COLUMNS:])
                    for e in exs
                ]
                for label, exs in memory.items()
            }
            self.peer.sync(view, version)

        for e in _drop_stale(memory, self._prepared, self._thresholds, self._crcs):
            if e.id not in self._prepared:
                x = _split(e.sequence, "a stored example")
                self._prepared[e.id] = prepare(x[:, PAPER_COLUMNS:], self.points)
                self._hands[e.id] = np.ascontiguousarray(x[:, :PAPER_COLUMNS])
                self._thresholds[e.id] = threshold(x[:, :PAPER_COLUMNS], self.slope,
                                                   self.offset)  # fmt: skip
        for stale in set(self._hands) - set(self._prepared):
            del self._hands[stale]
        self._stack = _stacked(memory, self._prepared)
        self._version = version

    def search(self, sequence: np.ndarray) -> dict[str, tuple[float, int, Any, float, FusedScore]]:
        """Per gesture, for ``sequence`` (N, 6 + D) (after :meth:`sync`): its example of
        least paper J (the paper's DTW distance to it, its index among the gesture's
        examples, the example, its paper threshold) and its :class:`FusedScore`: the
        Jackknife ratio — the least J × ratio over its examples (:class:`PaperJackknifeRule`)
        over that least J (≥ 1), so that J × it ranks the gesture — and, with ``peer``, the
        peer's score and J."""
        from .dtw import dtw_kernel

        rows, vec, ab, ex = self._stack if self._stack is not None else ([], None, None, None)
        if not rows:
            return {}
        x = _split(sequence, "the input")
        hands = np.ascontiguousarray(x[:, :PAPER_COLUMNS])
        s = scores(prepare(x[:, PAPER_COLUMNS:], self.points), vec, ab, ex, self.direction_band)
        ratio = (s + _SCORE_FLOOR) / (float(s.min()) + _SCORE_FLOOR)
        nearest: dict[str, tuple[float, int, Any, float]] = {}  # by the paper's J
        ranked: dict[str, float] = {}  # the least J × ratio of the gesture's examples
        for (label, k, e), r in zip(rows, ratio, strict=True):
            thr = self._thresholds[e.id]
            d = float(dtw_kernel(hands, self._hands[e.id], self.band))
            if label not in nearest or d / thr < nearest[label][0] / nearest[label][3]:
                nearest[label] = (d, k, e, thr)
            ranked[label] = min(ranked.get(label, math.inf), d / thr * float(r))
        peer = self.peer.search(x[:, PAPER_COLUMNS:]) if self.peer is not None else {}
        out = {}
        for label, (d, k, e, thr) in nearest.items():
            j = d / thr
            ratio = ranked[label] / j if j > 0 else 1.0
            if label in peer:
                score, _, _, limit = peer[label]
                out[label] = (d, k, e, thr, FusedScore(ratio, score, score / limit))
            else:
                out[label] = (d, k, e, thr, FusedScore(ratio))
        return out


def _split(x: np.ndarray, what: str) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] <= PAPER_COLUMNS or (x.shape[1] - PAPER_COLUMNS) % 3:
        raise ValueError(
            f"the paper_jackknife rule needs the paper_jackknife features (6 + 3·J columns: "
            f"the paper's, then every joint's), but {what} has shape {x.shape}"
        )
    return x


@dataclass(frozen=True, slots=True)
class PaperJackknifeRule:
    """The paper's DTW and Jackknife's score together, on the ``paper_jackknife`` features.

    Each example is ranked by the paper's J (DTW over the hands, sensor frame, the
    recogniser's band, eq. 3's threshold) × its Jackknife ratio: its Jackknife score
    (direction vectors of every joint, the correction factors) over the lowest Jackknife
    score of any stored example (≥ 1; 1 for the Jackknife-nearest); a gesture ranks by its
    best-ranked example. The gesture whose example is close in *both* places wins (on the
    simulated people the two err on different pairs — the paper's on gestures at the same
    place moving differently, Jackknife's on the same moves at different places). A
    gesture's cost J is the paper's (its examples' least J, the count correction applied
    by the recogniser), and the winner is accepted iff its J is below ``bound``: the
    paper's rule decides, only the choice of gesture is Jackknife's too — a gesture the
    paper's method would accept is accepted whenever it is chosen. ``costs`` are those J;
    ``scores`` each gesture's rank over its J (≥ 1).
    No synthetic data, no threshold of Jackknife's own. ``points`` and ``direction_band``:
    Jackknife's resampling and band. (The recogniser's own per-example thresholds, eq. 3
    over all 48 columns, decide nothing under this rule; ``Recognition.threshold`` is the
    six columns' one.)

    ``peer`` (False: the rule above): the peer's check on top. The peer (Jackknife trained
    as published: :class:`JackknifeRule`, on the same columns, its own thresholds) decides
    first: when it accepts its nearest gesture, that is the answer; otherwise the gesture
    chosen above is accepted only if it is also the peer's nearest and its paper J is below
    ``bound``. So every input the peer accepts is accepted as the peer answers it, and
    beyond them only what both matchers put first and the paper's rule accepts.
    """

    bound: float = 1.0
    points: int = POINTS
    direction_band: int = BAND
    peer: bool = False
    name: str = "paper_jackknife"
    #: The recogniser hands this rule its own index's matches (see Recognizer.classify).
    needs_scores: bool = True

    def __post_init__(self) -> None:
        finite_float(self.bound, "bound", minimum=0.0, strict=True)
        positive_int(self.points, "points", minimum=3)
        if (isinstance(self.direction_band, bool) or not isinstance(self.direction_band, int)
                or self.direction_band < 0):  # fmt: skip
            raise ValueError(f"direction_band must be an integer ≥ 0, got {self.direction_band!r}")
        if not isinstance(self.peer, bool):
            raise ValueError(f"peer must be true or false, got {self.peer!r}")

    def make_index(self, band: int = -1, slope: float = 0.47, offset: float = 11.0) -> FusedIndex:
        """A fresh index for one recogniser of Sakoe-Chiba ``band`` (kernel form, -1: none)
        and threshold line ``slope``, ``offset``."""
        return FusedIndex(
            int(band),
            float(slope),
            float(offset),
            int(self.points),
            int(self.direction_band),
            peer=JackknifeIndex() if self.peer else None,
        )

    def decide(
        self, costs: Mapping[str, float], scores: Mapping[str, FusedScore] | None = None
    ) -> Decision:
        """``costs``: each gesture's paper J; ``scores``: its :class:`FusedScore` (what
        :meth:`FusedIndex.search` gives; without, the gestures rank by J alone)."""
        if not costs:
            return Decision(None, False, "no gesture is known yet")
        fused = scores if scores is not None else {}

        def rank(g: str) -> float:
            v = costs[g] * fused[g].ratio if g in fused else costs[g]
            return math.inf if math.isnan(v) else v

        label = min(costs, key=rank)
        j = costs[label]
        peer = {g: f for g, f in fused.items() if not math.isnan(f.peer_score)} if self.peer else {}
        if peer:
            nearest = min(peer, key=lambda g: peer[g].peer_score)
            if peer[nearest].peer_j < 1.0:
                why = f"the peer accepts {nearest!r} (its J = {peer[nearest].peer_j:.3f})"
                return Decision(nearest, True, why)
            if nearest == label and j < self.bound:
                why = f"{label!r} first for both matchers, J = {j:.3f} below {self.bound:g}"
                return Decision(label, True, why)
            if nearest != label:
                why = f"the peer's nearest is {nearest!r}"
            else:
                why = f"J = {j:.3f} not below {self.bound:g}"
            text = f"nearest by paper J × Jackknife ratio: {label!r}; the peer rejects it: {why}"
            return Decision(label, False, text)
        if j < self.bound:
            return Decision(label, True, f"nearest by paper J × Jackknife ratio: {label!r}, "
                                         f"J = {j:.3f} below {self.bound:g}")  # fmt: skip
        return Decision(label, False, f"nearest by paper J × Jackknife ratio: {label!r}, "
                                      f"J = {j:.3f} not below {self.bound:g}")  # fmt: skip

    def params(self) -> dict[str, Any]:
        out = {"bound": self.bound, "points": self.points, "direction_band": self.direction_band}
        if self.peer:  # a rule without the check keeps the settings it always had
            out["peer"] = True
        return out
