"""Scenario files: YAML, validated against a schema, with errors that name the key and line.

A scenario says what world to build, which people to put in it, what they do, how the
recogniser is set up, and the seed. See docs/scenarios.md for every key; the files in
``scenarios/`` are the examples. Loading checks every key (unknown keys are errors, with
the closest known names), every type and range, and reports problems as
``file:line: section.key: message``.
"""

from __future__ import annotations

import difflib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from ..paper import PAPER_GESTURES
from ..sensing.features import FEATURE_SETS
from ..sim.users import STANDING_DISTANCE_M

__all__ = ["SCHEMA", "Scenario", "ScenarioError", "load_scenario"]


class ScenarioError(ValueError):
    """A scenario file that does not validate; the message names the file, line and key."""


def _loop_physics_hz_ok(hz: float) -> bool:
    from ..sim.world import loop_physics_hz_ok  # PyBullet-free, but not needed to load

    return loop_physics_hz_ok(hz)


# key: (type, default, check or None, help). Types: int, float, bool, str, list, dict.
SCHEMA: dict[str, dict[str, tuple]] = {
    "": {
        "name": (str, "scenario", None, "a name for the report"),
        "seed": (int, 0, lambda v: v >= 0, "the seed of everything random"),
        "description": (str, "", None, "free text"),
    },
    "world": {
        # sessions advance in the tracker's frames (sim.world.loop_physics_hz_ok)
        "physics_hz": (
            float,
            240.0,
            _loop_physics_hz_ok,
            "physics steps per second: a multiple of 30 from 120 to 1980",
        ),
        "render": (
            bool,
            True,
            None,
            "occlusion: joints hidden by what is in front of them "
            "(rays through their pixels against the scene) or not; depth images are "
            "drawn only for --rerun",
        ),
        "camera_width": (int, 160, lambda v: 8 <= v <= 1024, "depth image width, px"),
        "camera_height": (int, 120, lambda v: 8 <= v <= 1024, "depth image height, px"),
        "behaviours": (bool, True, None, "run the recognised behaviours (the robot moves)"),
        "sway_deg": (
            float,
            0.0,
            lambda v: 0 <= v <= 60,
            "while users act, the robot's heading sways ± this many degrees",
        ),
        "sway_speed": (
            float,
            0.0,
            lambda v: 0 <= v <= 0.5,
            "and it drives back and forth at up to this speed, m/s",
        ),
        "sway_period": (float, 8.0, lambda v: 1 <= v <= 120, "s, one sway cycle"),
    },
    "tracker": {
        "calibration_delay": (float, 3.0, lambda v: v >= 0, "s"),
        "noise": (
            bool,
            True,
            None,
            "the sensor's noise: a Kinect v2 body tracker's on the joints (fitted to real "
            "takes: smoothing, joint noise growing with motion and distance), the depth "
            "camera's per pixel in the depth images; false: ideal joints",
        ),
        "rotation_loss": (bool, True, None, "lose users while turning fast"),
        "errors": (
            str,
            "none",
            lambda v: v in ("none", "kinect_v2"),
            "body-tracker errors: none, or kinect_v2 (a Kinect v2 tracker's: crossed legs lost)",
        ),
    },
    "recognizer": {
        "band": (
            (int, type(None)),
            10,
            lambda v: v is None or v >= 0,
            "Sakoe-Chiba R in frames, ≥ 0; null: no band",
        ),
        "max_examples": (int, 5, lambda v: v >= 1, "examples kept per gesture"),
        "rule": (str, "paper", None, "acceptance rule by name"),
        "rule_params": (dict, {}, None, "the rule's parameters, e.g. {ratio: 0.9}"),
        "features": (
            str,
            "paper",
            lambda v: v in FEATURE_SETS,
            "feature set: " + ", ".join(FEATURE_SETS),
        ),
        "count_correction": (
            (int, float),
            0.0,
            lambda v: 0 <= v <= 10,
            "online learning's balance: a gesture's J x (1 + c ln examples); 0: the paper's",
        ),
        "learn_margin": (
            (int, float, type(None)),
            None,
            lambda v: v is None or 0 < v <= 1,
            "learn an accepted input only when its J is below this x the next gesture's; "
            "null: every one (the paper's)",
        ),
    },
    "users": {
        "preset": (str, "novice", None, "user preset: ideal, expert, novice, nervous"),
        "count": (int, 10, lambda v: 1 <= v <= 10000, "how many users (one world each)"),
        "distance": (float, STANDING_DISTANCE_M, lambda v: 0.8 <= v <= 4.4, "m from the robot"),
        "lateral": (float, 0.0, lambda v: abs(v) <= 3.0, "m to the robot's left"),
        "heading_deg": (float, 0.0, lambda v: abs(v) <= 180, "0: facing the robot"),
        "overrides": (dict, {}, None, "user traits fixed for everyone"),
    },
    "protocol": {
        "teach": (
            list,
            list(PAPER_GESTURES),
            None,
            "gestures taught once each, in order; each means the behaviour of the "
            "same name unless 'behaviours' maps it",
        ),
        "behaviour_of": (dict, {}, None, "gesture -> behaviour, where they differ"),
        "teach_attempts": (
            int,
            3,
            lambda v: 1 <= v <= 10,
            "a demonstration the robot did not take (refused, never recorded) is made "
            "again, up to this many times in all",
        ),
        "commands_each": (int, 4, lambda v: v >= 0, "commands per taught gesture"),
        "order": (
            str,
            "shuffled",
            lambda v: v in ("shuffled", "blocked"),
            "'shuffled' or 'blocked' (all commands of a gesture together)",
        ),
        "everyday_each": (
            int,
            0,
            lambda v: v >= 0,
            "everyday (non-gesture) motions per user, drawn from 'everyday' as evenly as "
            "possible, after the commands",
        ),
        "everyday_mixed": (
            bool,
            False,
            None,
            "shuffle the everyday motions in among the commands instead of after them",
        ),
        "everyday_armed": (
            bool,
            False,
            None,
            "make them after the attention pose (the harshest case) instead of at rest",
        ),
        "everyday": (
            list,
            ["scratch_head", "stretch", "check_watch", "fold_arms", "hands_on_hips"],
            None,
            "the everyday motions to draw from (or gestures that are not taught)",
        ),
    },
    "loop": {
        "watch_turning": (
            bool,
            False,
            None,
            "watch behaviours that turn away from the user (the robot's --watch-turning)",
        ),
        "recentre": (
            bool,
            True,
            None,
            "turn back to the user after a behaviour (--no-recentre: false)",
        ),
    },
    "bystanders": {
        "count": (int, 0, lambda v: 0 <= v <= 5, "people walking about in view"),
        "distance": (float, 2.8, lambda v: 0.8 <= v <= 4.4, "m from the robot"),
        "acts": (
            int,
            0,
            lambda v: 0 <= v <= 200,
            "times per user a bystander stops, faces the robot, raises the attention pose "
            "and performs a gesture (negatives: a behaviour run for them is a false positive)",
        ),
        "gestures": (
            list,
            [],
            None,
            "what bystanders perform (default: the gestures the user teaches — the hardest)",
        ),
        "with_user": (
            bool,
            False,
            None,
            "bystanders act at the same time as one of the user's commands (a second user "
            "gesturing), instead of while the user stands at rest",
        ),
    },
}


