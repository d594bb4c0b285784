"""The recogniser's template index: its examples as one search-engine store, and the
two ways of finding each gesture's nearest example.

:class:`TemplateIndex` keeps a :class:`~.engine.TemplateStore` in step with the
recogniser's memory: built from memory on the first pruned search, then updated one
template at a time as examples are learned, set aside or undone (O(M·D) each), and
dropped (to be rebuilt) when the gestures' order changes or dead slots pile up.
:meth:`TemplateIndex.search` asks the engine; :func:`search_plain` is the reference path,
one full DTW per example, that the recogniser uses for small memories.

Both take memory as the recogniser holds it: ``memory`` maps each gesture label, in
teaching order, to its examples (the demonstration first), and ``thresholds`` maps each
example id to its threshold (eq. 3, in the units of the DTW distance). Both return
``(costs, nearest, exact)``: the best J per gesture, ``label -> (index among the gesture's
examples, example, DTW distance)`` for the gestures whose cost is exact, and the set of
those gestures.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from types import MappingProxyType

import numpy as np

from .dtw import dtw_kernel
from .engine import SearchResult, TemplateStore
from .values import Example

__all__ = ["CostArray", "Nearest", "SearchOutcome", "TemplateIndex", "read_only", "search_plain"]

#: A gesture's nearest example: its index among the gesture's examples, the example,
#: and its DTW distance to the input.
Nearest = tuple[int, Example, float]
#: Best J per gesture, the nearest example of each gesture whose J is exact, and those
#: gestures.
SearchOutcome = tuple[Mapping[str, float], Mapping[str, Nearest], frozenset[str]]
#: The built store, the example of each template (None: removed) and each example's
#: template index.
Built = tuple[TemplateStore, list[Example | None], dict[int, int]]


def read_only(costs: Mapping[str, float]) -> Mapping[str, float]:
    """``costs`` as a read-only mapping: a :class:`CostArray` as it is (it is read-only
    already, and its array stays reachable for the rules), anything else behind a
    :class:`types.MappingProxyType`."""
    return costs if isinstance(costs, CostArray) else MappingProxyType(costs)


class CostArray(Mapping[str, float]):
    """A read-only ``label -> J`` mapping backed by one float64 array: what a search of
    the batch engine returns as its costs, so that a query's Python work does not grow
    with the number of gestures (a dict of 1000 costs took 0.1 ms a query, a third of
    what ``classify`` added to the engine's search).

    ``labels`` (K,) in teaching order, ``values`` (K,) their J, ``positions`` each
    label's index (shared between searches while the gestures stay the same). Reading
    one cost is a dict lookup and an array read; :meth:`as_array` gives the values
    without copying (the rules' numpy pass); iterating gives the labels in order.
    """

    __slots__ = ("_dict", "_labels", "_positions", "_values")

    def __init__(self, labels: Sequence[str], values: np.ndarray,
                 positions: Mapping[str, int]) -> None:  # fmt: skip
        self._labels, self._values, self._positions = labels, values, positions
        self._values.setflags(write=False)
        self._dict: dict[str, float] | None = None

    def __getitem__(self, label: str) -> float:
        return float(self._values[self._positions[label]])

    def __contains__(self, label: object) -> bool:
        return label in self._positions

    def __iter__(self):
        return iter(self._labels)

    def __len__(self) -> int:
        return len(self._labels)

    def as_array(self) -> np.ndarray:
        """The costs (K,) in label order, read-only."""
        return self._values

    def label_at(self, i: int) -> str:
        """The i-th label (teaching order)."""
        return self._labels[i]

    def _as_dict(self) -> dict[str, float]:
        if self._dict is None:
            self._dict = dict(zip(self._labels, self._values.tolist(), strict=True))
        return self._dict

    def items(self):
        return self._as_dict().items()

    def values(self):
        return self._as_dict().values()

    def keys(self):
        return self._as_dict().keys()

    def get(self, label, default=None):
        i = self._positions.get(label)
        return default if i is None else float(self._values[i])

    def __eq__(self, other: object) -> bool:
        if isinstance(other, Mapping):
            return self._as_dict() == dict(other.items())
        return NotImplemented

    __hash__ = None  # a mapping: unhashable, like dict

    def __repr__(self) -> str:
        return f"CostArray({self._as_dict()!r})"


def search_plain(
    memory: Mapping[str, Sequence[Example]],
    thresholds: Mapping[int, float],
    seq: np.ndarray,
    band: int,
) -> SearchOutcome:
    """Reference path: every example's full DTW, one call each; every cost exact.

    ``seq`` is the checked input (N, D) float64, ``band`` the kernels' R (-1: none).
    """
    costs: dict[str, float] = {}
    nearest: dict[str, Nearest] = {}
    for label, examples in memory.items():
        best_j = math.inf
        best: Nearest | None = None
        for index, example in enumerate(examples):
            distance = float(dtw_kernel(seq, example.sequence, band))
            j = distance / thresholds[example.id]
            if best is None or j < best_j:
                best_j, best = j, (index, example, distance)
        assert best is not None  # every gesture has its demonstration
        costs[label], nearest[label] = best_j, best
    return costs, nearest, frozenset(costs)


class TemplateIndex:
    """A recogniser's examples as one contiguous :class:`~.engine.TemplateStore`.

    Parameters
    ----------
    storage : "float64" or "float32"
        How the store holds the frames.
    band : int
        The kernels' R in frames (-1: no band) the store is built for.

    The store's slots are the gestures' positions in teaching order, and each template's
    rank is its example id (ties go to the gesture taught first, then its oldest example,
    as on the plain path).
    """

    def __init__(self, storage: str, band: int) -> None:
        self._storage = storage
        self._band = band
        self._built: Built | None = None
        self._label_cache: tuple[list[str], dict[str, int]] = ([], {})
        self._label_source: object = None

    def _labels(self, memory: Mapping[str, Sequence[Example]]) -> tuple[list[str], dict[str, int]]:
        """The gestures' labels in teaching order and each one's position, kept between
        searches. Gestures are only ever added at the end (teaching) or the store is
        cleared (forgetting, loading): so the same memory of the same size has the same
        labels."""
        labels, positions = self._label_cache
        if len(labels) != len(memory) or self._label_source is not memory:
            labels = list(memory)
            positions = {label: i for i, label in enumerate(labels)}
            self._label_cache, self._label_source = (labels, positions), memory
        return labels, positions

    @property
    def built(self) -> Built | None:
        """The store with its examples, or None until the next search builds it."""
        return self._built

    def clear(self) -> None:
        """Drop the store; the next search rebuilds it from memory."""
        self._built = None
        self._label_cache, self._label_source = ([], {}), None

    def store(
        self, memory: Mapping[str, Sequence[Example]], thresholds: Mapping[int, float]
    ) -> Built:
        """The examples as one contiguous store: built on first use, then kept in step.

        Teaching, learning and undo add and remove single templates (O(M·D)); ``forget``
        and loading rebuild it, and so does a store whose dead slots pile up.
        """
        if self._built is None:
            sequences, values, slots, ranks, refs = [], [], [], [], []
            for g, examples in enumerate(memory.values()):
                for example in examples:
                    sequences.append(example.sequence)
                    values.append(thresholds[example.id])
                    slots.append(g)
                    ranks.append(example.id)
                    refs.append(example)
            store = TemplateStore(sequences, np.array(values), np.array(slots),
                                  dtype=self._storage, band=self._band,
                                  ranks=np.array(ranks))  # fmt: skip
            self._built = (store, refs, {e.id: k for k, e in enumerate(refs)})
        return self._built

    def add(self, example: Example, slot: int, threshold: float) -> None:
        """Add ``example`` of the gesture at position ``slot`` (teaching order), whose
        threshold is ``threshold``; nothing to do while the store is not built."""
        if self._built is None:
            return
        store, refs, where = self._built
        k = store.add(example.sequence, threshold, slot, example.id)
        refs.append(example)
        where[example.id] = k

    def remove(self, example: Example) -> None:
        """Take ``example`` out of later searches (or drop the store when dead slots
        pile up: the next search then rebuilds it)."""
        if self._built is None:
            return
        store, refs, where = self._built
        k = where.pop(example.id)
        refs[k] = None
        if store.dead + 1 > max(16, store.count // 3) or len(where) == 0:
            self._built = None  # compact: rebuild on the next search
            return
        store.remove(k)

    def search(
        self,
        memory: Mapping[str, Sequence[Example]],
        thresholds: Mapping[int, float],
        seq: np.ndarray,
        band: int,
        per_gesture: bool,
    ) -> tuple[SearchOutcome, SearchResult]:
        """The batch engine: the exact best J per gesture (``per_gesture``) or overall.

        ``seq`` is the checked input (N, D) float64, ``band`` the kernels' R (-1: none).
        Overall, only the winner's J is exact; every other gesture's cost is a lower
        bound of its best J that keeps the winner first. Returns the outcome and the
        engine's diagnostics.
        """
        store, refs, _ = self.store(memory, thresholds)
        result = store.search(seq, band, per_slot=per_gesture)
        labels, positions = self._labels(memory)
        if per_gesture:
            winners, _ = result.grouped(store.slots, len(labels))
            if (winners < 0).any():  # cannot happen: the best of a slot is never pruned
                raise RuntimeError("search left a gesture without an exact cost")
            costs = CostArray(labels, result.costs[winners], positions)
            nearest = _LazyNearest(memory, labels, refs, result.distances, winners)
            return (costs, nearest, frozenset(labels)), result
        winners, floors = result.grouped(store.scope_all, 1)
        k = int(winners[0])
        if k < 0:
            raise RuntimeError("search left no exact cost")
        best = float(result.costs[k])
        winner = int(store.slots[k])
        # The others are not computed exactly: each reports a lower bound of its true best
        # J that keeps the winner first. A gesture taught before the winner lost the
        # tie-break, so its J is strictly above the best; one taught after may equal it.
        values = np.maximum(floors[: len(labels)], best)
        values[:winner] = np.maximum(values[:winner], math.nextafter(best, math.inf))
        values[winner] = best
        costs = CostArray(labels, values, positions)
        nearest = _LazyNearest(memory, labels, refs, result.distances, winners, only=winner)
        return (costs, nearest, frozenset((labels[winner],))), result


class _LazyNearest(Mapping[str, Nearest]):
    """``label -> (index among the gesture's examples, example, distance)`` for the
    gestures whose cost is exact, worked out only for the labels asked for (a decision
    needs one), so a search's Python work does not grow with the number of gestures.

    ``winners[g]`` is gesture g's best template, or, with ``only``, ``winners[0]`` is
    the one exact gesture ``only``'s."""

    __slots__ = ("_distances", "_labels", "_memory", "_only", "_refs", "_winners")

    def __init__(self, memory, labels, refs, distances, winners, only: int | None = None):
        self._memory, self._labels, self._refs = memory, labels, refs
        self._distances, self._winners, self._only = distances, winners, only

    def _slot(self, label: str) -> int:
        if self._only is not None:
            if label != self._labels[self._only]:
                raise KeyError(label)
            return 0
        try:
            return self._labels.index(label)
        except ValueError:
            raise KeyError(label) from None

    def __getitem__(self, label: str) -> Nearest:
        k = int(self._winners[self._slot(label)])
        example = self._refs[k]
        assert example is not None  # a removed template is never the best
        examples = self._memory[example.label]
        index = next(i for i, e in enumerate(examples) if e is example)
        return index, example, float(self._distances[k])

    def __iter__(self):
        return iter(self._labels if self._only is None else (self._labels[self._only],))

    def __len__(self) -> int:
        return len(self._labels) if self._only is None else 1
