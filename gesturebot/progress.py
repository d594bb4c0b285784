"""Progress of long commands, through tqdm: a bar on a terminal, nothing in a log.

Every long command (``gesturebot run``, ``sweep``, ``evaluate``, ``soak``,
``users-table``) shows its progress with :func:`bar`. The bar goes to standard error, so
the command's own output (tables, JSON) stays clean on standard output; when standard
error is not a terminal (CI logs, ``2> file``, a notebook's pipe) tqdm draws nothing
(``disable=None``), and the commands' own summary lines say what was done.
"""

from __future__ import annotations

import sys
from typing import Any, TextIO

__all__ = ["Bar", "bar"]


class Bar:
    """A tqdm bar that is also a ``progress(done, total)`` callable (as
    :func:`~gesturebot.experiments.pool.pool_map` and the study call it); use as a context
    manager, or :meth:`close` it."""

    def __init__(self, total: int | None, desc: str, unit: str = "it",
                 file: TextIO | None = None) -> None:  # fmt: skip
        from tqdm import tqdm

        self._bar = tqdm(total=total, desc=desc, unit=unit, file=file or sys.stderr,
                         disable=None, dynamic_ncols=True, leave=True)  # fmt: skip

    @property
    def enabled(self) -> bool:
        """Whether a bar is drawn (standard error is a terminal)."""
        return not self._bar.disable

    def __call__(self, done: int, total: int | None = None, note: str | None = None) -> None:
        if total is not None and total != self._bar.total:
            self._bar.total = total
        self._bar.update(done - self._bar.n)
        if note:
            self._bar.set_postfix_str(note, refresh=False)

    def update(self, n: int = 1, note: str | None = None) -> None:
        """Advance by ``n``; ``note``: a short status after the bar."""
        self._bar.update(n)
        if note:
            self._bar.set_postfix_str(note, refresh=False)

    def write(self, text: str) -> None:
        """A line above the bar (or plainly, where no bar is drawn)."""
        self._bar.write(text, file=sys.stdout)

    def close(self) -> None:
        self._bar.close()

    def __enter__(self) -> Bar:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def bar(total: int | None, desc: str, unit: str = "it") -> Bar:
    """A progress bar of ``total`` steps (None: unknown), labelled ``desc``."""
    return Bar(total, desc, unit)
