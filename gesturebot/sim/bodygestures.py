"""Whole-body gestures: legs, hips and arms together, from motion capture or keyframes.

The gestures of :mod:`gesturebot.sim.gestures` are hand paths: the legs, hips and trunk
stand still. These move the whole body. Each :class:`BodyGesture` has a source:

* a :class:`ClipWindow` — a window of a DeepMimic motion-capture clip shipped in
  pybullet_data, retargeted onto the humanoid by :func:`gesturebot.sim.mocap.load_clip`
  (per body height, cached). The clip's walk over the ground is dropped: the person stays
  where they stand, before the robot. The legs are the clip's, in the hips' own heading
  (as ``load_clip`` reads them). Our trunk cannot twist, so for a clip that does not
  turn, the arms are *untwisted*: each hand's offset from its shoulder is turned by the
  clip's heading (its shoulder line) relative to the window's start, so a punch thrown
  while the captured shoulders turn goes where it went in the capture, not along our
  shoulder line. A clip that turns (``turns=True``: ``spin``, ``spinkick``, ``dance``)
  turns the person through the base's yaw instead, corrected to whole turns so that the
  person ends facing the robot again. Either way the hands are then solved again by the
  arm IK from the resting arm, at most :data:`MAX_HAND_STEP` apart and with each arm
  angle changing by at most :data:`MAX_ARM_STEP` per frame: where a captured wrist leaves
  our arm's reach (behind the back) the IK's posture would jump, and a hand that jumps is
  no motion a person makes;
* a :class:`Composed` motion — a function of the phase (0 → 1) giving joint angles, and
  for gestures that move the person a base path (``side_step``); those here are written as
  joint-angle keyframes, cosine-eased between keyframes for fluid movers and linear for
  "forced" ones, like the hand paths. As a hand path starts at its first point, reached by
  the approach from rest, a composed gesture starts at its first keyframe.

``mirrored`` swaps the person's left and right (:func:`mirror_angles`,
:func:`mirror_base`): ``kick_left`` is ``kick`` with the other leg, toward the other side.

:func:`perform_body` (what :meth:`SimUser.perform <gesturebot.sim.users.SimUser.perform>`
calls for a name in :data:`BODY_GESTURES`) makes one execution: rest in the user's idle
pose, blend into the gesture's first frame (0.45 s / tempo, eased, in joint space), the
gesture, a hold, the blend back to the idle pose and rest again, so the robot's pose
detectors see rest, the gesture, rest. The user's traits apply as for the arm gestures
(``tempo``, ``tempo_spread``, ``tempo_variation`` — a non-uniform time warp of the phase —,
``hesitation``, ``pause_before_idle``, ``wide_probability`` — at most :data:`WIDE_BODY`
× wider —, ``glitch_probability``, ``teach_tempo``, ``pause_probability`` and
``pause_length``, ``extent_spread`` — cut short only);
``amplitude`` and ``amplitude_spread`` scale every angle's deviation from the idle pose
(clipped to :data:`~gesturebot.sim.humanoid.ANGLE_LIMITS`; a base's path on the ground
scales too and blends in and out with the angles, a turn does neither); ``jitter`` becomes
a slow angle noise (:data:`JITTER_RAD_PER_M`), faded in and out with the movement;
``fluid`` eases keyframed gestures (motion capture is played as captured); the idle pose
is the user's own (``pose_sloppiness``); ``offset``, ``offset_spread``, ``tremor``,
``lift``, ``plane_drift``, ``hand_lag`` and ``rest_sloppiness`` (the hand paths' metres)
are not used.

Not reproduced: the root's height (a jump shows as the knees, hips and arms; a duck bends
the knees and hips, which lifts the feet instead of lowering the body), the trunk's lean
and twist, the clips' steps over the ground.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from .gestures import POSES, keyframes
from .humanoid import ANGLE_LIMITS, ANGLES, BodyProportions
from .kinematics import arm_fk, arm_ik, shoulder_offset
from .mocap import load_clip
from .users import POSE_HZ, Glitch, Performance, SimUser, path_phase

__all__ = ["BLEND_S", "BODY_GESTURES", "JITTER_RAD_PER_M", "BodyGesture", "ClipWindow",
           "Composed", "body_gesture", "mirror_angles", "mirror_base", "perform_body"]  # fmt: skip

#: how much wider a "much wider" execution of a whole-body gesture is, at most (× the
#: deviation of every angle from rest; the arm gestures' paths take ``wide_factor`` itself)
WIDE_BODY = 1.15

#: s at tempo 1: the blend from the idle pose into a gesture and back (as the arm
#: gestures' approach and return).
BLEND_S = 0.45
#: rad of slow angle noise per metre of the user's ``jitter`` (a hand's deviation of
#: 3 cm is about 0.05 rad of the shoulder's 0.6 m lever).
JITTER_RAD_PER_M = 1.5
#: m: the most a clip's hand target moves in one frame at 30 Hz (4.5 m/s at tempo 1)
MAX_HAND_STEP = 0.15
#: rad: the most a clip's arm angle changes in one frame at 30 Hz (6 rad/s at tempo 1),
#: where the IK's posture jumps between two solutions all the same
MAX_ARM_STEP = 0.2
_LEAD, _TAIL = 0.3, 1.5  # s of rest before and after (as the arm gestures)
_ARM = ("shoulder_flexion", "shoulder_abduction", "shoulder_rotation", "elbow_flexion")
#: the nominal idle pose, every angle
REST: dict[str, float] = dict.fromkeys(ANGLES, 0.0) | POSES["idle"]

#: (angles name → (T,) rad, base (T, 3) x, y m and yaw rad, or None)
Motion = tuple[dict[str, np.ndarray], np.ndarray | None]


# -- mirroring ----------------------------------------------------------------------------------
def _swap(name: str) -> str:
    if name.startswith("left_"):
        return "right_" + name.removeprefix("left_")
    if name.startswith("right_"):
        return "left_" + name.removeprefix("right_")
    return name


def mirror_angles(angles: Mapping[str, np.ndarray | float]) -> dict:
    """The person's left and right swapped: ``left_*`` ↔ ``right_*`` (the humanoid's angles
    are anatomical and mirror-symmetric, so a left hip abduction of 0.3 rad is the mirror
    image of a right one of 0.3 rad: no sign changes), and ``neck_yaw`` (to the person's
    left) negated."""
    out = {}
    for name, value in angles.items():
        out[_swap(name)] = -value if name == "neck_yaw" else value
    return out


def mirror_base(base: np.ndarray | None) -> np.ndarray | None:
    """A base path (T, 3) — x forward, y to the person's left (m), yaw to the left (rad),
    in the starting frame — mirrored left for right: y and yaw negated."""
    if base is None:
        return None
    return np.asarray(base, dtype=np.float64) * np.array([1.0, -1.0, -1.0])


# -- sources ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ClipWindow:
    """The window ``start``–``end`` (s) of DeepMimic clip ``clip``; ``turns``: the person
    turns with the clip (the base's yaw, corrected to whole turns), else they keep facing
    ahead and the arms are untwisted (module docstring)."""

    clip: str
    start: float
    end: float
    turns: bool = False

    def __post_init__(self) -> None:
        if not (0.0 <= self.start < self.end):
            raise ValueError(f"clip window must have 0 <= start < end, got {self}")

    @property
    def duration(self) -> float:
        return self.end - self.start

    def summary(self) -> str:
        turn = ", turning" if self.turns else ""
        return f"`{self.clip}` {self.start:.2f}–{self.end:.2f} s{turn}"

    def motion(self, phase: np.ndarray, body: BodyProportions, fluid: bool = True) -> Motion:
        t, table, base = _clip_table(self.clip, self.start, self.end, self.turns, body.height)
        at = np.clip(phase, 0.0, 1.0) * self.duration
        angles = {n: np.interp(at, t, table[:, i]) for i, n in enumerate(_CLIP_ANGLES)}
        if base is None:
            return angles, None
        return angles, np.stack([np.interp(at, t, base[:, i]) for i in range(3)], axis=1)


@dataclass(frozen=True)
class Composed:
    """A motion written directly: ``function(phase (T,), fluid)`` → (angles it moves, name →
    (T,) rad, absolute; base (T, 3) or None); ``text`` says what it is for the docs."""

    function: Callable[[np.ndarray, bool], Motion]
    text: str

    def summary(self) -> str:
        return f"composed: {self.text}"

    def motion(self, phase: np.ndarray, body: BodyProportions, fluid: bool = True) -> Motion:
        return self.function(np.clip(phase, 0.0, 1.0), fluid)


_CLIP_ANGLES = tuple(n for n in ANGLES if not n.startswith("neck_"))  # the clips' neck: still


def _rotate_z(v: np.ndarray, angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1], v[:, 2]], axis=1)


@functools.lru_cache(maxsize=256)
def _clip_table(clip: str, start: float, end: float, turns: bool,
                height: float) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:  # fmt: skip
    """(times (K,) s from the window's start, angles (K, len(_CLIP_ANGLES)), base (K, 3) or
    None) of a clip window retargeted onto a person ``height`` m tall; read-only arrays."""
    body = BodyProportions.from_height(height)
    perf = load_clip(clip, body)
    if end > perf.duration + 1e-9:
        perf = load_clip(clip, body, loops=math.ceil(end / perf.duration - 1e-9))
    if end > perf.duration + 1e-6:
        raise ValueError(f"clip {clip!r} is {perf.duration:.2f} s long; window ends at {end}")
    keep = (perf.times >= start - 1e-9) & (perf.times <= end + 1e-9)
    times = perf.times[keep] - start
    angles = {n: perf.angles[n][keep] for n in _CLIP_ANGLES}
    yaw = perf.base[keep, 2] - perf.base[keep, 2][0]
    base = None
    if turns:  # turn in place, and end facing ahead again: a whole number of turns
        whole = 2 * math.pi * round(yaw[-1] / (2 * math.pi))
        yaw = yaw + (whole - yaw[-1]) * times / times[-1]
        base = np.column_stack([np.zeros_like(yaw), np.zeros_like(yaw), yaw])
    for side in ("left", "right"):
        # the hands where the capture put them (a clip that does not turn: with the person
        # facing ahead), at most MAX_HAND_STEP apart, solved again from the resting arm
        names = [f"{side}_{j}" for j in _ARM]
        _, hand = arm_fk(body, side, *(angles[n] for n in names))
        sh = shoulder_offset(body, side)
        target = hand if turns else sh + _rotate_z(hand - sh, yaw)
        target = _rate_limited(target, MAX_HAND_STEP * (times[1] - times[0]) * POSE_HZ)
        arm = arm_ik(body, side, target, previous={n: REST[n] for n in names})
        # where the IK's posture jumps (a target out of reach, then back), a quick swing
        step = MAX_ARM_STEP * (times[1] - times[0]) * POSE_HZ
        solved = _rate_limited(np.stack([arm[n] for n in names], axis=1), step, norm=np.inf)
        angles.update({n: solved[:, i] for i, n in enumerate(names)})
    table = np.stack([np.clip(angles[n], *ANGLE_LIMITS[n]) for n in _CLIP_ANGLES], axis=1)
    for a in (times, table, base):
        if a is not None:
            a.flags.writeable = False
    return times, table, base


def _rate_limited(path: np.ndarray, step: float, norm: float = 2) -> np.ndarray:
    """``path`` (T, D) followed with at most ``step`` between two samples (the ``norm``
    of the difference)."""
    out = np.array(path, dtype=np.float64)
    for k in range(1, len(out)):
        d = out[k] - out[k - 1]
        n = float(np.linalg.norm(d, ord=norm))
        if n > step:
            out[k] = out[k - 1] + d * (step / n)
    return out


def _keys(*frames: Mapping[str, float], text: str) -> Composed:
    """Equally spaced joint-angle keyframes (absolute rad; an angle a keyframe leaves out is
    at :data:`REST`; ``"y"``: the base's sideways position, m, to the person's left)."""
    names = [n for n in ANGLES if any(n in f for f in frames)]
    unknown = {k for f in frames for k in f} - set(ANGLES) - {"y"}
    if unknown:
        raise ValueError(f"unknown angles in keyframes: {sorted(unknown)}")
    pts = np.array([[f.get(n, REST[n]) for n in names] for f in frames])
    ys = np.array([[f.get("y", 0.0)] for f in frames]) if any("y" in f for f in frames) else None

    def motion(phase: np.ndarray, fluid: bool) -> Motion:
        v = keyframes(pts, phase, fluid)
        angles = {n: v[:, i] for i, n in enumerate(names)}
        if ys is None:
            return angles, None
        zero = np.zeros(len(phase))
        return angles, np.column_stack([zero, keyframes(ys, phase, fluid)[:, 0], zero])

    return Composed(motion, text)


def _both(**angles: float) -> dict[str, float]:
    """The same angles on both sides: ``hip_flexion=1.2`` → left and right."""
    return {f"{side}_{n}": v for n, v in angles.items() for side in ("left", "right")}


def _side(side: str, **angles: float) -> dict[str, float]:
    return {f"{side}_{n}": v for n, v in angles.items()}


# -- the vocabulary -------------------------------------------------------------------------------
@dataclass(frozen=True)
class BodyGesture:
    """A named whole-body gesture: ``source`` (a :class:`ClipWindow` or a :class:`Composed`
    motion), whether it is ``mirrored`` (left for right), its nominal ``duration`` (s, the
    gesture alone: the blends in and out of the idle pose are added), a one-line
    ``description`` and ``moves``, the OpenNI joints it must move (relative to the torso)."""

    name: str
    source: ClipWindow | Composed
    duration: float
    description: str
    moves: tuple[str, ...]
    mirrored: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"{self.name}: duration must be positive, got {self.duration!r}")
        if isinstance(self.source, ClipWindow) and abs(self.duration - self.source.duration) > 1e-9:
            raise ValueError(f"{self.name}: a clip's duration is its window's")

    @property
    def clip(self) -> str | None:
        """The DeepMimic clip it comes from (None: composed)."""
        return self.source.clip if isinstance(self.source, ClipWindow) else None

    @property
    def turns(self) -> bool:
        return isinstance(self.source, ClipWindow) and self.source.turns

    def motion(self, phase: np.ndarray, body: BodyProportions, fluid: bool = True) -> Motion:
        """The gesture's own angles (the ones it moves) and base at ``phase`` (T,) in [0, 1]
        for a person of proportions ``body``, mirrored if it is."""
        angles, base = self.source.motion(np.asarray(phase, dtype=np.float64), body, fluid)
        if self.mirrored:
            return mirror_angles(angles), mirror_base(base)
        return angles, base


def _clip(name: str, clip: str, start: float, end: float, description: str,
          moves: tuple[str, ...], turns: bool = False) -> BodyGesture:  # fmt: skip
    window = ClipWindow(clip, start, end, turns)
    return BodyGesture(name, window, window.duration, description, moves)


def _mirrored(g: BodyGesture, name: str, description: str) -> BodyGesture:
    return BodyGesture(name, g.source, g.duration, description,
                       tuple(_swap(j) for j in g.moves), not g.mirrored)  # fmt: skip


_GUARD = _both(shoulder_flexion=0.6, shoulder_abduction=0.3, elbow_flexion=2.3) | _side(
    "left", hip_flexion=0.25, knee_flexion=0.2) | _side("right", knee_flexion=0.25)  # fmt: skip


def _jab(side: str) -> dict[str, float]:
    return _GUARD | _side(side, shoulder_flexion=1.5, shoulder_abduction=0.12, elbow_flexion=0.05)


def _knee_up(side: str) -> dict[str, float]:
    other = "right" if side == "left" else "left"
    return (_side(side, hip_flexion=1.3, knee_flexion=1.5, shoulder_flexion=-0.4,
                  elbow_flexion=0.4)
            | _side(other, shoulder_flexion=0.6, elbow_flexion=1.0))  # fmt: skip


_OPEN = _both(shoulder_abduction=2.5, elbow_flexion=0.15, hip_abduction=0.42)
_CHEST = _both(shoulder_flexion=0.9, shoulder_abduction=0.3, elbow_flexion=2.1, knee_flexion=0.2)
_PUSHED = _both(shoulder_flexion=1.5, shoulder_abduction=0.15, elbow_flexion=0.1) | _side(
    "left", hip_flexion=0.5, knee_flexion=0.35) | _side("right", knee_flexion=0.2)  # fmt: skip
_CROUCH = _both(hip_flexion=1.3, knee_flexion=2.1, shoulder_flexion=2.0, shoulder_abduction=0.3,
                elbow_flexion=2.2) | {"neck_pitch": 0.6}  # fmt: skip

# the arms held in a symmetric guard: a kick with either leg looks the same to the hands
_GUARD_ARMS = _both(shoulder_flexion=0.6, shoulder_abduction=0.3, elbow_flexion=2.3)


def _front_kick(side: str) -> Composed:
    chamber = _GUARD_ARMS | _side(side, hip_flexion=1.2, knee_flexion=1.7)
    out = _GUARD_ARMS | _side(side, hip_flexion=1.4, knee_flexion=0.15)
    return _keys(
        _GUARD_ARMS,
        chamber,
        out,
        chamber,
        _GUARD_ARMS,
        text=f"arms in guard, the {side} knee up, the {side} leg kicked out forward and back",
    )


_kick = _clip("kick", "kick", 0.0, 1.5, "the right leg kicks out to the side and back, "
              "arms in guard (the clip's turning kick, in the hips' frame)",
              ("right_foot",))  # fmt: skip
_punch = _clip("punch", "punch", 0.0, 2.1, "a step into a right punch and back",
               ("right_hand",))  # fmt: skip

_LIST = [
    _kick,
    _mirrored(_kick, "kick_left", "the kick mirrored: the left leg, out to the left"),
    _punch,
    _mirrored(_punch, "punch_left", "the punch mirrored: a left punch"),
    _clip("spinkick", "spinkick", 0.0, 1.25, "a full turn with a high kick of the right leg",
          ("right_foot", "left_shoulder"), turns=True),
    _clip("jump", "jump", 0.0, 1.7, "a jump: arms swing back then forward, knees tucked "
          "(the body does not leave the ground)", ("left_foot", "right_foot")),
    _clip("spin", "spin", 0.0, 2.5, "a wind-up and one full turn in place, arms rising",
          ("left_shoulder", "right_shoulder", "left_hand"), turns=True),
    _clip("dance", "dance_a", 0.0, 1.6, "a dance step turning once, arms swinging",
          ("left_hand", "right_hand"), turns=True),
    BodyGesture("duck", _keys(_CROUCH, _CROUCH, text="knees and hips bent, forearms over the "
                              "head, head bowed: held"),
                1.2, "a duck: knees and hips bent, forearms up over the head",
                ("left_foot", "right_foot", "left_hand", "right_hand")),
    # the torso-relative features cannot see the person move over the ground: the step
    # shows in the legs, held apart while the person shifts, and in the arms held out
    # for balance (with the legs together and the arms down mid-step, the robot's rest
    # test would end the recording there)
    BodyGesture("side_step", _keys(
        _side("left", hip_abduction=0.7) | _both(shoulder_abduction=0.5) | {"y": 0.12},
        _both(hip_abduction=0.4, shoulder_abduction=0.5) | {"y": 0.42},
        _both(hip_abduction=0.4, shoulder_abduction=0.5) | {"y": 0.42},
        _side("right", hip_abduction=0.7) | _both(shoulder_abduction=0.5) | {"y": 0.3},
        _side("right", hip_abduction=0.2) | {"y": 0.0},
        text="the left leg out, the base 0.42 m to the left, legs apart and arms out; the "
             "right leg out, back"),
        2.4, "a step to the person's left and back", ("left_foot", "right_foot")),
    BodyGesture("jumping_jacks", _keys(_OPEN, {}, _OPEN, {}, _OPEN,
                                       text="arms 143° and legs 24° out to the sides, 3 times"),
                2.4, "three jumping jacks: arms and legs out to the sides together",
                ("left_hand", "right_hand", "left_foot", "right_foot")),
    BodyGesture("two_handed_push", _keys(_CHEST, _PUSHED, _PUSHED, _CHEST,
                                         text="both hands from the chest pushed out, the left "
                                         "leg forward"),
                1.5, "both hands pushed out from the chest with a step forward",
                ("left_hand", "right_hand")),
    BodyGesture("punch_combo", _keys(_GUARD, _jab("left"), _GUARD, _jab("right"), _GUARD,
                                     _jab("left"), _GUARD, _jab("right"), _GUARD,
                                     text="guard, then left, right, left, right punches"),
                2.4, "left-right punches from a guard, twice", ("left_hand", "right_hand")),
    # real people's kicks differ in the legs alone (the real takes' four kicks are the
    # paper's method's confusions, docs/real.md): two kicks with the same arms
    BodyGesture("front_kick", _front_kick("right"), 1.6,
                "a front kick of the right leg, arms held in guard", ("right_foot",)),
    BodyGesture("front_kick_left", _front_kick("left"), 1.6,
                "a front kick of the left leg, arms held in guard", ("left_foot",)),
    BodyGesture("march", _keys(_knee_up("left"), {}, _knee_up("right"), {}, _knee_up("left"),
                               {}, _knee_up("right"),
                               text="knees up 75° alternately, arms swinging opposite, 4 steps"),
                2.4, "marching on the spot: knees up alternately, four steps",
                ("left_knee", "right_knee")),
]  # fmt: skip

#: Every whole-body gesture by name.
BODY_GESTURES: dict[str, BodyGesture] = {g.name: g for g in _LIST}


def body_gesture(name: str) -> BodyGesture:
    """The whole-body gesture ``name``; unknown names raise KeyError listing the known ones."""
    found = BODY_GESTURES.get(name)
    if found is None:
        raise KeyError(f"unknown whole-body gesture {name!r}; known: {', '.join(BODY_GESTURES)}")
    return found


# -- performing -----------------------------------------------------------------------------------
def _ease(u: np.ndarray) -> np.ndarray:
    return (1.0 - np.cos(np.pi * np.clip(u, 0.0, 1.0))) / 2.0


def _angle_noise(rng: np.random.Generator, times: np.ndarray, sigma: float) -> np.ndarray:
    """(T, len(ANGLES)) slow random deviation of σ ``sigma`` rad: per angle, three random
    sinusoids of 0.14–0.7 Hz (drawn even when ``sigma`` is 0, keeping the stream aligned)."""
    freq = rng.uniform(0.2, 1.0, (len(ANGLES), 3)) * 0.7
    phase = rng.uniform(0, 2 * np.pi, (len(ANGLES), 3))
    if sigma <= 0:
        return np.zeros((len(times), len(ANGLES)))
    wave = np.sin(2 * np.pi * freq[None] * times[:, None, None] + phase[None])
    return sigma * np.sqrt(2.0 / 3.0) * wave.sum(axis=2)


def perform_body(user: SimUser, name: str, rng: np.random.Generator, *, training: bool = False,
                 amplitude: float = 1.0) -> Performance:  # fmt: skip
    """One execution of the whole-body gesture ``name`` by ``user``, from their idle pose
    back to it (the module docstring says how each trait applies). ``segment`` is the
    gesture from its first movement out of the idle pose to the body back at rest; ``base``
    is set when the gesture moves the person (relative to where they stand); a glitch can
    hit the ``training`` take's hand."""
    g = body_gesture(name)
    # per execution, drawn in the order the arm gestures draw them (no offset here). Cut
    # short, the motion stops early; never overdone (since 2026-12-18: the captured motion
    # is already at full stretch, and scaling its angles further whips the hands faster
    # than a person can move them — so a wide execution is at most WIDE_BODY ×)
    tempo, amp, wide = user.draw_size(rng, training, amplitude, min(user.wide_factor, WIDE_BODY))
    hesitation, hold, pause, extent = user.draw_timing(rng)
    extent = min(extent, 1.0)
    move = g.duration / tempo
    blend = BLEND_S / tempo
    t_start = _LEAD + hesitation
    t_path = t_start + blend
    t_hold = t_path + move + pause[1]
    t_ret = t_hold + hold
    t_end = t_ret + blend
    times = np.arange(0.0, t_end + _TAIL + 1e-9, 1.0 / POSE_HZ)
    whole = path_phase(times, t_path, move, pause, user.tempo_variation, rng)
    phase = whole * extent
    idle = user.pose("idle", rng)
    rest = np.array([idle[n] for n in ANGLES])
    own, base = g.motion(phase, user.body, user.fluid)
    if base is not None and extent < 1.0:  # a turn or a step cut short is still finished:
        base = g.motion(whole, user.body, user.fluid)[1]  # the person ends facing the robot
    table = np.repeat(rest[None], len(times), axis=0)
    for n, v in own.items():
        table[:, ANGLES.index(n)] = v
    # in from rest, out to rest (eased); the amplitude scales the deviation from rest
    w = np.where(times < t_path, _ease((times - t_start) / blend),
                 np.where(times > t_ret, 1.0 - _ease((times - t_ret) / blend), 1.0))  # fmt: skip
    noise = _angle_noise(rng, times, user.jitter * JITTER_RAD_PER_M)
    table = rest + (table - rest) * (w * amp)[:, None] + noise * w[:, None]
    lo = np.array([ANGLE_LIMITS[n][0] for n in ANGLES])
    hi = np.array([ANGLE_LIMITS[n][1] for n in ANGLES])
    table = np.clip(table, lo, hi)
    if base is not None:  # a path on the ground scales and blends like the angles; a turn
        base = np.column_stack([base[:, :2] * (w * amp)[:, None], base[:, 2]])  # does not
    glitch = None
    if training and rng.random() < user.glitch_probability:
        hand = next((j for j in g.moves if j.endswith("_hand")), "right_hand")
        glitch = Glitch(hand, t_path + rng.uniform(0.1, 0.6) * move, rng.uniform(0.3, 0.8),
                        tuple(float(v) for v in rng.normal(0.0, 0.25, 3)))  # fmt: skip
    angles = {n: table[:, i].copy() for i, n in enumerate(ANGLES)}
    return Performance(name, times, angles, (t_start, t_end), glitch, wide, base)
