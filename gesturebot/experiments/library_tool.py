"""``gesturebot library PATH list | show | forget LABEL | undo | export FILE | import FILE``:
a robot's memory for the person who owns the robot.

* ``list`` — the library's settings, then every gesture: examples (demonstration and
  learned), when it was last changed;
* ``show`` — also J between every pair of demonstrations (the paper's J: one demonstration's
  DTW distance to the other's over the band, over the other's threshold), a matrix for up to
  :data:`MATRIX_MAX` gestures, and the closest pairs: below 1 a demonstration of one would be
  accepted as the other;
* ``forget LABEL`` — remove a gesture and every example of it, after confirmation;
* ``undo`` — remove the most recently learned example (an older one it had replaced comes
  back), after confirmation;
* ``export FILE`` — the memory as one JSON document (:mod:`gesturebot.recognition.portable`:
  sequences, settings, features), which ``import`` reads on another robot;
* ``import FILE`` — into a new or empty library at PATH (a library that holds gestures is
  refused, never merged or overwritten).

``list``, ``show`` and ``export`` open the file read-only: nothing is written, an old schema
is not upgraded. Every refusal — a damaged or foreign file, one written by a newer
gesturebot, an unknown label, a damaged export — is one line naming the file, exit status 2,
and the file is left as it was. Confirmation: ``--yes``, or "y" typed at the prompt; without
a terminal and without ``--yes``, nothing is changed.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..recognition import GestureLibrary, LibraryError, Recognizer, dtw_distance
from ..recognition.library import SCHEMA_VERSION
from ..recognition.portable import PortableError, export_library, import_library

__all__ = ["MATRIX_MAX", "demonstration_costs", "main_library"]

#: Up to this many gestures, ``show`` prints the whole matrix of J; beyond, the closest pairs.
MATRIX_MAX = 12
#: Pairs ``show`` lists, closest first.
CLOSEST = 10


class _RefusedError(Exception):
    """A one-line refusal (printed as ``error: …``, exit status 2)."""


def demonstration_costs(rec: Recognizer) -> dict[tuple[str, str], float]:
    """J of each gesture's demonstration against each other gesture's: ``(a, b) -> J`` =
    DTW(demo a, demo b) over the recogniser's band / demo b's threshold (the paper's J:
    below 1, a take like a's demonstration would be accepted as b)."""
    demos = {g: rec.examples(g)[0] for g in rec.gestures}
    out = {}
    for a, ea in demos.items():
        for b, eb in demos.items():
            if a != b:
                d = dtw_distance(ea.sequence, eb.sequence, rec.band)
                out[(a, b)] = d / rec.threshold_of(eb)
    return out


def _when(t: float) -> str:
    return _dt.datetime.fromtimestamp(t, _dt.UTC).strftime("%Y-%m-%d %H:%M:%S UTC")


def _schema(path: Path) -> int:
    import sqlite3

    uri = f"{path.resolve().as_uri()}?mode=ro"
    with sqlite3.connect(uri, uri=True) as db:  # after GestureLibrary.open checked it
        return int(db.execute("PRAGMA user_version").fetchone()[0])


def _open_read(path: Path) -> Recognizer:
    if not path.exists():
        raise _RefusedError(f"{path} does not exist")
    try:
        with GestureLibrary.open(path, readonly=True) as lib:
            if lib.is_empty():
                raise _RefusedError(f"{path} holds no gesture library yet")
            return lib.load()
    except LibraryError as exc:
        raise _RefusedError(str(exc)) from None


def _summary(path: Path, rec: Recognizer, say: Callable[[str], None]) -> None:
    s = rec.settings()
    rule = s["rule"] + (f" {s['rule_params']}" if s.get("rule_params") else "")
    say(f"{path}: library schema {_schema(path)} (this gesturebot writes {SCHEMA_VERSION}); "
        f"features {s['features']}, band {s['band']}, rule {rule}, at most "
        f"{s['max_examples']} examples per gesture")  # fmt: skip
    learned = sum(e.source == "learned" for g in rec.gestures for e in rec.examples(g))
    say(f"{len(rec.gestures)} gesture{'s' * (len(rec.gestures) != 1)}, {learned} learned "
        f"example{'s' * (learned != 1)}, {len(rec.set_aside_examples())} set aside (undo "
        f"brings them back)")  # fmt: skip
    if not rec.gestures:
        return
    width = max(7, *(len(g) for g in rec.gestures))
    say(f"  {'gesture':<{width}}  examples  demonstration  learned  last change")
    for g in rec.gestures:
        exs = rec.examples(g)
        n_learned = sum(e.source == "learned" for e in exs)
        say(f"  {g:<{width}}  {len(exs):>8}  {1:>13}  {n_learned:>7}  "
            f"{_when(max(e.created for e in exs))}")  # fmt: skip


def _show(rec: Recognizer, say: Callable[[str], None]) -> None:
    costs = demonstration_costs(rec)
    gestures = list(rec.gestures)
    if len(gestures) < 2:
        say("fewer than two gestures: nothing to compare")
        return
    if len(gestures) <= MATRIX_MAX:
        width = max(7, *(len(g) for g in gestures))
        say("\nJ of the row's demonstration against the column's (below 1: accepted as it)")
        say(" " * (width + 2) + " ".join(f"{g[:8]:>8}" for g in gestures))
        for a in gestures:
            cells = ["       —" if a == b else f"{costs[(a, b)]:8.3f}" for b in gestures]
            say(f"  {a:<{width}}" + " ".join(cells))
    pairs: dict[frozenset, tuple[float, str, str]] = {}
    for (a, b), j in costs.items():
        key = frozenset((a, b))
        if key not in pairs or j < pairs[key][0]:
            pairs[key] = (j, a, b)
    say(f"\nclosest pairs (the lower J of the two directions), {min(CLOSEST, len(pairs))} "
        f"of {len(pairs)}:")  # fmt: skip
    for j, a, b in sorted(pairs.values())[:CLOSEST]:
        note = "  <- a demonstration of one is accepted as the other" if j < 1.0 else ""
        say(f"  {a} / {b}: J = {j:.3f}{note}")


def _confirm(question: str, yes: bool, ask: Callable[[str], str] | None) -> bool:
    if yes:
        return True
    if ask is None:
        if not sys.stdin.isatty():
            raise _RefusedError(f"{question} needs confirmation: run again with --yes")
        ask = input
    return ask(f"{question} [y/N] ").strip().lower() in ("y", "yes")


def _change(path: Path, do: Callable[[Recognizer], str | None]) -> str | None:
    if not path.exists():
        raise _RefusedError(f"{path} does not exist")
    try:
        with GestureLibrary.open(path, readonly=True) as lib:  # checked before any write
            if lib.is_empty():
                raise _RefusedError(f"{path} holds no gesture library yet")
        with Recognizer.open(path) as rec:
            return do(rec)
    except LibraryError as exc:
        raise _RefusedError(str(exc)) from None


def _import(path: Path, source: Path, say: Callable[[str], None]) -> None:
    try:
        doc = json.loads(source.read_text(encoding="utf-8"))
    except OSError as exc:
        raise _RefusedError(f"{source}: cannot be read: {exc.strerror or exc}") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        line = getattr(exc, "lineno", None)
        raise _RefusedError(f"{source}:{line}: not JSON: {exc}" if line else
                       f"{source}: not JSON: {exc}") from None  # fmt: skip
    try:
        rec = import_library(doc)
    except PortableError as exc:
        raise _RefusedError(f"{source}: {exc}") from None
    existed = path.exists()
    try:
        with GestureLibrary.open(path) as lib:
            if not lib.is_empty():
                held = lib.load()
                if held.gestures:
                    raise _RefusedError(f"{path} already holds {len(held.gestures)} gestures; "
                                   "import into a new file (nothing was changed)")  # fmt: skip
            lib.save(rec)
    except LibraryError as exc:
        if not existed and path.exists() and path.stat().st_size == 0:
            path.unlink()
        raise _RefusedError(str(exc)) from None
    learned = sum(e.source == "learned" for g in rec.gestures for e in rec.examples(g))
    say(f"imported {len(rec.gestures)} gestures ({learned} learned example"
        f"{'s' * (learned != 1)}, features {rec.features}) from {source} into {path}")  # fmt: skip


def main_library(args: Any, say: Callable[[str], None] = print,
                 ask: Callable[[str], str] | None = None) -> int:  # fmt: skip
    """``gesturebot library``: see the module docstring. ``ask`` answers confirmations
    (default: ``input`` on a terminal)."""
    path = Path(args.path)
    try:
        if args.action in ("list", "show"):
            rec = _open_read(path)
            _summary(path, rec, say)
            if args.action == "show":
                _show(rec, say)
        elif args.action == "export":
            rec = _open_read(path)
            out = Path(args.file)
            text = json.dumps(export_library(rec), separators=(",", ":"))
            tmp = out.with_name(out.name + ".part")
            tmp.write_text(text + "\n", encoding="utf-8")
            tmp.replace(out)  # a reader never sees half an export
            say(f"exported {len(rec.gestures)} gestures from {path} to {out} "
                f"({len(text) / 1e3:.1f} kB)")  # fmt: skip
        elif args.action == "import":
            _import(path, Path(args.file), say)
        elif args.action == "forget":
            label = args.label

            def forget(rec: Recognizer) -> str | None:
                if label not in rec.gestures:
                    raise _RefusedError(f"{path}: no gesture {label!r}; known: "
                                   f"{', '.join(rec.gestures) or 'none'}")  # fmt: skip
                n = len(rec.examples(label))
                if not _confirm(f"forget {label!r} and its {n} example{'s' * (n != 1)}?",
                                args.yes, ask):  # fmt: skip
                    return None
                rec.forget(label)
                return f"forgot {label!r} ({n} example{'s' * (n != 1)}) in {path}"

            say(_change(path, forget) or "nothing changed")
        elif args.action == "undo":

            def undo(rec: Recognizer) -> str | None:
                learned = [e for g in rec.gestures for e in rec.examples(g)
                           if e.source == "learned"]  # fmt: skip
                if not learned:
                    raise _RefusedError(f"{path}: nothing learned to take back")
                last = max(learned, key=lambda e: e.id)
                cost = "" if last.accepted_cost is None or math.isnan(last.accepted_cost) \
                    else f", accepted at J = {last.accepted_cost:.3f}"  # fmt: skip
                if not _confirm(
                    f"take back the last learned example of {last.label!r} "
                    f"(learned {_when(last.created)}{cost})?",
                    args.yes,
                    ask,
                ):
                    return None
                rec.undo_last_learned()
                return f"took back example {last.id} of {last.label!r} in {path}"

            say(_change(path, undo) or "nothing changed")
        else:  # argparse keeps this out
            raise _RefusedError(f"unknown action {args.action!r}")
    except _RefusedError as exc:
        say(f"error: {exc}")
        return 2
    return 0
