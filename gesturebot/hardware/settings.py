"""The recogniser's settings on a robot's command line, for every adapter.

``gesturebot live`` (the ROS 1 node today, ROS 2 later) and ``gesturebot replay`` take the
same recogniser options: a named configuration (``--config recommended``) and single
settings on top of it (``--band``, ``--features``, ``--rule NAME[:k=v,...]``, the
learning policy and the caps). :func:`add_recognizer_options` adds them to an argparse
parser; :func:`recognizer_settings` turns the parsed arguments — and, for an option not
given, an adapter's parameter of the same name (``~band`` under ROS 1) — into the settings
dict of :class:`~gesturebot.recognition.Recognizer`, validated;
:func:`open_recognizer` opens (or creates) a library with them, refusing one built with
other settings (:class:`~gesturebot.recognition.configs.SettingsMismatchError`).

This module imports only the standard library at load time (the command line builds its
parsers without numba); the recognition core is imported when settings are resolved.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Callable, Mapping
from typing import Any

__all__ = ["RECOGNIZER_OPTIONS", "add_recognizer_options", "open_recognizer",
           "recognizer_settings"]  # fmt: skip

#: (flag, setting, metavar, help) of every recogniser option; the setting's name is also
#: the adapter's parameter (``~band``, ``~max_examples``, ...).
RECOGNIZER_OPTIONS: tuple[tuple[str, str, str, str], ...] = (
    ("--config", "config", "NAME",
     "a named configuration: paper (the paper's method, every default), recommended (the "
     "sweep's choice: paper_jackknife features and rule, count_correction 0.2, "
     "learn_margin 0.9) or jackknife (the peer); it fixes every setting, and the options "
     "below override its values"),
    ("--band", "band", "R|none",
     "Sakoe-Chiba half-width R in frames, or none for no band (default 10)"),
    ("--features", "features", "NAME",
     "feature set: paper (default), body, body_velocity, body_motion, arms, whole_body, "
     "jackknife, paper_jackknife"),
    ("--rule", "rule", "NAME[:k=v,...]",
     "acceptance rule and its parameters, e.g. margin:ratio=0.9: paper (default; bound), "
     "margin (bound, ratio), calibrated (bound, factor, ratio), jackknife (points, band, "
     "beta, seed), paper_jackknife (bound, points, direction_band); parameters not written "
     "take the rule's defaults"),
    ("--max-examples", "max_examples", "N",
     "examples kept per gesture, demonstration included (default 5; 1: never learn)"),
    ("--learn-below", "learn_below", "J|none",
     "learn an accepted input only when its J is below this (default none: every one)"),
    ("--count-correction", "count_correction", "C",
     "online learning's balance: a gesture's J x (1 + C ln examples) (default 0, the "
     "paper's)"),
    ("--learn-margin", "learn_margin", "M|none",
     "learn an accepted input only when its J is below M x the next-best gesture's "
     "(default none: every one)"),
    ("--max-history", "max_history", "N|none",
     "set-aside examples kept per gesture for undo (default 100; none: all)"),
    ("--min-frames", "min_frames", "N", "shortest gesture taken, in frames (default 2)"),
    ("--max-frames", "max_frames", "N",
     "longest gesture taken, in frames (default 100: 10 s at 10 Hz)"),
    ("--slope", "slope", "A", "slope of the threshold line, eq. 3 (default 0.47)"),
    ("--offset", "offset", "B", "offset of the threshold line, eq. 3 (default 11)"),
    ("--replacement", "replacement", "POLICY",
     "which learned example makes room in a full gesture: oldest (default) or nearest"),
    ("--storage", "storage", "TYPE",
     "how the search stores frames: float64 (default) or float32"),
)  # fmt: skip


def add_recognizer_options(parser: argparse.ArgumentParser,
                           description: str | None = None) -> argparse._ArgumentGroup:  # fmt: skip
    """Add the recogniser options (:data:`RECOGNIZER_OPTIONS`) to ``parser``, as one group
    titled "recogniser settings"; every option defaults to None (not given)."""
    group = parser.add_argument_group("recogniser settings", description)
    for flag, name, metavar, text in RECOGNIZER_OPTIONS:
        group.add_argument(flag, dest=name, metavar=metavar, default=None, help=text)
    return group


def recognizer_settings(args: argparse.Namespace,
                        param: Callable[[str], Any] | None = None,
                        param_label: str = "~{}") -> dict[str, Any]:  # fmt: skip
    """The recogniser settings the parsed ``args`` ask for (:func:`add_recognizer_options`);
    for an option not given, ``param(name)`` (an adapter's parameter of the setting's name,
    None if unset; ``param_label`` formats its name in messages). With ``--config``, every
    setting (the configuration's, the options on top); without, only those given (an
    existing library is checked on them, a new one takes the defaults for the rest).
    ``ValueError`` naming the option or parameter of a bad value; a feature set must be one
    of :data:`~gesturebot.sensing.features.FEATURE_SETS`."""
    from ..recognition.configs import resolve_settings
    from ..sensing.features import feature_set

    given: dict[str, Any] = {}
    sources: dict[str, str] = {}
    for flag, name, _, _ in RECOGNIZER_OPTIONS:
        value, source = getattr(args, name, None), flag
        if value is None and param is not None:
            value, source = param(name), param_label.format(name)
        if value is not None:
            given[name], sources[name] = value, source
    config = given.pop("config", None)
    settings = resolve_settings(config, given, sources)
    if "features" in settings:
        try:
            feature_set(settings["features"])
        except ValueError as exc:
            where = sources.get("features") or sources.get("config") or "features"
            raise ValueError(f"{where}: {exc}") from None
    return settings


def open_recognizer(path: str | os.PathLike[str], settings: Mapping[str, Any], **options: Any):
    """``Recognizer.open(path, **settings, **options)``, after checking the library already
    at ``path`` (if any) against ``settings`` without writing to it: a library built with
    other settings raises :class:`~gesturebot.recognition.configs.SettingsMismatchError` (a
    ``ValueError``) naming each difference, and is left as it was. A new library is created
    with ``settings`` (the recogniser's defaults for those not given)."""
    from ..recognition import Recognizer
    from ..recognition.configs import check_library

    check_library(path, settings)
    return Recognizer.open(path, **settings, **options)
