"""Progress bars: drawn at a terminal, silent in a log, and callable as progress(done, total)."""

from __future__ import annotations

import io

from gesturebot.progress import Bar


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_bar_is_silent_when_not_on_a_terminal():
    log = io.StringIO()
    with Bar(3, "users", file=log) as bar:
        assert not bar.enabled
        for k in range(1, 4):
            bar(k, 3)
    assert log.getvalue() == ""


def test_a_bar_at_a_terminal_counts_what_is_done():
    tty = _Terminal()
    with Bar(None, "sessions", unit="user", file=tty) as bar:
        assert bar.enabled
        bar(1, 4)  # the total is learned from the first call
        bar(4, 4)
        bar.update(0, note="last one")
    out = tty.getvalue()
    assert "sessions" in out and "4/4" in out and "user" in out
