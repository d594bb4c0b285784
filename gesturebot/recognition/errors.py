"""The errors of the gesture library (re-exported by :mod:`.library` and the package)."""

from __future__ import annotations

__all__ = ["LibraryError", "LibraryLockedError"]


class LibraryError(Exception):
    """A gesture library cannot be opened, read or written; the message says why."""


class LibraryLockedError(LibraryError):
    """Another process holds the library's lock beyond ``write_timeout``: the write (or
    read) did not happen and may be tried again."""
