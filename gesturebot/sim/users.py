"""Simulated users: how one person performs gestures and poses, and populations of them.

A :class:`SimUser` holds one person's persistent traits; :meth:`SimUser.perform` turns a
gesture into a :class:`Performance` — joint angles over time at 30 Hz for the humanoid —
drawing the execution's own variation from a seeded generator. Every parameter, in the
units it is drawn in:

===========================  ==============================================================
trait                        meaning
===========================  ==============================================================
``height``                   body height, m (the humanoid's proportions follow it)
``tempo``                    speed relative to the nominal gesture (0.6–1.6)
``tempo_spread``             per-execution log-normal spread of the tempo
``tempo_variation``          speed variation within an execution (0: steady)
``amplitude``                scale of the hand paths about their centre
``amplitude_spread``         per-execution log-normal spread of that scale
``offset``                   (3,) m added to the paths (works higher, further out…)
``offset_spread``            per-execution σ of an extra offset, m
``jitter``                   σ of a slow random deviation along each execution, m
``tremor``                   amplitude of a hand tremor, m; ``tremor_hz`` its frequency
``fluid``                    True: eased, fluid movement; False: "forced", constant speed
``hesitation``               mean pause before moving, s
``pause_before_idle``        mean hold at the end of the path before the hands drop, s
``pose_sloppiness``          σ of the static poses' angles, rad
``wide_probability``         chance an execution is performed much wider (× ``wide_factor``)
``glitch_probability``       chance the tracker glitches during the training take
``pause_probability``        chance an execution stops part-way for a moment (then goes on)
``pause_length``             mean length of that pause, s (exponential)
``extent_spread``            per-execution log-normal spread of how far the path is taken:
                             below 1 the gesture is cut short (the hand turns back early),
                             above 1 it is overdone (the excursion goes further)
``plane_drift``              σ of the angles (rad, about the vertical and the lateral axis)
                             by which the path drifts out of its plane along an execution
``rest_sloppiness``          σ of where the hands first come to rest after a gesture, m
                             (forward, outward and up from the true rest), before they
                             settle to it
``attention_drop``           σ by which the attention pose's raised arm is held lower, rad
                             (half-normal, on the shoulder's abduction)
``attention_hold``           how long the attention pose is held at least, s (plus an
                             exponential 0.3 s); the robot needs 1 s of it
``hand_lag``                 σ of how far (fraction of the path) the left hand runs behind
                             or ahead of the right in a two-handed gesture
``lift``                     how high the hands rise: heights above the torso centre are
                             scaled by it (1: as demonstrated; below 1 the hands are kept
                             low, as by someone ill at ease)
``teach_tempo``              the training take's tempo relative to the user's own (below 1:
                             demonstrated carefully, more slowly than later commands)
``circle_start``             σ of where a drawn circle (a closed path) starts, rad about its
                             centre: the whole circle turned in its plane
``circle_aspect``            per-execution log-normal spread of a drawn circle's roundness:
                             its width × e^a, its height × e^−a (an ellipse, area kept)
===========================  ==============================================================

Presets (:data:`PRESETS`): ``ideal`` (the nominal gesture, nothing random), ``expert``,
``novice`` (the paper's volunteers, ill at ease before a robot; fitted so that the paper's
method on ``scenarios/paper_study.yaml`` gives the paper's Table I and Table II, see
docs/users.md), ``nervous`` (every trait harder).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, fields, replace

import numpy as np

from .gestures import POSES, gesture
from .humanoid import ANGLE_LIMITS, ANGLES, BodyProportions
from .kinematics import arm_ik, torso_offset

__all__ = ["PRESETS", "STANDING_DISTANCE_M", "Glitch", "Performance", "Population", "SimUser",
           "path_phase", "sequence", "time_warp"]  # fmt: skip

#: Where a simulated user stands before the robot, m (camera to torso): every study, env,
#: take and table uses it unless told otherwise (scenarios: ``users.distance``).
STANDING_DISTANCE_M = 3.9
POSE_HZ = 30.0
_ADULT = 1.75


@dataclass(frozen=True)
class Glitch:
    """A tracking error: ``joint``'s reported position jumps by ``offset`` (3,) m, sensor
    frame, from ``start`` for ``duration`` seconds (times relative to the performance)."""

    joint: str
    start: float
    duration: float
    offset: tuple[float, float, float]


@dataclass(frozen=True)
class Performance:
    """Joint angles over time for the humanoid: ``times`` (T,) s from 0, ``angles`` name →
    (T,) rad. ``segment`` (start, end) s is the gesture itself: from the first movement
    out of the idle pose to the hands back at the sides. ``glitch`` is a tracking error
    to apply to what the tracker reports (or None)."""

    label: str
    times: np.ndarray
    angles: dict[str, np.ndarray]
    segment: tuple[float, float]
    glitch: Glitch | None = None
    wide: bool = False
    #: (T, 3) x, y (m) and yaw (rad) of the person relative to where they stood at the
    #: start, in that starting frame (motion capture walks); None: standing still
    base: np.ndarray | None = None

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    @functools.cached_property
    def _table(self) -> tuple[list[str], np.ndarray, np.ndarray] | None:
        """The angles' names, the times (T,) and the angles as one (A, T) float64 table
        (kept: a Performance's arrays are not changed after it is made); None where
        np.interp would refuse them (an angle not of the times' length)."""
        names = list(self.angles)
        times = np.asarray(self.times, dtype=np.float64)
        rows = [np.asarray(self.angles[n], dtype=np.float64) for n in names]
        if times.ndim != 1 or any(r.shape != times.shape for r in rows):
            return None
        table = np.array(rows) if rows else np.empty((0, len(times)))
        return names, times, table

    def __getstate__(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k != "_table"}  # rebuilt on use

    def at(self, t: float) -> dict[str, float]:
        """The angles at time ``t`` (s), linearly interpolated; held beyond the ends.

        Each value is bit for bit ``np.interp(t, times, angle)``: the same interval, the
        same special cases and the same arithmetic, for every angle at once (the
        simulated users' pose updates, 30 a second, spent most of their time in one
        ``np.interp`` call per angle)."""
        x = float(t)
        if self._table is None or math.isnan(x) or len(self._table[1]) < 2:
            return self._at_one_by_one(x)  # np.interp's errors and special cases
        names, xp, fp = self._table
        n = len(xp)
        j = int(np.searchsorted(xp, x, side="right")) - 1  # xp[j] <= x < xp[j + 1]
        if j < 0:
            values = fp[:, 0]
        elif j >= n - 1 or xp[j] == x:
            values = fp[:, min(j, n - 1)]
        else:
            with np.errstate(all="ignore"):  # np.interp warns of nothing
                slope = (fp[:, j + 1] - fp[:, j]) / (xp[j + 1] - xp[j])
                values = slope * (x - xp[j]) + fp[:, j]
            if np.isnan(values).any():  # numpy's other direction, for non-finite angles
                return self._at_one_by_one(x)
        return dict(zip(names, values.tolist(), strict=True))

    def _at_one_by_one(self, t: float) -> dict[str, float]:
        return {n: float(np.interp(t, self.times, v)) for n, v in self.angles.items()}

    def script(self, start: float, origin: tuple[float, float, float] = (0.0, 0.0, 0.0)):
        """A humanoid script (``Humanoid.script``) that plays this from world time
        ``start``; a performance with a ``base`` moves the person from ``origin``
        (x, y, yaw in the world)."""
        if self.base is None:
            return lambda t: self.at(t - start)
        x0, y0, yaw0 = origin
        c, s = math.cos(yaw0), math.sin(yaw0)

        def script(t: float) -> dict:
            angles: dict = self.at(t - start)
            bx, by, byaw = (float(np.interp(t - start, self.times, self.base[:, i]))
                            for i in range(3))  # fmt: skip
            angles["base"] = (x0 + c * bx - s * by, y0 + s * bx + c * by, yaw0 + byaw)
            return angles

        return script


@dataclass(frozen=True)
class SimUser:
    """One simulated person's traits (see the module docstring for each)."""

    height: float = _ADULT
    tempo: float = 1.0
    tempo_spread: float = 0.0
    tempo_variation: float = 0.0
    amplitude: float = 1.0
    amplitude_spread: float = 0.0
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    offset_spread: float = 0.0
    jitter: float = 0.0
    tremor: float = 0.0
    tremor_hz: float = 9.0
    fluid: bool = True
    hesitation: float = 0.0
    pause_before_idle: float = 0.3
    pose_sloppiness: float = 0.0
    wide_probability: float = 0.0
    wide_factor: float = 1.6
    glitch_probability: float = 0.0
    pause_probability: float = 0.0
    pause_length: float = 0.4
    extent_spread: float = 0.0
    plane_drift: float = 0.0
    rest_sloppiness: float = 0.0
    attention_drop: float = 0.0
    attention_hold: float = 1.5
    teach_tempo: float = 1.0
    hand_lag: float = 0.0
    lift: float = 1.0
    circle_start: float = 0.0
    circle_aspect: float = 0.0

    def __post_init__(self) -> None:
        BodyProportions.from_height(self.height)  # validates the height
        checks = {
            "tempo": (0.3, 3.0), "tempo_spread": (0.0, 1.0), "tempo_variation": (0.0, 0.9),
            "amplitude": (0.2, 3.0), "amplitude_spread": (0.0, 1.0),
            "offset_spread": (0.0, 0.5), "jitter": (0.0, 0.5), "tremor": (0.0, 0.1),
            "tremor_hz": (0.5, 20.0), "hesitation": (0.0, 10.0),
            "pause_before_idle": (0.0, 10.0), "pose_sloppiness": (0.0, 1.0),
            "wide_probability": (0.0, 1.0), "wide_factor": (1.0, 3.0),
            "glitch_probability": (0.0, 1.0), "pause_probability": (0.0, 1.0),
            "pause_length": (0.0, 5.0), "extent_spread": (0.0, 0.5), "plane_drift": (0.0, 0.8),
            "rest_sloppiness": (0.0, 0.3), "attention_drop": (0.0, 1.0),
            "attention_hold": (0.0, 10.0), "teach_tempo": (0.3, 3.0), "hand_lag": (0.0, 0.3),
            "lift": (0.3, 1.5), "circle_start": (0.0, 1.0), "circle_aspect": (0.0, 0.5),
        }  # fmt: skip
        for name, (lo, hi) in checks.items():
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and lo <= value <= hi):
                raise ValueError(f"SimUser.{name} must be in [{lo}, {hi}], got {value!r}")
        if len(self.offset) != 3 or not all(math.isfinite(v) and abs(v) < 0.5 for v in self.offset):
            raise ValueError(
                f"SimUser.offset must be three numbers under 0.5 m, got {self.offset!r}"
            )

    @property
    def body(self) -> BodyProportions:
        return BodyProportions.from_height(self.height)

    # -- poses --------------------------------------------------------------------------------
    def pose(self, name: str, rng: np.random.Generator) -> dict[str, float]:
        """The static pose ``name`` ("idle", "t_pose", "attention") as this user holds it:
        every angle off by N(0, pose_sloppiness²), kept inside the joint limits."""
        if name not in POSES:
            raise KeyError(f"unknown pose {name!r}; known: {', '.join(POSES)}")
        angles = dict.fromkeys(ANGLES, 0.0) | POSES[name]
        noise = rng.standard_normal(len(ANGLES)) * self.pose_sloppiness
        if name == "attention" and self.attention_drop > 0:  # the raised arm held lower
            angles["left_shoulder_abduction"] -= abs(float(rng.normal(0.0, self.attention_drop)))
        for (n, v), e in zip(angles.items(), noise, strict=True):
            lo, hi = ANGLE_LIMITS[n]
            angles[n] = float(min(max(v + e, lo), hi))
        return angles

    def hold(self, name: str, rng: np.random.Generator) -> float:
        """How long (s) this user holds the static pose ``name`` before a gesture: the
        attention pose ``attention_hold``, any other 1.5 s, plus an exponential 0.3 s."""
        least = self.attention_hold if name == "attention" else 1.5
        return least + float(rng.exponential(0.3))

    def draw_size(
        self, rng: np.random.Generator, training: bool, amplitude: float, wide_factor: float
    ) -> tuple[float, float, bool]:
        """This execution's tempo, amplitude and whether it is the rare "much wider" one
        (× ``wide_factor``): the first draws of every execution, arm or whole-body."""
        tempo = self.tempo * math.exp(rng.normal(0.0, self.tempo_spread))
        if training:
            tempo *= self.teach_tempo
        amp = self.amplitude * amplitude * math.exp(rng.normal(0.0, self.amplitude_spread))
        wide = bool(rng.random() < self.wide_probability)
        return tempo, amp * wide_factor if wide else amp, wide

    def draw_timing(self, rng: np.random.Generator) -> tuple[float, float, tuple, float]:
        """This execution's hesitation before moving (s), hold before the rest (s), inner
        pause (:meth:`draw_pause`) and extent (:meth:`draw_extent`), in that order."""
        hesitation = float(rng.exponential(self.hesitation)) if self.hesitation > 0 else 0.0
        hold = float(rng.exponential(self.pause_before_idle)) if self.pause_before_idle else 0.0
        return hesitation, hold, self.draw_pause(rng), self.draw_extent(rng)

    def draw_pause(self, rng: np.random.Generator) -> tuple[float, float]:
        """This execution's inner pause: (where along the path 0–1, length s), or (0, 0).
        Draws nothing when ``pause_probability`` is 0 (users without it replay as before)."""
        if self.pause_probability > 0 and rng.random() < self.pause_probability:
            return float(rng.uniform(0.25, 0.75)), float(rng.exponential(self.pause_length))
        return 0.0, 0.0

    def draw_extent(self, rng: np.random.Generator) -> float:
        """How far this execution takes the path (1: as demonstrated; 0.6–1.5)."""
        if self.extent_spread <= 0:
            return 1.0
        return float(np.clip(math.exp(rng.normal(0.0, self.extent_spread)), 0.6, 1.5))

    def draw_circle(self, rng: np.random.Generator) -> tuple[float, float] | None:
        """This execution's (start angle rad, log aspect) for a closed path, or None (and
        nothing drawn) when ``circle_start`` and ``circle_aspect`` are both 0."""
        if self.circle_start <= 0 and self.circle_aspect <= 0:
            return None
        return float(rng.normal(0.0, self.circle_start)), float(rng.normal(0.0, self.circle_aspect))

    # -- gestures -----------------------------------------------------------------------------
    def perform(self, name: str, rng: np.random.Generator, *, training: bool = False,
                amplitude: float = 1.0) -> Performance:  # fmt: skip
        """One execution of gesture ``name``, from the idle pose back to it.

        ``training`` marks the take that teaches the gesture (the only one a tracking
        glitch can hit); ``amplitude`` scales this execution on top of the user's own.
        A whole-body gesture (:data:`~gesturebot.sim.bodygestures.BODY_GESTURES`) is
        performed by :func:`~gesturebot.sim.bodygestures.perform_body`.
        """
        from .bodygestures import BODY_GESTURES, perform_body  # (imports this module)

        if name in BODY_GESTURES:
            return perform_body(self, name, rng, training=training, amplitude=amplitude)
        g = gesture(name)
        body = self.body
        scale = self.height / _ADULT
        # per execution: tempo, size, place, and the rare "much wider" execution
        tempo, amp, wide = self.draw_size(rng, training, amplitude, self.wide_factor)
        shift = np.asarray(self.offset) + rng.normal(0.0, self.offset_spread, 3)
        hesitation, hold, pause, extent = self.draw_timing(rng)
        drift = rng.normal(0.0, self.plane_drift, 2) if self.plane_drift > 0 else None
        reshape = self.draw_circle(rng) if g.closed else None
        if reshape is not None:  # each hand's circle centre: its path's mean over one turn
            ring = g.paths(np.linspace(0.0, 1.0, 64, endpoint=False), True)
        move = g.duration / tempo
        approach = 0.45 / tempo
        ret = 0.45 / tempo
        settle = 0.8 / tempo if self.rest_sloppiness > 0 else 0.0
        lead, tail = 0.3, 1.5  # idle before and after: the recorder needs its idle second
        t_start = lead + hesitation
        t_path = t_start + approach
        t_hold = t_path + move + pause[1]
        t_ret = t_hold + hold
        t_end = t_ret + ret + settle
        total = t_end + tail
        times = np.arange(0.0, total + 1e-9, 1.0 / POSE_HZ)
        # the phase along the path, with speed varying inside the execution
        phase = path_phase(times, t_path, move, pause, self.tempo_variation, rng)
        # cut short: the path ends early; overdone: a circle goes on around (keyframed
        # paths stop at their end, and their excursion is made larger below)
        paths = g.paths(phase * extent, self.fluid)
        if len(paths) == 2 and self.hand_lag > 0:  # the hands out of step
            lag = float(rng.normal(0.0, self.hand_lag))
            late = np.clip(phase - lag, 0.0, 1.0) * extent
            paths["left"] = g.paths(late, self.fluid)["left"]
        torso = torso_offset(body)
        idle = self.pose("idle", rng)
        sloppy = (np.abs(rng.normal(0.0, self.rest_sloppiness, 3))
                  if self.rest_sloppiness > 0 else np.zeros(3))  # fmt: skip
        angles = dict(idle)
        # slow deviation (jitter) and tremor, the same for both hands' frames of a take
        slow = _smooth_noise(rng, times, 0.7, self.jitter)
        tremor = self.tremor * np.sin(2 * np.pi * self.tremor_hz * times
                                      + rng.uniform(0, 2 * np.pi, (3, 1))).T  # fmt: skip
        for side, path in paths.items():
            if extent > 1.0:  # overdone: the excursion from the start goes further
                path = path[:1] + (path - path[:1]) * extent
            if reshape is not None:  # a circle started elsewhere, drawn as an ellipse
                centre = ring[side].mean(axis=0)
                path = _reshape(path, centre, *reshape, mirrored=side == "left")
            if drift is not None:  # the path leaves its plane progressively
                path = _drift(path, phase, drift)
            if self.lift != 1.0:  # the hands kept low (or raised higher)
                up = np.where(path[:, 2] > 0, path[:, 2] * self.lift, path[:, 2])
                path = np.column_stack([path[:, :2], up])
            centre = path.mean(axis=0)
            p = (centre + (path - centre) * amp) * scale + shift
            # approach from and return to the resting hand, eased, in target space; a
            # sloppy rest first comes down beside it (forward, outward, up), then settles
            rest = _rest_hand(body, side, idle)
            near = rest + sloppy * (1.0, -1.0 if side == "right" else 1.0, 1.0)
            p_in = _blend(rest, p[0], (times - t_start) / approach)
            p_out = _blend(p[-1], near, (times - t_ret) / ret)
            if settle:
                p_out = np.where(
                    (times > t_ret + ret)[:, None],
                    _blend(near, rest, (times - t_ret - ret) / settle),
                    p_out,
                )
            target = np.where((times < t_path)[:, None], p_in,
                              np.where((times > t_ret)[:, None], p_out, p))  # fmt: skip
            moving = (times > t_start) & (times < t_end)
            target = target + (slow + tremor) * moving[:, None]
            arm = arm_ik(body, side, target + torso,
                         previous={n: idle[n] for n in idle if n.startswith(side)})  # fmt: skip
            angles.update(arm)
        out = {n: np.full(len(times), v) if np.isscalar(v) else np.asarray(v)
               for n, v in angles.items()}  # fmt: skip
        glitch = None
        if training and rng.random() < self.glitch_probability:
            hand = "right_hand" if "right" in paths else "left_hand"
            glitch = Glitch(hand, t_path + rng.uniform(0.1, 0.6) * move, rng.uniform(0.3, 0.8),
                            tuple(rng.normal(0.0, 0.25, 3)))  # fmt: skip
        return Performance(name, times, out, (t_start, t_end), glitch, wide)


def path_phase(
    times: np.ndarray,
    t_path: float,
    move: float,
    pause: tuple[float, float],
    variation: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """The phase (T,) in [0, 1] along a gesture's path at ``times`` (s): 0 until
    ``t_path``, then across ``move`` s, stopping ``pause[1]`` s at the fraction ``pause[0]``
    of the way, then :func:`time_warp` by ``variation`` (drawn from ``rng``)."""
    tau = np.asarray(times, dtype=np.float64) - t_path
    at, length = pause
    if length > 0:
        tau = np.where(tau < at * move, tau, np.maximum(at * move, tau - length))
    return time_warp(np.clip(tau / move, 0.0, 1.0), variation, rng)


def _drift(path: np.ndarray, phase: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """``path`` (T, 3) turned about its first point by ``phase`` × (yaw, pitch) rad: about
    the vertical, then about the lateral axis — the arm leaves the plane it started in."""
    yaw, pitch = phase * angles[0], phase * angles[1]
    d = path - path[:1]
    cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    x, y = cy * d[:, 0] - sy * d[:, 1], sy * d[:, 0] + cy * d[:, 1]
    x, z = cp * x + sp * d[:, 2], -sp * x + cp * d[:, 2]
    return path[:1] + np.column_stack([x, y, z])


def _reshape(
    path: np.ndarray, centre: np.ndarray, angle: float, aspect: float, mirrored: bool = False
) -> np.ndarray:
    """``path`` (T, 3) of a closed gesture turned by ``angle`` rad about ``centre`` in the
    frontal (y–z) plane — the same circle, started elsewhere along it — then stretched
    × e^``aspect`` across and × e^−``aspect`` up and down about ``centre``. ``mirrored``: the
    left hand of a two-handed gesture, turned the other way (the mirror image)."""
    a = -angle if mirrored else angle
    d = path - centre
    y = np.cos(a) * d[:, 1] - np.sin(a) * d[:, 2]
    z = np.sin(a) * d[:, 1] + np.cos(a) * d[:, 2]
    return centre + np.column_stack([d[:, 0], y * math.exp(aspect), z * math.exp(-aspect)])


def time_warp(phase: np.ndarray, variation: float, rng: np.random.Generator) -> np.ndarray:
    """``phase`` (T,) in [0, 1], non-decreasing, re-timed so that the speed along it varies
    by ±``variation`` (a sinusoid of 1–2.5 periods and random phase, two draws from
    ``rng``); the ends stay at 0 and 1. ``variation`` 0: ``phase`` itself, nothing drawn."""
    if variation > 0:
        k = rng.uniform(1.0, 2.5)
        w = rng.uniform(0, 2 * np.pi)
        speed = 1.0 + variation * np.sin(2 * np.pi * k * phase + w)
        cum = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(phase))])
        phase = cum / cum[-1] if cum[-1] > 0 else phase
    return phase


