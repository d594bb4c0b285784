"""Named configurations of the recogniser, its settings written as text, and the check of
asked settings against a library's own.

A library stores the settings its recogniser was built with (:meth:`Recognizer.settings`:
band, features, rule and its parameters, learning policy, caps); whoever opens it — the
robot's node, a replay — may ask for settings too: by the name of a configuration
(:data:`CONFIGURATIONS`), by single values written as on a command line (``"none"`` for
no band, ``"margin:ratio=0.9"`` for a rule and its parameters), or both, the single values
on top. A new library is created with them; an existing one whose settings differ is
refused (:class:`SettingsMismatchError`, naming each difference).

Public names
------------
CONFIGURATIONS, configuration
    The named configurations (``paper``, ``recommended``) and their complete settings.
SETTING_NAMES, parse_rule, parse_setting, resolve_settings
    Settings from text (or typed values, as ROS parameters come), validated.
setting_differences, check_settings, check_library, SettingsMismatchError
    Asked settings against stored ones.
"""

from __future__ import annotations

import copy
import math
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from .errors import LibraryError
from .library import GestureLibrary
from .recognizer import RECOMMENDED, Recognizer, merge_settings
from .rules import make_rule

__all__ = [
    "CONFIGURATIONS",
    "SETTING_NAMES",
    "SettingsMismatchError",
    "check_library",
    "check_settings",
    "config_from_text",
    "configuration",
    "parse_rule",
    "parse_setting",
    "resolve_settings",
    "setting_differences",
]

#: Named configurations: keyword arguments of :class:`Recognizer` (what is not named takes
#: the recogniser's default). ``paper``: the paper's method and the recogniser's defaults;
#: ``recommended``: what ``gesturebot sweep`` chose beyond the paper (docs/sweep.md).
#: ``jackknife``: the peer (Taranta et al., CHI 2017) as implemented here
#: (:mod:`.jackknife`), as published: every joint, its own matcher and rejection, no
#: online learning.
CONFIGURATIONS: dict[str, dict[str, Any]] = {
    "paper": {},
    "recommended": RECOMMENDED,
    "jackknife": {"features": "jackknife", "rule": "jackknife", "max_examples": 1},
}

#: The settings a library stores, in the order of :meth:`Recognizer.settings`.
SETTING_NAMES: tuple[str, ...] = tuple(Recognizer().settings())


def configuration(name: str) -> dict[str, Any]:
    """The complete settings (as :meth:`Recognizer.settings`) of the configuration named
    ``name``: every setting, those it does not name at the recogniser's defaults. A fresh
    dict each call. ``ValueError`` listing the known names for an unknown one."""
    if not isinstance(name, str) or name.strip() not in CONFIGURATIONS:
        raise ValueError(f"unknown configuration {name!r}; known: {', '.join(CONFIGURATIONS)}")
    return Recognizer(**copy.deepcopy(CONFIGURATIONS[name.strip()])).settings()


def parse_rule(text: str) -> tuple[str, dict[str, float]]:
    """``"margin:ratio=0.9,bound=1"`` -> ``("margin", {"ratio": 0.9, "bound": 1.0})``.

    The rule must be registered and take those parameters (``KeyError`` for an unknown
    rule, ``ValueError`` otherwise)."""
    name, _, rest = text.partition(":")
    params: dict[str, float] = {}
    for item in filter(None, rest.split(",")):
        key, eq, value = item.partition("=")
        if not eq:
            raise ValueError(f"rule parameter {item!r} in {text!r} is not key=value")
        try:
            params[key.strip()] = float(value)
        except ValueError:
            raise ValueError(f"rule parameter {key!r} in {text!r} is not a number") from None
    make_rule(name.strip(), **params)  # refuses unknown rules and bad parameters now
    return name.strip(), params


def _is_none(value: Any) -> bool:
    return value is None or (isinstance(value, str) and value.strip().lower() in ("none", "null"))


