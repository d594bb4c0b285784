"""What the humanoid performs: gestures and static poses as hand paths and joint angles.

A gesture is a path of one or both hands in the person's body frame (x forward, y to the
person's left, z up), metres from OpenNI's torso point, written for a 1.75 m adult and
scaled by the performer's height; the arm angles that follow it come from the analytic
inverse kinematics of :mod:`gesturebot.sim.kinematics`. What the recogniser sees is what
the tracker reports of the humanoid so posed — never the path itself.

The paper's four (§V.A): ``move_right`` (the right hand out to the side, in toward the
centre line, back out), ``move_left`` (the same with the left hand),
``turn_back_and_forth`` (both forearms rotate up at the elbows, palms toward the face,
twice) and ``rotate_in_circle`` (the right hand draws a circle in the air). Thirteen more
that gesture researchers use, with deliberately confusable pairs (:data:`CONFUSABLE`).
The humanoid has no forearm pronation, so "palm up" / "palm down" is not modelled: the
tracker only sees the hand point.

Static poses (:data:`POSES`): ``t_pose`` (teach), ``attention`` (the left hand raised:
command), ``idle`` (hands at the sides).

Whole-body gestures (legs, hips and arms, from motion capture or joint-angle keyframes)
are in :mod:`gesturebot.sim.bodygestures`; :func:`is_gesture` knows every name
:meth:`~gesturebot.sim.users.SimUser.perform` performs.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..paper import PAPER_GESTURES

__all__ = ["CONFUSABLE", "EVERYDAY", "GESTURES", "HALF_GESTURES", "PAPER_GESTURES", "POSES",
           "HandPath", "gesture", "is_gesture"]  # fmt: skip


@dataclass(frozen=True)
class HandPath:
    """A named hand path. ``paths(phase, fluid)`` maps phases (T,) in [0, 1] to a dict
    with the moving hands' positions (T, 3) ("left" and/or "right"), body frame, metres
    from the torso point of a 1.75 m adult; a hand not in the dict rests at the side.
    ``fluid=False`` is a "forced" mover: constant speed between keyframes, abrupt turns."""

    name: str
    duration: float  # nominal seconds, the path alone (the approach and return are added)
    paths: Callable[[np.ndarray, bool], dict[str, np.ndarray]]
    description: str
    closed: bool = False  # the path comes back to its start (a circle): it can start anywhere


def _ease(u: np.ndarray, fluid: bool) -> np.ndarray:
    return (1.0 - np.cos(np.pi * u)) / 2.0 if fluid else u


def keyframes(points, phase: np.ndarray, fluid: bool = True) -> np.ndarray:
    """Interpolate equally spaced keyframes (K, 3) at phases (T,): cosine-eased between
    keyframes when ``fluid`` (the hand slows into each), linear otherwise ("forced")."""
    pts = np.asarray(points, dtype=np.float64)
    seg = np.clip(phase, 0.0, 1.0) * (len(pts) - 1)
    k = np.minimum(seg.astype(int), len(pts) - 2)
    w = _ease(seg - k, fluid)[:, None]
    return pts[k] * (1.0 - w) + pts[k + 1] * w


def _mirror(p: np.ndarray) -> np.ndarray:
    return p * np.array([1.0, -1.0, 1.0])


def _circle(centre, radius: float, phase: np.ndarray, turns: float = 1.0,
            start: float = 0.0) -> np.ndarray:  # fmt: skip
    """A circle in the frontal (y–z) plane, clockwise as the performer sees it, from the
    bottom (``start`` 0; −0.25: from its inner side, nearest the centre line; a fraction
    of a turn); a phase beyond 1 (an overdone circle, up to 1.5) goes on around."""
    th = 2 * np.pi * (turns * np.clip(phase, 0.0, 1.5) + start)
    c = np.asarray(centre, dtype=np.float64)
    return c + radius * np.stack([np.zeros_like(th), -np.sin(th), -np.cos(th)], axis=1)


def _repeat(a, b, times: int):
    return [a, b] * times + [a]


def _hold(point):
    return lambda ph, fluid: {"right": np.repeat(np.asarray(point, float)[None], len(ph), 0)}


def _right(points):
    return lambda ph, fluid: {"right": keyframes(points, ph, fluid)}


def _left(points):
    return lambda ph, fluid: {"left": keyframes([_mirror(np.asarray(p)) for p in points], ph,
                                                fluid)}  # fmt: skip


def _both(points):
    def paths(ph, fluid):
        right = keyframes(points, ph, fluid)
        return {"right": right, "left": _mirror(right)}

    return paths


_SIDE = (0.15, -0.55, -0.12)
_CENTRE = (0.38, -0.05, -0.05)
_LOW = (0.32, -0.20, -0.12)
_HIGH = (0.14, -0.17, 0.34)

_LIST = [
    HandPath("move_right", 2.4, _right([_SIDE, _CENTRE, _SIDE]),
            "right hand out to the side, in toward the centre line, back out (paper #1)"),
    HandPath("move_left", 2.4, _left([_SIDE, _CENTRE, _SIDE]),
            "the same with the left hand (paper #2)"),
    HandPath("turn_back_and_forth", 3.0, _both(_repeat(_LOW, _HIGH, 2)),
            "both forearms rotate up at the elbows toward the face, twice (paper #3)"),
    HandPath("rotate_in_circle", 2.6,  # begun at its inner side (2026-12-18; at the bottom before)
            lambda ph, fluid: {"right": _circle((0.38, -0.25, 0.25), 0.22, ph, start=-0.25)},
            "the right hand draws a circle in the air (paper #4)", closed=True),
    HandPath("wave", 2.0, _right([(0.15, -0.25, 0.45), (0.15, -0.45, 0.45)] * 3
                                + [(0.15, -0.25, 0.45)]),
            "right hand raised beside the head, waving side to side three times"),
    HandPath("beckon", 2.0, _right(_repeat((0.45, -0.12, 0.0), (0.22, -0.12, 0.08), 3)),
            "right hand in front, curling toward the body three times"),
    HandPath("push", 2.2, _both(_repeat((0.18, -0.15, 0.15), (0.55, -0.15, 0.15), 2)),
            "both hands push forward from the chest, twice"),
    HandPath("stop_palm", 1.6, _hold((0.55, -0.2, 0.25)),
            "right arm held out forward at shoulder height"),
    HandPath("swipe_left", 1.4, _right([(0.35, -0.45, 0.05), (0.35, 0.25, 0.05)]),
            "right hand sweeps across the chest to the left"),
    HandPath("swipe_right", 1.4, _right([(0.35, 0.25, 0.05), (0.35, -0.45, 0.05)]),
            "right hand sweeps across the chest to the right"),
    HandPath("swipe_up", 1.4, _right([(0.35, -0.2, -0.2), (0.3, -0.2, 0.55)]),
            "right hand sweeps up from the belly to above the head"),
    HandPath("swipe_down", 1.4, _right([(0.3, -0.2, 0.55), (0.35, -0.2, -0.2)]),
            "right hand sweeps down from above the head to the belly"),
    HandPath("two_handed_circle", 2.8,
            lambda ph, fluid: {"right": (r := _circle((0.4, -0.25, 0.15), 0.2, ph)),
                               "left": _mirror(r)},
            "both hands draw mirrored circles", closed=True),
    HandPath("clap", 2.0, _both(_repeat((0.35, -0.25, 0.05), (0.38, -0.04, 0.05), 3)),
            "the hands meet in front of the chest three times"),
    HandPath("point", 1.6, _hold((0.6, -0.4, 0.25)),
            "right arm points ahead and to the right at shoulder height"),
    HandPath("small_circle", 2.0,
            lambda ph, fluid: {"right": _circle((0.45, -0.2, 0.35), 0.1, ph)},
            "a small circle, higher: confusable with rotate_in_circle", closed=True),
    HandPath("high_move_right", 2.4, _right([(0.15, -0.55, 0.2), (0.4, -0.05, 0.2),
                                            (0.15, -0.55, 0.2)]),
            "move_right at shoulder height: confusable with move_right"),
]  # fmt: skip

#: Every gesture by name.
GESTURES: dict[str, HandPath] = {g.name: g for g in _LIST}

#: Pairs made to be confused: same hand, similar path, different size or height.
CONFUSABLE: tuple[tuple[str, str], ...] = (
    ("rotate_in_circle", "small_circle"),
    ("move_right", "high_move_right"),
    ("move_right", "swipe_left"),
    ("swipe_up", "wave"),
)

#: Everyday motions that are not gestures (for counting false positives): a user
#: scratching the head, stretching, checking a watch, folding the arms, hands on hips.
EVERYDAY: dict[str, HandPath] = {g.name: g for g in [
    HandPath("scratch_head", 2.0, _right(_repeat((0.05, -0.12, 0.62), (0.0, -0.08, 0.58), 3)),
            "the right hand scratches the top of the head"),
    HandPath("stretch", 2.5, lambda ph, fluid: {"right": keyframes(
        [(0.1, -0.3, 0.3), (0.0, -0.25, 0.85), (0.1, -0.3, 0.3)], ph, fluid),
        "left": _mirror(keyframes([(0.1, -0.3, 0.3), (0.0, -0.25, 0.85), (0.1, -0.3, 0.3)],
                                  ph, fluid))}, "both arms stretch up over the head"),
    HandPath("check_watch", 2.0, _left([(0.3, -0.05, 0.0), (0.3, -0.05, 0.02)]),
            "the left forearm comes up in front to read a watch"),
    HandPath("fold_arms", 2.5, lambda ph, fluid: {"right": np.repeat(
        np.array([[0.22, 0.08, 0.05]]), len(ph), 0), "left": np.repeat(
        np.array([[0.25, -0.08, 0.02]]), len(ph), 0)}, "the arms are folded across the chest"),
    HandPath("hands_on_hips", 2.0, lambda ph, fluid: {"right": np.repeat(
        np.array([[0.0, -0.28, -0.2]]), len(ph), 0), "left": np.repeat(
        np.array([[0.0, 0.28, -0.2]]), len(ph), 0)}, "hands on the hips"),
]}  # fmt: skip

#: Static poses as joint angles (radians).
POSES: dict[str, dict[str, float]] = {
    "idle": {"left_shoulder_abduction": 0.06, "right_shoulder_abduction": 0.06},
    "t_pose": {"left_shoulder_abduction": np.pi / 2, "right_shoulder_abduction": np.pi / 2},
    # the left hand raised beside the head (higher, it leaves the Kinect's view at 3.6 m)
    "attention": {"left_shoulder_abduction": 2.1, "left_elbow_flexion": 1.3,
                  "right_shoulder_abduction": 0.06},
}  # fmt: skip


def _half(g: HandPath) -> HandPath:
    return HandPath(f"half_{g.name}", g.duration / 2.0,
                    lambda ph, fluid: g.paths(0.5 * np.asarray(ph), fluid),
                    f"{g.name} broken off half way, then back to rest")  # fmt: skip


#: Half gestures (negatives: a person who starts a gesture and thinks better of it): the
#: first half of every gesture's path, then back to rest, as ``half_<gesture>``. Kept apart
#: from :data:`EVERYDAY` (whose list the soak draws from).
HALF_GESTURES: dict[str, HandPath] = {f"half_{n}": _half(g) for n, g in GESTURES.items()}


def gesture(name: str) -> HandPath:
    """The gesture called ``name`` (a gesture, an everyday motion or a half gesture);
    unknown names raise KeyError listing the known ones."""
    found = GESTURES.get(name) or EVERYDAY.get(name) or HALF_GESTURES.get(name)
    if found is None:
        raise KeyError(f"unknown gesture {name!r}; known: {', '.join(GESTURES)} "
                       f"(and everyday motions: {', '.join(EVERYDAY)}; half gestures: "
                       f"half_<gesture>)")  # fmt: skip
    return found


def is_gesture(name: str) -> bool:
    """Whether :meth:`~gesturebot.sim.users.SimUser.perform` performs ``name``: a gesture
    (:data:`GESTURES`), an everyday motion (:data:`EVERYDAY`), a half gesture
    (:data:`HALF_GESTURES`) or a whole-body gesture
    (:data:`~gesturebot.sim.bodygestures.BODY_GESTURES`)."""
    from .bodygestures import BODY_GESTURES  # (it imports this module)

    return name in GESTURES or name in EVERYDAY or name in HALF_GESTURES or name in BODY_GESTURES