def _blend(a: np.ndarray, b: np.ndarray, u: np.ndarray) -> np.ndarray:
    w = (1.0 - np.cos(np.pi * np.clip(u, 0.0, 1.0))) / 2.0
    return a * (1.0 - w)[:, None] + b * w[:, None]


def _rest_hand(body: BodyProportions, side: str, idle: dict[str, float]) -> np.ndarray:
    from .kinematics import arm_fk

    _, hand = arm_fk(body, side, idle[f"{side}_shoulder_flexion"],
                     idle[f"{side}_shoulder_abduction"], idle[f"{side}_shoulder_rotation"],
                     idle[f"{side}_elbow_flexion"])  # fmt: skip
    return hand[0] - torso_offset(body)


def _smooth_noise(rng: np.random.Generator, times: np.ndarray, hz: float, sigma: float):
    """(T, 3) smooth random deviation of standard deviation ``sigma`` (m): a sum of three
    random sinusoids per axis below ``hz``."""
    if sigma <= 0:
        rng.random(18)  # keep the stream aligned with and without jitter
        return np.zeros((len(times), 3))
    freq = rng.uniform(0.2, 1.0, (3, 3)) * hz
    phase = rng.uniform(0, 2 * np.pi, (3, 3))
    wave = np.sin(2 * np.pi * freq[None] * times[:, None, None] + phase[None])  # (T, 3, 3)
    return sigma * np.sqrt(2.0 / 3.0) * wave.sum(axis=2)


