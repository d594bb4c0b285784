"""From skeleton frames to the recogniser's features.

The paper's features (§IV): both hands minus the torso, in the sensor frame, sampled at
10 Hz. Frames arrive at the tracker's rate (30 Hz) with their own time stamps, so the
features are **resampled by time stamp**: sample k is the linear interpolation of the
frames at ``start + k / rate_hz``. numpy only.

Named feature sets (:data:`FEATURE_SETS`, :func:`features`), each joints minus the torso:

* ``paper`` — both hands, sensor frame (6-D): the paper's, the default;
* ``body`` — both hands in the user's own body frame (6-D): x forward out of the chest, y
  to the user's left along the shoulders, z up the spine, origin the torso point. A
  gesture then looks the same from any viewing angle and while the robot turns;
* ``arms`` — hands and elbows, body frame (12-D);
* ``whole_body`` — hands, elbows, knees and feet, body frame (24-D), for gestures of the
  whole body;
* ``body_velocity`` — ``body`` and the hands' displacement over the last 0.3 s (central
  differences of the 10 Hz samples × 3; metres, like the positions) (12-D): the motion
  itself, which an offset of the whole gesture does not change;
* ``body_motion`` — both hands in the body frame and the displacement over the last 0.3 s
  of every joint but the torso (6 + 42 = 48-D): where the hands are, and whatever moves —
  an arm gesture and a kick differ in the legs' motion, while the legs' *positions*
  (stance) vary from take to take and are left out;
* ``jackknife`` — every joint but the torso, body frame (42-D): the space of all joints'
  coordinates in which the peer Jackknife takes its direction vectors
  (:mod:`gesturebot.recognition.jackknife`; its rule resamples the take along its path);
* ``paper_jackknife`` — ``paper`` and ``jackknife`` side by side, the same samples (6 + 42
  = 48-D): for the ``paper_jackknife`` rule, which matches the first six columns as the
  paper does and the rest as Jackknife does.

The body frame of each sample: y along right shoulder → left shoulder, made horizontal
against the spine (torso → neck) by Gram–Schmidt; z the spine made orthogonal to y; x = y ×
z (forward, out of the chest). Positions are resampled first and rotated after. The
shoulders, neck and torso that give the rotation are averaged over
:data:`BODY_FRAME_WINDOW_S` (0.5 s, centred): the depth noise on the two shoulder points
(σ ≈ 2 cm each at 3.6 m, 0.35 m apart) makes a frame-by-frame rotation wobble by several
degrees, which moves a hand 0.5 m from the torso by centimetres every sample. A body turns
far slower than that window, and an average of rotated points is the rotated average, so
the features stay exactly invariant to the viewpoint.

Depth noise: after the glitch check (below), a body-frame set averages every joint over the
frames within :data:`SMOOTH_WINDOW_S` (1/6 s, centred: 5 frames at 30 Hz) before
resampling, where the paper's set takes one interpolated frame per sample. The Kinect's
depth noise grows with the square of the distance (σ 2.1 cm at 3.6 m, 2.5 cm at 3.9 m) and
is independent from frame to frame, while a hand's path hardly bends in 0.17 s; and the
velocity features, a difference of samples, double the noise they are given.

Tracker glitches: a body-frame set first checks every joint it uses for the two marks of a
tracker that put it in the wrong place. A jump: the joint (relative to the torso) moves
further between two frames than a hand can (:data:`GLITCH_JUMP_M` + :data:`MAX_JOINT_SPEED`
× Δt, 0.17 m at 30 Hz) and jumps back within :data:`GLITCH_MAX_S`; the frames between are
misplaced whatever the direction of the jump. And the limb: every limb it uses is checked
against the take's own limb lengths (forearm for a hand, upper arm for an elbow, shin for a
foot, thigh for a knee). Where a limb's length strays from its median over the take by more than
:data:`GLITCH_TOLERANCE_M` (0.15 m; a person's limbs do not stretch, depth noise moves a
joint by a few cm), the joint is taken to be misplaced by the tracker and its position
relative to the torso is interpolated from the take's sound frames. A take with more than
half of its frames flagged for a joint is left as it is (the median is then not the
person's). This catches the jumps of openni_tracker that put a hand tens of centimetres
off for part of a second — the glitch a demonstration can suffer (docs/users.md). (The
tracker's *estimated* joints, confidence 0.5, are not dropped: an estimate holds the
joint's last offset from the torso, so its limb keeps its length.)
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .skeleton import BONES, JOINT_INDEX, SkeletonFrame

__all__ = [
    "BODY_FRAME_WINDOW_S",
    "DEFAULT_FEATURES",
    "FEATURE_RATE_HZ",
    "FEATURE_SETS",
    "GLITCH_TOLERANCE_M",
    "body_frames",
    "drop_glitches",
    "feature_set",
    "features",
    "hands_minus_torso",
]

FEATURE_RATE_HZ = 10.0

_L, _R, _T = JOINT_INDEX["left_hand"], JOINT_INDEX["right_hand"], JOINT_INDEX["torso"]
_NECK, _LS, _RS = JOINT_INDEX["neck"], JOINT_INDEX["left_shoulder"], JOINT_INDEX["right_shoulder"]

#: Feature sets by name: (the joints, minus the torso; in the body frame?).
FEATURE_SETS: dict[str, tuple[tuple[str, ...], bool]] = {
    "paper": (("left_hand", "right_hand"), False),
    "body": (("left_hand", "right_hand"), True),
    "arms": (("left_hand", "right_hand", "left_elbow", "right_elbow"), True),
    "whole_body": (("left_hand", "right_hand", "left_elbow", "right_elbow", "left_knee",
                    "right_knee", "left_foot", "right_foot"), True),
    "body_velocity": (("left_hand", "right_hand"), True),
    "jackknife": (("head", "neck", "left_shoulder", "left_elbow", "left_hand",
                   "right_shoulder", "right_elbow", "right_hand", "left_hip", "left_knee",
                   "left_foot", "right_hip", "right_knee", "right_foot"), True),
    "body_motion": (("head", "neck", "left_shoulder", "left_elbow", "left_hand",
                     "right_shoulder", "right_elbow", "right_hand", "left_hip", "left_knee",
                     "left_foot", "right_hip", "right_knee", "right_foot"), True),
    "paper_jackknife": (("head", "neck", "left_shoulder", "left_elbow", "left_hand",
                         "right_shoulder", "right_elbow", "right_hand", "left_hip",
                         "left_knee", "left_foot", "right_hip", "right_knee", "right_foot"),
                        True),
}  # fmt: skip
#: Feature sets that are other sets side by side, in this order (the same samples).
_COMBINED = {"paper_jackknife": ("paper", "jackknife")}


def feature_set(name: str) -> str:
    """``name`` if it is a feature set of :data:`FEATURE_SETS`; ValueError naming the known
    ones otherwise. The one check of a feature-set name (the controller, scenarios, sweeps
    and :func:`features` call it; the recogniser only keeps the name)."""
    if not isinstance(name, str) or name not in FEATURE_SETS:
        raise ValueError(f"unknown feature set {name!r}; known: {', '.join(FEATURE_SETS)}")
    return name


#: Feature sets that append the displacement over this many samples (central differences).
_VELOCITY = {"body_velocity": 3.0, "body_motion": 3.0}
#: Feature sets that keep the positions of only these of their joints (the velocity part
#: has every joint of the set).
_POSITIONS = {"body_motion": ("left_hand", "right_hand")}
#: The feature set of the paper's mode.
DEFAULT_FEATURES = "paper"
#: Span of the centred average of the joints that give the body frame, s.
BODY_FRAME_WINDOW_S = 0.5
#: Span of the centred average of every joint's frames before resampling, s (5 frames at
#: 30 Hz): the body-frame sets' answer to depth noise.
SMOOTH_WINDOW_S = 1.0 / 6.0
#: How far a limb's length may stray from its median over a take before its distal joint
#: counts as misplaced by the tracker, m.
GLITCH_TOLERANCE_M = 0.15
#: A joint (relative to the torso) that moves further than this between two frames, on top
#: of what :data:`MAX_JOINT_SPEED` allows in the time between them, has jumped, m.
GLITCH_JUMP_M = 0.1
#: The fastest a hand or elbow moves relative to the torso in a gesture, m/s (brisk swipes
#: stay under 1.5 m/s; the jump test allows this much on top of GLITCH_JUMP_M).
MAX_JOINT_SPEED = 2.0
#: A jump and the jump back that ends a glitch are at most this far apart, s.
GLITCH_MAX_S = 1.5
#: Joint further out → the joint at the torso's end of its limb (forearm, upper arm, shin,
#: thigh), from the skeleton's bones.
_LIMBS = {outer: inner for inner, outer in BONES if outer.endswith(("hand", "elbow", "knee",
                                                                   "foot"))}  # fmt: skip
_FRAME_JOINTS = [_LS, _RS, _NECK, _T]


def hands_minus_torso(
    frames: Sequence[SkeletonFrame],
    start: float | None = None,
    end: float | None = None,
    rate_hz: float = FEATURE_RATE_HZ,
) -> np.ndarray:
    """Features (N, 6) — left hand − torso, right hand − torso, m, sensor frame — at
    ``rate_hz`` from ``start`` to ``end`` (s; default: the frames' first and last stamps).

    The frames must be one user's, in time order; samples outside the frames' span are
    not extrapolated (the span is cut to the frames). Raises ValueError for fewer than
    two frames in the span, or stamps that do not increase.
    """
    stamps, t = _sample_times(frames, start, end, rate_hz)
    pos = np.stack([f.positions for f in frames])
    feats = np.concatenate([pos[:, _L] - pos[:, _T], pos[:, _R] - pos[:, _T]], axis=1)
    return np.stack([np.interp(t, stamps, feats[:, d]) for d in range(6)], axis=1)


def _sample_times(frames, start, end, rate_hz) -> tuple[np.ndarray, np.ndarray]:
    """The frames' stamps and the sample times, after the checks every feature set makes."""
    if len(frames) < 2:
        raise ValueError(f"need at least two frames to resample, got {len(frames)}")
    stamps = np.array([f.stamp for f in frames], dtype=np.float64)
    if np.any(np.diff(stamps) <= 0):
        i = int(np.flatnonzero(np.diff(stamps) <= 0)[0])
        raise ValueError(f"frame stamps must increase: frame {i + 1} at {stamps[i + 1]!r} "
                         f"follows {stamps[i]!r}")  # fmt: skip
    if len({f.user_id for f in frames}) > 1:
        raise ValueError("frames of more than one user")
    lo = stamps[0] if start is None else max(float(start), stamps[0])
    hi = stamps[-1] if end is None else min(float(end), stamps[-1])
    if hi <= lo:
        raise ValueError(f"no frames between {start!r} and {end!r}")
    t = lo + np.arange(int(np.floor((hi - lo) * rate_hz + 1e-9)) + 1) / rate_hz
    if len(t) < 2:
        raise ValueError(f"the span {lo:.3f}–{hi:.3f} s holds fewer than two samples")
    return stamps, t


def body_frames(positions: np.ndarray) -> np.ndarray:
    """Rotations (T, 3, 3) from the sensor frame to each skeleton's body frame.

    ``positions`` (T, 15, 3), m. Row 0 of each rotation is the body's x (forward), row 1
    its y (left), row 2 its z (up), in sensor coordinates: ``R @ v`` expresses a sensor
    vector v in the body frame. Degenerate skeletons (shoulders on the spine) fall back to
    the identity.
    """
    y = positions[:, _LS] - positions[:, _RS]
    z = positions[:, _NECK] - positions[:, _T]
    z_norm = np.linalg.norm(z, axis=1, keepdims=True)
    z = np.divide(z, z_norm, out=np.zeros_like(z), where=z_norm > 1e-9)
    y = y - np.sum(y * z, axis=1, keepdims=True) * z
    y_norm = np.linalg.norm(y, axis=1, keepdims=True)
    y = np.divide(y, y_norm, out=np.zeros_like(y), where=y_norm > 1e-9)
    x = np.cross(y, z)
    rot = np.stack([x, y, z], axis=1)
    bad = (z_norm[:, 0] <= 1e-9) | (y_norm[:, 0] <= 1e-9)
    rot[bad] = np.eye(3)
    return rot


def features(
    frames: Sequence[SkeletonFrame],
    name: str = DEFAULT_FEATURES,
    start: float | None = None,
    end: float | None = None,
    rate_hz: float = FEATURE_RATE_HZ,
) -> np.ndarray:
    """Features (N, 3·J) of feature set ``name`` (:data:`FEATURE_SETS`), m, at ``rate_hz``
    from ``start`` to ``end`` — as :func:`hands_minus_torso` for ``"paper"`` (bit for bit),
    with its checks; unknown names raise KeyError listing the known ones."""
    feature_set(name)
    if name == "paper":
        return hands_minus_torso(frames, start, end, rate_hz)
    if name in _COMBINED:
        return np.concatenate([features(frames, part, start, end, rate_hz)
                               for part in _COMBINED[name]], axis=1)  # fmt: skip
    joints, _ = FEATURE_SETS[name]
    stamps, t = _sample_times(frames, start, end, rate_hz)
    pos = drop_glitches(np.stack([f.positions for f in frames]), joints, stamps=stamps)
    flat = _smoothed(stamps, pos.reshape(len(frames), -1), SMOOTH_WINDOW_S / 2.0)
    sampled = np.stack([np.interp(t, stamps, flat[:, c]) for c in range(flat.shape[1])], axis=1)
    sampled = sampled.reshape(len(t), -1, 3)
    steady = sampled.copy()
    steady[:, _FRAME_JOINTS] = _centred_mean(
        sampled[:, _FRAME_JOINTS], max(1, round(BODY_FRAME_WINDOW_S * rate_hz))
    )
    rot = body_frames(steady)
    idx = [JOINT_INDEX[j] for j in joints]
    rel = sampled[:, idx] - sampled[:, _T : _T + 1]  # (N, J, 3), sensor frame
    out = np.einsum("nab,njb->nja", rot, rel).reshape(len(t), -1)
    if name in _VELOCITY:
        velocity = _VELOCITY[name] * np.gradient(out, axis=0)
        if name in _POSITIONS:
            keep = [3 * joints.index(j) + k for j in _POSITIONS[name] for k in range(3)]
            out = out[:, keep]
        out = np.concatenate([out, velocity], axis=1)
    return out


def drop_glitches(positions: np.ndarray, joints: Sequence[str],
                  tolerance: float = GLITCH_TOLERANCE_M,
                  stamps: np.ndarray | None = None) -> np.ndarray:  # fmt: skip
    """``positions`` (T, 15, 3), m, with each of ``joints`` interpolated (relative to the
    torso) over the frames the tracker misplaced it (see the module docstring): where its
    limb's length strays from the take's median by more than ``tolerance`` m, and between
    a jump of the joint and its jump back (:func:`_jumped`). ``stamps`` (T,) s, the
    frames' times (default: 30 Hz). Joints without a limb (the torso, the head) are kept.
    Returns a new array; the input is not changed."""
    out = np.array(positions, dtype=np.float64, copy=True)
    n = len(out)
    frame = np.arange(n)
    times = np.arange(n) / 30.0 if stamps is None else np.asarray(stamps, dtype=np.float64)
    for joint in joints:
        parent = _LIMBS.get(joint)
        if parent is None:
            continue
        j, p = JOINT_INDEX[joint], JOINT_INDEX[parent]
        length = np.linalg.norm(out[:, j] - out[:, p], axis=1)
        rel = out[:, j] - out[:, _T]
        bad = (np.abs(length - np.median(length)) > tolerance) | _jumped(rel, times)
        if not bad.any() or 2 * int(bad.sum()) > n:
            continue
        for d in range(3):
            rel[bad, d] = np.interp(frame[bad], frame[~bad], rel[~bad, d])
        out[:, j] = out[:, _T] + rel
    return out


def _smoothed(stamps: np.ndarray, x: np.ndarray, half: float) -> np.ndarray:
    """Each row of ``x`` (T, C) replaced by the mean of the rows whose ``stamps`` (T,) s
    lie within ± ``half`` s of its own (fewer at the ends of the take and across a gap in
    the frames)."""
    if half <= 0.0 or len(x) < 2:
        return x
    lo = np.searchsorted(stamps, stamps - half - 1e-9, side="left")
    hi = np.searchsorted(stamps, stamps + half + 1e-9, side="right")
    csum = np.concatenate([np.zeros((1, x.shape[1])), np.cumsum(x, axis=0)])
    return (csum[hi] - csum[lo]) / (hi - lo)[:, None]


def _jumped(rel: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Frames (T,) bool where a joint's position ``rel`` (T, 3), m, is off after a jump:
    a step between two frames longer than ``GLITCH_JUMP_M + MAX_JOINT_SPEED · Δt``, and
    a later step of the same kind, within ``GLITCH_MAX_S``, that undoes it (the two steps
    sum to less than the same limit). The frames from the first jump to the jump back are
    flagged. A jump without its return in the take is left alone: it may be a fast
    movement."""
    bad = np.zeros(len(rel), dtype=bool)
    if len(rel) < 3:
        return bad
    step = np.diff(rel, axis=0)
    limit = GLITCH_JUMP_M + MAX_JOINT_SPEED * np.maximum(np.diff(times), 0.0)
    jumps = np.flatnonzero(np.linalg.norm(step, axis=1) > limit)
    k = 0
    while k < len(jumps):
        a = jumps[k]
        for m in range(k + 1, len(jumps)):
            b = jumps[m]
            if times[b] - times[a] > GLITCH_MAX_S:
                break
            if np.linalg.norm(step[a] + step[b]) < max(limit[a], limit[b]):
                bad[a + 1 : b + 1] = True
                k = m
                break
        k += 1
    return bad


def _centred_mean(x: np.ndarray, width: int) -> np.ndarray:
    """Centred moving average of ``x`` (N, ...) along axis 0 over ``width`` samples, the
    ends padded with the first and last sample."""
    if width <= 1 or len(x) < 2:
        return x
    left = width // 2
    padded = np.concatenate([np.repeat(x[:1], left, axis=0), x,
                             np.repeat(x[-1:], width - 1 - left, axis=0)])  # fmt: skip
    csum = np.cumsum(padded, axis=0)
    csum = np.concatenate([np.zeros_like(csum[:1]), csum])
    return (csum[width:] - csum[:-width]) / width
