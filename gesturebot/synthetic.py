"""Synthetic hand trajectories of the paper's four gestures, without a simulator.

These are the paper's features written down directly — both hands minus the torso, in the
sensor frame, metres, 10 Hz — for the recogniser's tests and the demonstration that runs
before the simulated world exists. The simulator's humanoid and tracker (later issues)
replace them for every result that claims to say something about a robot: here nothing
goes through a depth camera or a skeleton tracker.

Feature order, per frame (D = 6): left hand x, y, z, then right hand x, y, z, each minus
the torso, in the sensor frame of REP 103 (x away from the camera, y to the camera's
left, z up) for a user standing in front of the robot and facing it. The user's own
right is then the sensor's +y.

A gesture is a path of both hands in the user's body frame (x forward, y to the user's
left, z up, origin at the torso joint) over a phase from 0 to 1. An execution samples
that path at 10 Hz after a per-user style (size, amplitude, offset, tempo) and
per-execution variation (non-uniform time warp, amplitude and offset wobble, tracker
jitter) drawn from a seeded :class:`numpy.random.Generator`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .paper import PAPER_GESTURES

__all__ = [
    "PAPER_GESTURES",
    "RATE_HZ",
    "UserStyle",
    "gesture_path",
    "perform",
    "population_memories",
    "random_user",
]

#: Sampling rate of the paper's features (§IV).
RATE_HZ = 10.0
#: The paper's four gestures (§V.A), in the order of its tables.

# Hands hanging at the sides, body frame, metres from the torso joint.
_REST_LEFT = np.array([0.05, 0.20, -0.42])
_REST_RIGHT = np.array([0.05, -0.20, -0.42])
_NOMINAL_S = {
    "move_right": 4.0,
    "move_left": 4.0,
    "turn_back_and_forth": 4.4,
    "rotate_in_circle": 4.2,
}


def _keyframes(points: list[np.ndarray], phase: np.ndarray) -> np.ndarray:
    """Smooth (cosine-eased) interpolation through equally spaced keyframes; (K, 3)."""
    pts = np.asarray(points)
    seg = np.clip(phase, 0.0, 1.0) * (len(pts) - 1)
    k = np.minimum(seg.astype(int), len(pts) - 2)
    u = seg - k
    w = (1.0 - np.cos(np.pi * u)) / 2.0
    return pts[k] * (1.0 - w)[:, None] + pts[k + 1] * w[:, None]


def _mirror(p: np.ndarray) -> np.ndarray:
    return p * np.array([1.0, -1.0, 1.0])


def gesture_path(name: str, phase: np.typing.ArrayLike) -> np.ndarray:
    """Both hands' positions in the body frame at the given phases in [0, 1].

    Returns an array of shape (K, 2, 3): per phase, left hand then right hand, metres
    from the torso joint, body frame (x forward, y left, z up).
    """
    phase = np.asarray(phase, dtype=float)
    rest_l = np.repeat(_REST_LEFT[None], len(phase), axis=0)
    rest_r = np.repeat(_REST_RIGHT[None], len(phase), axis=0)
    if name in ("move_right", "move_left"):
        # Hand out to the side palm up, in toward the centre line, back out (§V.A).
        side = np.array([0.15, -0.55, -0.12])
        centre = np.array([0.38, -0.05, -0.05])
        path = _keyframes([_REST_RIGHT, side, centre, side, _REST_RIGHT], phase)
        if name == "move_right":
            return np.stack([rest_l, path], axis=1)
        return np.stack([_mirror(path), rest_r], axis=1)
    if name == "turn_back_and_forth":
        # Both forearms rotate up at the elbows, palms toward the face, twice.
        low = np.array([0.32, -0.20, -0.12])
        high = np.array([0.14, -0.17, 0.34])
        right = _keyframes([_REST_RIGHT, low, high, low, high, low, _REST_RIGHT], phase)
        return np.stack([_mirror(right), right], axis=1)
    if name == "rotate_in_circle":
        # The right hand draws one circle in the air, in the frontal plane.
        centre = np.array([0.45, -0.25, 0.35])
        radius = 0.25
        lead = np.clip(phase / 0.15, 0.0, 1.0)
        trail = np.clip((phase - 0.85) / 0.15, 0.0, 1.0)
        theta = 2.0 * np.pi * np.clip((phase - 0.15) / 0.7, 0.0, 1.0)
        circle = centre + radius * np.stack(
            [np.zeros_like(theta), -np.sin(theta), -np.cos(theta)], axis=1
        )
        bottom = centre + np.array([0.0, 0.0, -radius])
        e_in = ((1 - np.cos(np.pi * lead)) / 2)[:, None]
        e_out = ((1 - np.cos(np.pi * trail)) / 2)[:, None]
        right = np.where(
            (phase < 0.15)[:, None],
            _REST_RIGHT * (1 - e_in) + bottom * e_in,
            np.where((phase > 0.85)[:, None], bottom * (1 - e_out) + _REST_RIGHT * e_out, circle),
        )
        return np.stack([rest_l, right], axis=1)
    raise KeyError(f"unknown gesture {name!r}; known: {', '.join(PAPER_GESTURES)}")


@dataclass(frozen=True)
class UserStyle:
    """How one simulated user performs gestures (persistent across executions).

    size : body scale (1.0: an adult of about 1.75 m).
    amplitude : scale of the hands' excursion from rest.
    offset : (3,) metres added to both hands (e.g. works higher), body frame.
    tempo : speed factor (2.0: twice as fast as nominal).
    variability : per-execution variation, 1.0 typical, larger for "forced" movers.
    jitter : tracker noise, standard deviation in metres per coordinate.
    """

    size: float = 1.0
    amplitude: float = 1.0
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    tempo: float = 1.0
    variability: float = 1.0
    jitter: float = 0.01


def random_user(rng: np.random.Generator) -> UserStyle:
    """Draw a user style: sizes 0.85–1.1, amplitude 0.8–1.2, tempo 0.7–1.4, … (seeded)."""
    return UserStyle(
        size=float(rng.uniform(0.85, 1.1)),
        amplitude=float(rng.uniform(0.8, 1.2)),
        offset=tuple(float(v) for v in rng.normal(0.0, [0.02, 0.02, 0.04])),
        tempo=float(rng.uniform(0.7, 1.4)),
        variability=float(rng.uniform(0.6, 1.6)),
        jitter=float(rng.uniform(0.015, 0.035)),
    )


def _time_warp(rng: np.random.Generator, n: int, strength: float) -> np.ndarray:
    """A random monotone map of [0, 1] onto itself, n samples, identity at strength 0."""
    knots = 1.0 + strength * rng.uniform(-0.5, 0.5, size=6)
    density = np.interp(np.linspace(0, 1, n), np.linspace(0, 1, len(knots)), knots)
    cum = np.concatenate([[0.0], np.cumsum(density[:-1])])
    return cum / cum[-1] if cum[-1] > 0 else np.linspace(0, 1, n)


def perform(
    name: str,
    rng: np.random.Generator,
    style: UserStyle | None = None,
    *,
    amplitude: float = 1.0,
    rate_hz: float = RATE_HZ,
) -> np.ndarray:
    """One execution of gesture ``name`` by a user of ``style``: array (N, 6), metres, 10 Hz.

    ``amplitude`` scales this execution's excursion on top of the style's (e.g. 1.5 for
    the paper's user who drew "a much wider circle than he had trained").
    """
    style = style or UserStyle()
    v = style.variability
    duration = _NOMINAL_S[name] / style.tempo * float(np.exp(rng.normal(0.0, 0.08 * v)))
    n = max(2, round(duration * rate_hz) + 1)
    phase = _time_warp(rng, n, strength=1.0 * v)
    hands = gesture_path(name, phase)  # (n, 2, 3)
    rest = np.stack([_REST_LEFT, _REST_RIGHT])[None]
    scale = style.amplitude * amplitude * float(np.exp(rng.normal(0.0, 0.10 * v)))
    wobble = rng.normal(0.0, 0.03 * v, size=3)
    hands = rest + (hands - rest) * scale
    hands = hands * style.size + np.asarray(style.offset) + wobble
    hands = hands + rng.normal(0.0, style.jitter, size=hands.shape)
    # body frame -> sensor frame of a user facing the robot: a half turn about z
    sensor = hands * np.array([-1.0, -1.0, 1.0])
    return np.ascontiguousarray(sensor.reshape(n, 6))


def population_memories(users: int, rng: np.random.Generator, uses: int = 16):
    """What a recogniser holds for each of ``users`` simulated users.

    Each user teaches the paper's four gestures once and gives ``uses`` commands (learned
    when accepted). Returns a list of ``(examples, probe)`` per user: ``examples`` maps
    each gesture to its stored :class:`~gesturebot.recognition.Example` objects, and
    ``probe`` is one more execution by the same user, of gesture ``user % 4``.
    """
    from .recognition import Recognizer

    out = []
    for u in range(users):
        style = random_user(rng)
        own = Recognizer(clock=lambda: 0.0)
        for name in PAPER_GESTURES:
            own.teach(name, perform(name, rng, style))
        for _ in range(uses):
            own.recognize(perform(PAPER_GESTURES[int(rng.integers(4))], rng, style))
        out.append(({g.label: g.examples for g in own}, perform(PAPER_GESTURES[u % 4], rng, style)))
    return out