#: Named user presets: the traits' distributions (see Population).
PRESETS: dict[str, dict[str, tuple]] = {
    # name: trait -> ("fixed", v) | ("uniform", lo, hi) | ("normal", mu, sigma, lo, hi)
    "ideal": {},
    "expert": {
        "height": ("normal", 1.74, 0.08, 1.5, 2.0),
        "tempo": ("uniform", 0.9, 1.2),
        "tempo_spread": ("fixed", 0.04),
        "tempo_variation": ("fixed", 0.1),
        "amplitude_spread": ("fixed", 0.04),
        "offset_spread": ("fixed", 0.01),
        "jitter": ("fixed", 0.01),
        "tremor": ("fixed", 0.002),
        "pause_before_idle": ("fixed", 0.2),
    },
    # the paper's volunteers (§V.C: ill at ease before a robot), fitted so that the paper's
    # method on scenarios/paper_study.yaml lands on its Table I and Table II (docs/users.md:
    # the fit, its figures and the command that remeasures them)
    "novice": {
        "height": ("normal", 1.72, 0.09, 1.5, 2.0),
        "tempo": ("uniform", 0.95, 1.25),
        "tempo_spread": ("fixed", 0.10),
        "tempo_variation": ("uniform", 0.15, 0.35),
        "amplitude": ("uniform", 0.9, 1.1),
        "amplitude_spread": ("fixed", 0.10),
        # hands kept low and near the body: 6 cm nearer, 12 cm lower, and what rises above
        # the chest raised only 75–95 % as high as demonstrated
        "offset": ("offset", 0.02, (-0.06, 0.0, -0.12)),
        "lift": ("uniform", 0.75, 0.95),
        "offset_spread": ("fixed", 0.03),
        "jitter": ("uniform", 0.03, 0.045),
        "tremor": ("fixed", 0.003),
        "fluid": ("bernoulli", 0.8),
        "hesitation": ("fixed", 0.3),
        "pause_probability": ("fixed", 0.25),
        "pause_length": ("fixed", 0.5),
        "extent_spread": ("fixed", 0.12),
        "plane_drift": ("fixed", 0.2),
        "hand_lag": ("fixed", 0.08),
        "pause_before_idle": ("fixed", 0.4),
        "rest_sloppiness": ("fixed", 0.04),
        "pose_sloppiness": ("fixed", 0.08),
        "attention_drop": ("fixed", 0.15),
        "attention_hold": ("uniform", 0.8, 1.4),
        "teach_tempo": ("uniform", 0.65, 1.0),
        "wide_probability": ("fixed", 0.05),
        "glitch_probability": ("fixed", 0.05),
        # a circle begun anywhere near its start and drawn more or less round
        "circle_start": ("fixed", 0.5),
        "circle_aspect": ("fixed", 0.2),
    },
    "nervous": {
        "height": ("normal", 1.70, 0.09, 1.5, 2.0),
        "tempo": ("uniform", 1.1, 1.6),
        "tempo_spread": ("fixed", 0.18),
        "tempo_variation": ("uniform", 0.3, 0.5),
        "amplitude": ("uniform", 0.7, 1.0),
        "amplitude_spread": ("fixed", 0.15),
        "offset": ("offset", 0.04, (-0.06, 0.0, -0.12)),
        "lift": ("uniform", 0.5, 0.8),
        "offset_spread": ("fixed", 0.05),
        "jitter": ("uniform", 0.03, 0.05),
        "tremor": ("fixed", 0.008),
        "tremor_hz": ("fixed", 6.0),
        "fluid": ("bernoulli", 0.3),
        "hesitation": ("fixed", 0.8),
        "pause_probability": ("fixed", 0.35),
        "pause_length": ("fixed", 0.6),
        "extent_spread": ("fixed", 0.18),
        "plane_drift": ("fixed", 0.3),
        "hand_lag": ("fixed", 0.12),
        "pause_before_idle": ("fixed", 0.6),
        "rest_sloppiness": ("fixed", 0.06),
        "pose_sloppiness": ("fixed", 0.15),
        "attention_drop": ("fixed", 0.25),
        "attention_hold": ("uniform", 0.7, 1.4),
        "teach_tempo": ("uniform", 0.6, 1.0),
        "wide_probability": ("fixed", 0.05),
        "glitch_probability": ("fixed", 0.1),
        "circle_start": ("fixed", 0.7),
        "circle_aspect": ("fixed", 0.25),
    },
}