def _whole(value: Any, *, none: bool = False) -> int | None:
    if none and _is_none(value):
        return None
    if isinstance(value, int) and not isinstance(value, bool):
        return value
    if isinstance(value, str):
        try:
            return int(value.strip())
        except ValueError:
            pass
    raise ValueError("expected a whole number" + (" or 'none'" if none else ""))


def _real(value: Any, *, none: bool = False) -> float | None:
    if none and _is_none(value):
        return None
    if isinstance(value, int | float) and not isinstance(value, bool):
        return float(value)
    if isinstance(value, str):
        try:
            out = float(value.strip())
        except ValueError:
            pass
        else:
            if math.isfinite(out):
                return out
    raise ValueError("expected a finite number" + (" or 'none'" if none else ""))


def _word(value: Any) -> str:
    if isinstance(value, str) and value.strip():
        return value.strip()
    raise ValueError("expected a name")


_PARSERS: dict[str, Callable[[Any], Any]] = {
    "band": lambda v: _whole(v, none=True),
    "max_examples": _whole,
    "slope": _real,
    "offset": _real,
    "replacement": _word,
    "min_frames": _whole,
    "max_frames": _whole,
    "storage": _word,
    "learn_below": lambda v: _real(v, none=True),
    "max_history": lambda v: _whole(v, none=True),
    "features": _word,
    "count_correction": _real,
    "learn_margin": lambda v: _real(v, none=True),
}


def parse_setting(name: str, value: Any, source: str | None = None) -> dict[str, Any]:
    """One setting from text as written on a command line, or from a typed value (as ROS
    parameters come): ``band`` ``"10"`` or ``"none"``; ``learn_below`` and ``max_history``
    also ``"none"``; ``rule`` ``"NAME[:key=value,...]"``, which gives ``rule`` and
    ``rule_params`` (parameters not written take the rule's defaults). Returns the
    settings it gives, each checked alone as :class:`Recognizer` checks it; ``ValueError``
    naming ``source`` (default: the setting's name) otherwise."""
    where = source or name
    if name == "rule":
        if not isinstance(value, str) or not value.strip():
            raise ValueError(f"{where}: expected NAME[:key=value,...], got {value!r}")
        try:
            rule, params = parse_rule(value.strip())
        except KeyError as exc:
            raise ValueError(f"{where}: {exc.args[0]}") from None
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from None
        return {"rule": rule, "rule_params": params}
    if name not in _PARSERS:
        known = ", ".join(sorted({*_PARSERS, "rule"}))
        raise ValueError(f"{where}: no recogniser setting is named {name!r}; known: {known}")
    try:
        out = {name: _PARSERS[name](value)}
        Recognizer(**out)  # the recogniser's own check of this one value
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}, got {value!r}" if str(exc).startswith("expected")
                         else f"{where}: {exc}") from None  # fmt: skip
    return out


def resolve_settings(config: str | None = None, given: Mapping[str, Any] | None = None,
                     sources: Mapping[str, str] | None = None) -> dict[str, Any]:  # fmt: skip
    """The settings asked for: the complete settings of the configuration named ``config``
    (:func:`configuration`), if any, with the values ``given`` (setting name -> text or
    typed value, :func:`parse_setting`; None: not given) on top. Without ``config``, only
    the given settings: an existing library is then checked on those alone, and a new one
    takes the recogniser's defaults for the rest (with ``config``, every setting, as
    :meth:`Recognizer.settings` gives them). Validated together (``min_frames``
    against ``max_frames``, say); ``ValueError`` naming where the bad value came from
    (``sources``: setting name, or ``"config"``, -> a label such as ``--band``)."""
    sources = sources or {}
    settings: dict[str, Any] = {}
    if config is not None:
        try:
            settings = configuration(config)
        except ValueError as exc:
            raise ValueError(f"{sources.get('config', 'config')}: {exc}") from None
    for name, value in (given or {}).items():
        if value is not None:
            settings.update(parse_setting(name, value, sources.get(name)))
    try:
        built = Recognizer(**settings)
    except ValueError as exc:
        raise ValueError(f"recogniser settings: {exc}") from None
    return built.settings() if config is not None else settings