def parse_band(text: str) -> int | None:
    """A Sakoe-Chiba R from the command line: a whole number of frames ≥ 0, or ``none``
    for no band (the API's ``band=None``; YAML's ``null``). ValueError otherwise."""
    word = str(text).strip().lower()
    if word in ("none", "null"):
        return None
    try:
        band = int(word)
    except ValueError:
        raise ValueError(
            f"a band is a whole number of frames ≥ 0 or 'none', got {text!r}"
        ) from None
    if band < 0:
        raise ValueError(f"a band is ≥ 0 frames, or 'none' for no band; got {text!r}")
    return band


@dataclass
class Scenario:
    """A validated scenario: ``values[section][key]`` with every default filled in."""

    path: str
    values: dict[str, dict] = field(default_factory=dict)

    def __getitem__(self, section: str) -> dict:
        return self.values[section]

    @property
    def name(self) -> str:
        return self.values[""]["name"]

    @property
    def seed(self) -> int:
        return self.values[""]["seed"]


def _line(node) -> int:
    return node.start_mark.line + 1


def load_scenario(path: str | Path, seed: int | None = None,
                  overrides: Sequence[str] = (), text: str | None = None) -> Scenario:  # fmt: skip
    """Read and validate a scenario file; ``seed`` overrides the file's, and each of
    ``overrides`` (``"section.key=value"``, the value in YAML, e.g. ``world.sway_deg=0``)
    one key, validated like the file's. ``text``: the scenario's YAML itself (``path``
    then only names it in messages), for scenarios built by a program."""
    import yaml

    path = Path(path)
    name = str(path)
    if text is None:
        try:
            text = path.read_text()
        except OSError as exc:
            raise ScenarioError(f"{name}: cannot read: {exc}") from exc
    try:
        root = yaml.compose(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f":{mark.line + 1}" if mark else ""
        raise ScenarioError(f"{name}{where}: not valid YAML: {exc}") from exc
    values = {sec: {k: spec[1] for k, spec in keys.items()} for sec, keys in SCHEMA.items()}
    if root is None:
        raise ScenarioError(f"{name}:1: empty scenario")
    if not isinstance(root, yaml.MappingNode):
        raise ScenarioError(f"{name}:{_line(root)}: a scenario is a mapping of sections")
    loader = yaml.SafeLoader("")
    for knode, vnode in root.value:
        key = knode.value
        if key in SCHEMA and key != "":
            if not isinstance(vnode, yaml.MappingNode):
                raise ScenarioError(f"{name}:{_line(vnode)}: {key}: expected a mapping")
            for k2, v2 in vnode.value:
                _set(name, key, k2, v2, values, loader)
        elif key in SCHEMA[""]:
            _set(name, "", knode, vnode, values, loader)
        else:
            known = [k for k in SCHEMA if k] + list(SCHEMA[""])
            hint = difflib.get_close_matches(key, known, 1)
            raise ScenarioError(
                f"{name}:{_line(knode)}: unknown key {key!r}"
                + (f" (did you mean {hint[0]!r}?)" if hint else "")
                + f"; known: {', '.join(known)}"
            )
    for text in overrides:
        _override(name, text, values, loader)
    if seed is not None:
        values[""]["seed"] = int(seed)
    _check_names(name, values)
    return Scenario(name, values)


def _set(name: str, section: str, knode, vnode, values: dict, loader) -> None:
    key = knode.value
    where = f"{name}:{_line(knode)}: {section + '.' if section else ''}{key}"
    spec = SCHEMA[section].get(key)
    if spec is None:
        hint = difflib.get_close_matches(key, list(SCHEMA[section]), 1)
        raise ScenarioError(
            f"{where}: unknown key"
            + (f" (did you mean {hint[0]!r}?)" if hint else "")
            + f"; known: {', '.join(SCHEMA[section])}"
        )
    kind, _, check, help_ = spec
    value = loader.construct_object(vnode, deep=True)
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    kinds = kind if isinstance(kind, tuple) else (kind,)
    if not isinstance(value, kinds) or (int in kinds and isinstance(value, bool)):
        names = " or ".join("null" if k is type(None) else k.__name__ for k in kinds)
        raise ScenarioError(f"{where}: expected {names} ({help_}), got {value!r}")
    if check is not None and not check(value):
        raise ScenarioError(f"{where}: {value!r} is out of range ({help_})")
    values[section][key] = value


def _override(name: str, text: str, values: dict, loader) -> None:
    """Apply one ``section.key=value`` override (the value parsed as YAML)."""
    import yaml

    target, eq, raw = text.partition("=")
    section, dot, key = target.strip().rpartition(".")
    if not eq or not key:
        raise ScenarioError(f"{name}: override {text!r}: expected section.key=value")
    if section not in SCHEMA or (not dot and key not in SCHEMA[""]):
        known = ", ".join(k for k in SCHEMA if k)
        raise ScenarioError(f"{name}: override {text!r}: unknown section {section!r}; "
                            f"known: {known}")  # fmt: skip
    try:
        node = yaml.compose(f"{key}: {raw.strip() or 'null'}")
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{name}: override {text!r}: not valid YAML: {exc}") from exc
    knode, vnode = node.value[0]
    _set(f"{name} (override)", section, knode, vnode, values, loader)


def _check_names(name: str, values: dict) -> None:
    from ..interaction.behaviours import BEHAVIOURS
    from ..recognition.rules import make_rule
    from ..sim.bodygestures import BODY_GESTURES
    from ..sim.gestures import EVERYDAY, GESTURES, HALF_GESTURES
    from ..sim.users import PRESETS, SimUser

    p = values["protocol"]
    known = [*GESTURES, *BODY_GESTURES]
    for g in p["teach"]:
        if g not in known:
            raise ScenarioError(
                f"{name}: protocol.teach: unknown gesture {g!r}; known: {', '.join(known)}"
            )
    for g in p["everyday"]:
        if g in p["teach"] or (g not in EVERYDAY and g not in HALF_GESTURES and g not in known):
            raise ScenarioError(
                f"{name}: protocol.everyday: {g!r} is not an everyday motion, a half gesture "
                f"(half_<gesture>) or a gesture that is not taught; known motions: "
                f"{', '.join(EVERYDAY)}"
            )
    by = values["bystanders"]
    for g in by["gestures"]:
        if g not in known and g not in EVERYDAY and g not in HALF_GESTURES:
            raise ScenarioError(
                f"{name}: bystanders.gestures: unknown gesture or motion {g!r}; known: "
                f"{', '.join([*known, *EVERYDAY])}"
            )
    if by["acts"] and not by["count"]:
        raise ScenarioError(f"{name}: bystanders.acts needs a bystander (bystanders.count ≥ 1)")
    for g in p["teach"]:
        b = p["behaviour_of"].get(g, g)
        if b not in BEHAVIOURS and values["world"]["behaviours"]:
            raise ScenarioError(
                f"{name}: protocol: gesture {g!r} means behaviour {b!r}, which "
                f"does not exist; known: {', '.join(BEHAVIOURS)}"
            )
    if values["users"]["preset"] not in PRESETS:
        raise ScenarioError(
            f"{name}: users.preset: unknown preset "
            f"{values['users']['preset']!r}; known: {', '.join(PRESETS)}"
        )
    r = values["recognizer"]
    try:
        make_rule(r["rule"], **r["rule_params"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ScenarioError(f"{name}: recognizer.rule: {exc}") from exc
    try:
        SimUser(**values["users"]["overrides"])
    except (TypeError, ValueError) as exc:
        raise ScenarioError(f"{name}: users.overrides: {exc}") from exc