@dataclass
class Population:
    """Users drawn from a preset (and explicit overrides), reproducibly from a seed.

    ``Population("novice", seed=3).draw(10)`` gives the same ten users every time;
    ``overrides`` fixes traits for everyone (e.g. ``{"height": 1.2}`` for children).
    """

    preset: str = "novice"
    seed: int = 0
    overrides: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.preset not in PRESETS:
            raise KeyError(f"unknown preset {self.preset!r}; known: {', '.join(PRESETS)}")
        known = {f.name for f in fields(SimUser)}
        bad = set(self.overrides) - known
        if bad:
            raise KeyError(f"unknown user traits {sorted(bad)}; traits: {', '.join(sorted(known))}")

    def draw(self, n: int) -> list[SimUser]:
        if not (isinstance(n, int) and n >= 0):
            raise ValueError(f"n must be a non-negative integer, got {n!r}")
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, _preset_key(self.preset)]))
        return [self._one(rng) for _ in range(n)]

    def _one(self, rng: np.random.Generator) -> SimUser:
        values = {}
        for trait, spec in PRESETS[self.preset].items():
            kind = spec[0]
            if kind == "fixed":
                values[trait] = spec[1]
            elif kind == "uniform":
                values[trait] = float(rng.uniform(spec[1], spec[2]))
            elif kind == "normal":
                values[trait] = float(np.clip(rng.normal(spec[1], spec[2]), spec[3], spec[4]))
            elif kind == "bernoulli":
                values[trait] = bool(rng.random() < spec[1])
            elif kind == "offset":  # ("offset", σ[, (mean forward, lateral, up)]) m
                mean = spec[2] if len(spec) > 2 else (0.0, 0.0, 0.0)
                values[trait] = tuple(float(v) for v in rng.normal(mean, spec[1], 3))
        return replace(SimUser(**values), **self.overrides)


