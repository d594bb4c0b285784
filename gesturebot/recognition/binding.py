"""What a recogniser needs of the library it is bound to (structural types only).

:class:`~.recognizer.Recognizer` commits each change of a bound recogniser through an
object with this interface and never imports :mod:`.library`, which implements it
(:class:`~.library.GestureLibrary`, :class:`~.library.LibraryWrite`); the dependency goes
one way, library -> recogniser. These protocols name the calls that cross; all are public
and documented where they are implemented.
"""

from __future__ import annotations

from collections.abc import Sequence
from contextlib import AbstractContextManager
from pathlib import Path
from typing import Any, Protocol

from .values import Example

__all__ = ["BoundLibrary", "ChangeWriter"]


class ChangeWriter(Protocol):
    """The rows of one change, written inside the library's transaction."""

    def teach(self, example: Example, position: int, next_id: int) -> None:
        """A new gesture, taught by ``example``, at ``position`` in teaching order."""

    def learned(self, example: Example, set_aside: int | None, next_id: int,
                expired: Sequence[int] = (), keep: bool = True) -> None:  # fmt: skip
        """A learned example, the one it set aside, and the history it expired."""

    def forget(self, label: str) -> None:
        """Gesture ``label`` and all its examples removed."""

    def undo(self, example_id: int, restored: int | None) -> None:
        """Learned example ``example_id`` removed, ``restored`` brought back."""


class BoundLibrary(Protocol):
    """The library a recogniser is bound to (:meth:`~.recognizer.Recognizer.open`)."""

    path: Path

    # ``recognizer`` is the bound Recognizer itself (Any: this module does not import it)
    def write(self, recognizer: Any) -> AbstractContextManager[ChangeWriter]:
        """One change as one transaction, ``recognizer`` brought up to date first."""

    def refresh(self, recognizer: Any) -> bool:
        """Take in what other processes wrote; True if anything changed."""

    def unsync(self) -> None:
        """Forget where the recogniser stands: the next refresh reads the whole file."""

    def close(self) -> None:
        """Close the file."""