def config_from_text(text: str) -> tuple[str, dict[str, Any]]:
    """A configuration written on a command line: ``NAME`` (one of :data:`CONFIGURATIONS`)
    or ``LABEL:setting=value;setting=value`` — the settings on top of the named
    configuration ``LABEL`` if it is one, else on the recogniser's defaults (e.g.
    ``"bm:features=body_motion;count_correction=0.2"``, ``"paper:rule=margin:ratio=0.9"``).
    Returns the label and the complete settings (as :meth:`Recognizer.settings`)."""
    if not isinstance(text, str) or not text.strip():
        raise ValueError(f"a configuration: NAME or LABEL:setting=value;…, got {text!r}")
    label, _, sets = text.strip().partition(":")
    given: dict[str, str] = {}
    for item in (x for x in sets.split(";") if x.strip()):
        name, eq, value = item.partition("=")
        if not eq:
            raise ValueError(f"{text!r}: {item!r} is not setting=value")
        given[name.strip()] = value.strip()
    base = label if label in CONFIGURATIONS else None
    if base is None and not given:
        raise ValueError(f"unknown configuration {label!r}; known: {', '.join(CONFIGURATIONS)}"
                         " (or give settings: LABEL:setting=value;…)")  # fmt: skip
    settings = resolve_settings(base, given)
    return label if not given else text.strip(), Recognizer(**settings).settings()


def setting_differences(stored: Mapping[str, Any],
                        asked: Mapping[str, Any]) -> dict[str, tuple[Any, Any]]:  # fmt: skip
    """Setting name -> (stored value, asked value) for every stored setting that the asked
    ones (all or some of them) change, as :meth:`Recognizer.open` compares them: the asked
    settings on top of the stored, normalised by the recogniser (a rule's parameters not
    given take its defaults)."""
    # a setting added after the library was made (count_correction, 2026-12-18) is at the
    # value that library was used with: the recogniser's default
    full = {**Recognizer().settings(), **stored}
    wanted = Recognizer(**merge_settings(full, asked)).settings()
    return {k: (full[k], wanted[k]) for k in full if k in wanted and full[k] != wanted[k]}


def _show(value: Any) -> str:
    if value is None:
        return "none"
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{k}={v!r}" for k, v in value.items()) + "}"
    return repr(value)


class SettingsMismatchError(ValueError):
    """A library built with other settings than those asked for.

    ``differences``: setting name -> (stored value, asked value); ``where``: the library.
    The message is one line naming each."""

    def __init__(self, where: str, differences: Mapping[str, tuple[Any, Any]]) -> None:
        self.where = where
        self.differences = dict(differences)
        detail = "; ".join(f"{k}: stored {_show(s)}, asked {_show(a)}"
                           for k, (s, a) in self.differences.items())  # fmt: skip
        super().__init__(f"{where} was built with other recogniser settings — {detail} "
                         "(leave these settings out to open it with its own, or use "
                         "another library)")  # fmt: skip


def check_settings(stored: Mapping[str, Any], asked: Mapping[str, Any],
                   where: str = "the library") -> None:  # fmt: skip
    """Raise ``SettingsMismatchError`` if ``asked`` differs from ``stored``
    (:func:`setting_differences`)."""
    if asked:
        differences = setting_differences(stored, asked)
        if differences:
            raise SettingsMismatchError(where, differences)


def check_library(path: str | os.PathLike[str], asked: Mapping[str, Any]) -> dict[str, Any] | None:
    """Check ``asked`` against the settings stored in the library at ``path``, reading it
    without writing anything: ``SettingsMismatchError`` if they differ. Returns the stored
    settings, or None when there is no library there yet (nothing to check: a new one
    would be created with ``asked``). ``LibraryError`` if the file is not a library."""
    path = Path(path)
    if not path.exists():
        return None
    try:
        library = GestureLibrary.open(path, readonly=True)
    except LibraryError:
        if path.stat().st_size == 0:  # an empty file: a new library is made in it
            return None
        raise
    with library:
        if library.is_empty():
            return None
        stored = library.settings()
    check_settings(stored, asked, str(path))
    return stored