def _preset_key(name: str) -> int:
    return sum((i + 1) * ord(c) for i, c in enumerate(name))


def sequence(user: SimUser, steps: list[tuple], rng: np.random.Generator) -> Performance:
    """Static poses and gestures one after the other, as one performance.

    ``steps``: ``("pose", name, hold_s)`` — move to the pose (0.6 s at nominal tempo, eased
    in joint space) and hold it; ``("gesture", name, training)`` — one execution of the
    gesture (from and back to idle; a whole-body gesture too). The result's ``segment`` and
    ``glitch`` are those of the last gesture, in the sequence's time; its label is that
    gesture's name. Its ``base`` is None unless a gesture moves the person (``side_step``,
    ``spin``…): then each such gesture's ``base`` starts from where the earlier ones left
    the person, who stays there after it.
    """
    dt = 1.0 / POSE_HZ
    names = list(ANGLES)
    current = user.pose("idle", rng)
    chunks: list[np.ndarray] = [np.array([[current[n] for n in names]])]
    segment, glitch, label, wide = (0.0, 0.0), None, "poses", False
    moved: list[tuple[int, np.ndarray]] = []  # (first row, base) of gestures that move

    def move_to(target: dict[str, float], seconds: float) -> None:
        a = np.array([current[n] for n in names])
        b = np.array([target[n] for n in names])
        k = max(1, round(seconds / dt))
        u = (1.0 - np.cos(np.pi * np.arange(1, k + 1) / k)) / 2.0
        chunks.append(a[None] * (1 - u)[:, None] + b[None] * u[:, None])

    for step in steps:
        kind = step[0]
        if kind == "pose":
            _, name, hold = step
            target = user.pose(name, rng)
            move_to(target, 0.6 / user.tempo)
            current = target
            k = max(1, round(hold / dt))
            chunks.append(np.repeat(chunks[-1][-1:], k, axis=0))
        elif kind == "gesture":
            _, name, training = step
            perf = user.perform(name, rng, training=training)
            first = {n: float(perf.angles[n][0]) for n in names}
            move_to(first, 0.5 / user.tempo)
            row = sum(len(c) for c in chunks)
            offset = row * dt
            if perf.base is not None:
                moved.append((row, perf.base))
            chunks.append(np.stack([perf.angles[n] for n in names], axis=1))
            current = {n: float(perf.angles[n][-1]) for n in names}
            segment = (offset + perf.segment[0], offset + perf.segment[1])
            label, wide = name, perf.wide
            glitch = perf.glitch
            if glitch is not None:
                glitch = replace(glitch, start=glitch.start + offset)
        else:
            raise ValueError(f"unknown step {kind!r}: use 'pose' or 'gesture'")
    table = np.concatenate(chunks, axis=0)
    times = np.arange(len(table)) * dt
    base = None
    if moved:  # each gesture's base from where the earlier ones left the person, then held
        base = np.zeros((len(table), 3))
        for row, b in moved:
            x0, y0, yaw0 = base[row]
            c, s = math.cos(yaw0), math.sin(yaw0)
            here = np.column_stack([x0 + c * b[:, 0] - s * b[:, 1], y0 + s * b[:, 0] + c * b[:, 1],
                                    yaw0 + b[:, 2]])  # fmt: skip
            base[row : row + len(b)] = here
            base[row + len(b) :] = here[-1]
    return Performance(label, times, {n: table[:, i] for i, n in enumerate(names)}, segment,
                       glitch, wide, base)  # fmt: skip
