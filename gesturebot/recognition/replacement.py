"""Replacement policies: which learned example makes room when a gesture is full.

A gesture holds at most ``max_examples`` examples (paper §V.B suggests four or five).
When an accepted input is learned into a full gesture, a policy picks one of the
gesture's *learned* examples to set aside; the demonstration that taught the gesture is
never a candidate, so it is never dropped. The set-aside example is not deleted: it stays
in the :class:`~gesturebot.recognition.GestureLibrary` as history, and
:meth:`~gesturebot.recognition.Recognizer.undo_last_learned` brings it back.

* ``"oldest"`` (default): the learned example that has been in memory longest. Memory
  follows the user's current way of performing the gesture, which is what a robot that
  is used for months needs (people's gestures drift as they get comfortable, §V.C).
* ``"nearest"``: the learned example closest (by DTW) to the new one, so the memory keeps
  the most diverse set of executions it has seen.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from .dtw import dtw_kernel
from .values import Example

__all__ = ["REPLACEMENT_POLICIES", "choose_replaced"]


def _oldest(candidates: Sequence[Example], new: Example, band: int) -> Example:
    return min(candidates, key=lambda e: e.id)


def _nearest(candidates: Sequence[Example], new: Example, band: int) -> Example:
    # Ties go to the older example, so the choice is deterministic.
    return min(candidates, key=lambda e: (dtw_kernel(new.sequence, e.sequence, band), e.id))


REPLACEMENT_POLICIES: dict[str, Callable[[Sequence[Example], Example, int], Example]] = {
    "oldest": _oldest,
    "nearest": _nearest,
}


def choose_replaced(policy: str, candidates: Sequence[Example], new: Example, band: int) -> Example:
    """The learned example among ``candidates`` that ``new`` replaces under ``policy``.

    ``band`` is the kernels' R in frames (-1: no band; see :func:`._validate.as_band`).
    """
    if not candidates:
        raise ValueError("no learned example to replace")
    return REPLACEMENT_POLICIES[policy](candidates, new, band)
