"""A gesture library as one portable JSON document: export on one robot, import on another.

:func:`export_library` turns a recogniser's memory into a dict that ``json.dump`` writes;
:func:`import_library` checks such a dict and builds the same recogniser from it. The
document holds (``FORMAT``, version :data:`FORMAT_VERSION`):

==================  ===========================================================================
key                 value
==================  ===========================================================================
``format``          ``"gesturebot-library"``
``version``         :data:`FORMAT_VERSION` (a later version is refused, an earlier one read)
``features``        the feature set the sequences are in (also among ``settings``)
``settings``        :meth:`Recognizer.settings`: band, rule, thresholds, learning policy…
``next_id``         the id the next stored example takes
``gestures``        the labels in teaching order
``examples``        every example: ``id``, ``label``, ``source`` (``demonstration`` or
                    ``learned``), ``created`` (s since the epoch), ``accepted_cost`` (J or
                    null), ``set_aside_by`` (null for an active example; for one kept for
                    undo, the id of the learned example that replaced it) and ``frames``
                    (N × D numbers, in the units of the features)
==================  ===========================================================================

Numbers are written by ``json`` as the shortest text that reads back to the same float, so
an imported library holds bit-for-bit the sequences, ids and order of the exported one and
every ``classify`` answer is the same.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from .recognizer import Recognizer
from .values import Example

__all__ = ["FORMAT", "FORMAT_VERSION", "PortableError", "export_library", "import_library"]

FORMAT = "gesturebot-library"
#: Version of the export document this code writes (and the newest it reads).
FORMAT_VERSION = 1


class PortableError(ValueError):
    """An export document that cannot be imported; the message says what and where."""


def _example(e: Example, set_aside_by: int | None) -> dict[str, Any]:
    return {"id": e.id, "label": e.label, "source": e.source, "created": e.created,
            "accepted_cost": e.accepted_cost, "set_aside_by": set_aside_by,
            "frames": np.asarray(e.sequence, dtype=np.float64).tolist()}  # fmt: skip


def export_library(recognizer: Recognizer) -> dict[str, Any]:
    """The document (module docstring) of ``recognizer``'s settings and memory, the
    examples kept for undo included."""
    settings = recognizer.settings()
    examples = [_example(e, None) for g in recognizer.gestures for e in recognizer.examples(g)]
    examples += [_example(e, by) for by, e in recognizer.set_aside_examples().items()]
    return {"format": FORMAT, "version": FORMAT_VERSION, "features": settings["features"],
            "settings": settings, "next_id": recognizer.next_id,
            "gestures": list(recognizer.gestures), "examples": examples}  # fmt: skip


def _need(cond: bool, where: str, what: str) -> None:
    if not cond:
        raise PortableError(f"{where}: {what}")


def _frames(value: Any, where: str) -> np.ndarray:
    _need(isinstance(value, list) and len(value) > 0, where, "frames must be a non-empty list")
    _need(all(isinstance(row, list) for row in value), where, "every frame must be a list")
    _need(len({len(row) for row in value}) == 1 and len(value[0]) > 0, where,
          "every frame must have the same, non-zero number of values")  # fmt: skip
    _need(all(isinstance(v, int | float) and not isinstance(v, bool) for row in value
              for v in row), where, "frames must hold numbers only")  # fmt: skip
    arr = np.array(value, dtype=np.float64)
    _need(bool(np.isfinite(arr).all()), where, "frames hold NaN or inf")
    return arr


def import_library(doc: Any, **process_settings: Any) -> Recognizer:
    """A recogniser (not bound to a file) with the memory and settings of export document
    ``doc``. ``process_settings`` are this process's own options, not stored with a
    memory (``clock``, ``exact_costs``, ``pruning``). Raises :class:`PortableError` saying
    what is wrong (a missing key, a newer version, frames of the wrong shape, an example of
    an unknown gesture, a duplicate id…); nothing is built then."""
    _need(isinstance(doc, Mapping), "document", "not a JSON object")
    _need(doc.get("format") == FORMAT, "format", f"not a {FORMAT} export "
          f"(format {doc.get('format')!r})")  # fmt: skip
    version = doc.get("version")
    _need(isinstance(version, int) and not isinstance(version, bool) and version >= 1,
          "version", f"no valid version ({version!r})")  # fmt: skip
    _need(version <= FORMAT_VERSION, "version", f"written by a newer gesturebot (version "
          f"{version}, this one reads up to {FORMAT_VERSION}); upgrade gesturebot")  # fmt: skip
    for key in ("settings", "next_id", "gestures", "examples"):
        _need(key in doc, key, "missing")
    settings = doc["settings"]
    _need(isinstance(settings, Mapping), "settings", "not an object")
    _need(doc.get("features", settings.get("features")) == settings.get("features"),
          "features", f"{doc.get('features')!r} differs from settings' "
          f"{settings.get('features')!r}")  # fmt: skip
    try:
        recognizer = Recognizer(**dict(settings), **process_settings)
    except (KeyError, ValueError, TypeError) as exc:
        raise PortableError(f"settings: cannot be used here: {exc}") from None
    gestures = doc["gestures"]
    _need(isinstance(gestures, list) and all(isinstance(g, str) and g for g in gestures),
          "gestures", "must be a list of non-empty labels")  # fmt: skip
    _need(len(set(gestures)) == len(gestures), "gestures", "a label appears twice")
    next_id = doc["next_id"]
    _need(isinstance(next_id, int) and not isinstance(next_id, bool), "next_id",
          "not an integer")  # fmt: skip
    rows = doc["examples"]
    _need(isinstance(rows, list), "examples", "not a list")
    active: list[Example] = []
    kept: list[tuple[int, Example]] = []
    dims: set[int] = set()
    ids: set[int] = set()
    for k, row in enumerate(rows):
        where = f"examples[{k}]"
        _need(isinstance(row, Mapping), where, "not an object")
        for key in ("id", "label", "source", "created", "frames"):
            _need(key in row, where, f"{key!r} missing")
        ex_id, label, source = row["id"], row["label"], row["source"]
        _need(isinstance(ex_id, int) and not isinstance(ex_id, bool) and 0 <= ex_id < next_id,
              where, f"id {ex_id!r} is not an integer below next_id {next_id}")  # fmt: skip
        _need(ex_id not in ids, where, f"id {ex_id} appears twice")
        ids.add(ex_id)
        _need(label in gestures, where, f"label {label!r} is not among the gestures")
        _need(source in ("demonstration", "learned"), where, f"unknown source {source!r}")
        created = row["created"]
        _need(isinstance(created, int | float) and math.isfinite(created), where,
              "created is not a finite number")  # fmt: skip
        cost = row.get("accepted_cost")
        _need(cost is None or isinstance(cost, int | float), where, "accepted_cost is not a "
              "number or null")  # fmt: skip
        frames = _frames(row["frames"], where)
        dims.add(frames.shape[1])
        example = Example(ex_id, label, frames, source, float(created),
                          None if cost is None else float(cost))  # fmt: skip
        by = row.get("set_aside_by")
        if by is None:
            active.append(example)
        else:
            _need(isinstance(by, int) and not isinstance(by, bool), where,
                  "set_aside_by is not an id or null")  # fmt: skip
            kept.append((by, example))
    _need(len(dims) <= 1, "examples", f"frames of different widths {sorted(dims)}")
    for label in gestures:
        _need(any(e.label == label for e in active), "gestures",
              f"{label!r} has no active example")  # fmt: skip
    by_ids = {e.id for e in active}
    for by, e in kept:
        _need(by in by_ids, "examples", f"example {e.id} is set aside by {by}, which is not "
              "an active example")  # fmt: skip
    order = {g: i for i, g in enumerate(gestures)}
    active.sort(key=lambda e: (order[e.label], e.id))
    try:
        recognizer.restore(active, dict(kept), int(next_id))
    except ValueError as exc:
        raise PortableError(f"examples: {exc}") from None
    return recognizer
