"""Real human motion capture on the humanoid: the DeepMimic clips shipped in pybullet_data.

``pybullet_data/data/motions/humanoid3d_*.txt`` (walk, run, dance_a, dance_b, punch,
kick, spin, jump, …) are motion-capture clips for the DeepMimic humanoid: per frame, its
duration, the root's position and orientation and each joint's local rotation
(quaternions w, x, y, z; the elbows and knees as angles), in a y-up world. They are read
from the installed package at run time, never copied.

Retargeting, by positions rather than angles (the two skeletons' joint conventions
differ): each frame is posed on the DeepMimic humanoid (``humanoid/humanoid.urdf``, at
its clips' scale) in a private PyBullet client, its joint positions are turned to z-up,
and then

* the root becomes our humanoid's placement on the ground (x, y, and the yaw of the
  shoulder line: our trunk cannot twist, and the shoulders carry the hands the tracker
  watches); the root's height and the trunk's lean are not reproduced (our trunk stays
  upright);
* each arm's shoulder→wrist vector, in that heading frame and scaled to our arm's reach,
  becomes a hand target for the analytic arm IK;
* each thigh's direction, in the hips' own heading frame, gives hip flexion and
  abduction, and the thigh–shank angle the knee's flexion.

All angles are clipped to our joint limits.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

from .humanoid import ANGLE_LIMITS, ANGLES, BodyProportions
from .kinematics import arm_ik, arm_lengths, shoulder_offset
from .users import POSE_HZ, Performance

__all__ = ["CLIPS", "clip_path", "clips", "load_clip", "performance_from_frames"]

_JOINTS = {  # DeepMimic humanoid.urdf joint indices
    "chest": 1, "neck": 2, "right_shoulder": 3, "right_elbow": 4, "right_wrist": 5,
    "left_shoulder": 6, "left_elbow": 7, "left_wrist": 8, "right_hip": 9, "right_knee": 10,
    "right_ankle": 11, "left_hip": 12, "left_knee": 13, "left_ankle": 14,
}  # fmt: skip
# the clip's values after the root, in order: (joint, number of values)
_LAYOUT = [("chest", 4), ("neck", 4), ("right_hip", 4), ("right_knee", 1), ("right_ankle", 4),
           ("right_shoulder", 4), ("right_elbow", 1), ("left_hip", 4), ("left_knee", 1),
           ("left_ankle", 4), ("left_shoulder", 4), ("left_elbow", 1)]  # fmt: skip


def _motions_dir() -> Path:
    import pybullet_data

    return Path(pybullet_data.getDataPath()) / "data" / "motions"


def clips() -> list[str]:
    """Names of the DeepMimic humanoid clips installed with pybullet_data."""
    return sorted(
        p.stem.removeprefix("humanoid3d_") for p in _motions_dir().glob("humanoid3d_*.txt")
    )


CLIPS = ("walk", "run", "dance_a", "dance_b", "punch", "kick", "spin", "spinkick", "jump")


def clip_path(name: str) -> Path:
    """The file of clip ``name`` (e.g. "punch"); unknown names raise KeyError."""
    path = _motions_dir() / f"humanoid3d_{name}.txt"
    if not path.is_file():
        raise KeyError(f"unknown DeepMimic clip {name!r}; installed: {', '.join(clips())}")
    return path


def _yup_to_zup(p: np.ndarray) -> np.ndarray:
    return np.stack([p[..., 0], -p[..., 2], p[..., 1]], axis=-1)


def _read_frames(path: Path) -> tuple[np.ndarray, np.ndarray]:
    try:
        data = json.loads(path.read_text())
        frames = np.asarray(data["Frames"], dtype=np.float64)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{path}: not a DeepMimic motion file ({exc})") from exc
    if frames.ndim != 2 or frames.shape[1] != 44 or len(frames) < 2:
        raise ValueError(f"{path}: expected frames of 44 values, got shape {frames.shape}")
    if not np.all(np.isfinite(frames)):
        bad = int(np.flatnonzero(~np.all(np.isfinite(frames), axis=1))[0])
        raise ValueError(f"{path}: frame {bad} has NaN or infinite values")
    times = np.concatenate([[0.0], np.cumsum(frames[:-1, 0])])
    return times, frames


def _character_positions(frames: np.ndarray) -> dict[str, np.ndarray]:
    """Joint positions (F, 3), z-up, of the DeepMimic humanoid posed by each frame."""
    import pybullet as p
    import pybullet_data

    cid = p.connect(p.DIRECT)
    try:
        fd = os.dup(1)  # the URDF's missing <axis> tags print warnings to stdout
        try:
            with open(os.devnull, "w") as null:
                os.dup2(null.fileno(), 1)
                urdf = os.path.join(pybullet_data.getDataPath(), "humanoid", "humanoid.urdf")
                body = p.loadURDF(urdf, globalScaling=0.25, useFixedBase=True,
                                  physicsClientId=cid)  # fmt: skip
        finally:
            os.dup2(fd, 1)
            os.close(fd)
        wanted = {n: [] for n in ("root", *_JOINTS)}
        for fr in frames:
            root = fr[1:4]
            w, x, y, z = fr[4:8]
            p.resetBasePositionAndOrientation(
                body, root.tolist(), [x, y, z, w], physicsClientId=cid
            )
            k = 8
            idx, vals = [], []
            for joint, n in _LAYOUT:
                v = fr[k : k + n]
                k += n
                idx.append(_JOINTS[joint])
                vals.append([v[1], v[2], v[3], v[0]] if n == 4 else [v[0]])
            p.resetJointStatesMultiDof(body, idx, vals, physicsClientId=cid)
            states = p.getLinkStates(body, list(_JOINTS.values()), computeForwardKinematics=True,
                                     physicsClientId=cid)  # fmt: skip
            wanted["root"].append(root)
            for joint, st in zip(_JOINTS, states, strict=True):
                wanted[joint].append(st[4])
        return {n: _yup_to_zup(np.asarray(v)) for n, v in wanted.items()}
    finally:
        p.disconnect(physicsClientId=cid)


def _leg(side: str, thigh: np.ndarray, shank: np.ndarray) -> dict[str, np.ndarray]:
    """Hip flexion and abduction from the thigh's direction and knee flexion from the
    thigh–shank angle; ``thigh`` and ``shank`` (T, 3) in the body frame."""
    u = thigh / np.linalg.norm(thigh, axis=1, keepdims=True)
    sgn = 1.0 if side == "left" else -1.0
    cosk = np.sum(thigh * shank, axis=1) / (np.linalg.norm(thigh, axis=1)
                                            * np.linalg.norm(shank, axis=1))  # fmt: skip
    return {f"{side}_hip_abduction": sgn * np.arcsin(np.clip(u[:, 1], -1, 1)),
            f"{side}_hip_flexion": np.arctan2(u[:, 0], -u[:, 2]),
            f"{side}_knee_flexion": np.arccos(np.clip(cosk, -1.0, 1.0))}  # fmt: skip


def load_clip(name: str, body: BodyProportions | None = None, loops: int = 1) -> Performance:
    """Clip ``name`` retargeted to a person of proportions ``body`` (default 1.75 m), as a
    :class:`~gesturebot.sim.users.Performance` at 30 Hz whose ``base`` moves the person
    on the ground (relative to where they stand when it starts). ``loops`` repeats it."""
    if not (isinstance(loops, int) and loops >= 1):
        raise ValueError(f"loops must be a positive integer, got {loops!r}")
    body = body or BodyProportions.from_height(1.75)
    times, frames = _read_frames(clip_path(name))
    pos = _character_positions(frames)

    def heading(left: np.ndarray) -> np.ndarray:  # yaw of a left-pointing line
        return np.unwrap(np.arctan2(left[:, 1], left[:, 0]) - math.pi / 2)

    # our trunk cannot twist: the shoulders give the person's heading (they carry the
    # hands the tracker watches); the legs are read in the hips' own heading
    yaw = heading(pos["left_shoulder"] - pos["right_shoulder"])
    hip_yaw = heading(pos["left_hip"] - pos["right_hip"])

    def rotate(v: np.ndarray, angle: np.ndarray) -> np.ndarray:  # about z, per frame
        c, s = np.cos(angle), np.sin(angle)
        return np.stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1], v[:, 2]], axis=1)

    def to_body(v: np.ndarray) -> np.ndarray:  # world vectors into the heading frame
        return rotate(v, -yaw)

    angles: dict[str, np.ndarray] = {n: np.zeros(len(frames)) for n in ANGLES}
    for side in ("left", "right"):
        sh, el, wr = pos[f"{side}_shoulder"], pos[f"{side}_elbow"], pos[f"{side}_wrist"]
        reach_dm = np.linalg.norm(el - sh, axis=1) + np.linalg.norm(wr - el, axis=1)
        reach = sum(arm_lengths(body))
        target = shoulder_offset(body, side) + to_body(wr - sh) * (reach / reach_dm)[:, None]
        angles.update(arm_ik(body, side, target))
        angles.update(
            _leg(
                side,
                rotate(pos[f"{side}_knee"] - pos[f"{side}_hip"], -hip_yaw),
                rotate(pos[f"{side}_ankle"] - pos[f"{side}_knee"], -hip_yaw),
            )
        )
    for n, (lo, hi) in ANGLE_LIMITS.items():
        angles[n] = np.clip(angles[n], lo, hi)
    # the root's path on the ground, in the clip's starting heading frame
    moved = pos["root"] - pos["root"][0]
    ground = rotate(moved, np.full(len(moved), -yaw[0]))[:, :2]
    base = np.column_stack([ground, yaw - yaw[0]])
    # loop, then resample at the pose rate
    period = times[-1] + frames[-1, 0]
    all_t = np.concatenate([times + k * period for k in range(loops)])
    step = base[-1] - base[0]
    all_base = np.concatenate([base + k * step for k in range(loops)])
    out_t = np.arange(0.0, all_t[-1] + 1e-9, 1.0 / POSE_HZ)
    out = {n: np.interp(out_t, all_t, np.tile(v, loops)) for n, v in angles.items()}
    b = np.stack([np.interp(out_t, all_t, all_base[:, i]) for i in range(3)], axis=1)
    return Performance(f"mocap:{name}", out_t, out, (0.0, float(out_t[-1])), base=b)


def performance_from_frames(frames, body: BodyProportions | None = None,
                            label: str = "replay") -> Performance:  # fmt: skip
    """A recorded skeleton stream (one user's :class:`~gesturebot.sensing.SkeletonFrame`
    list, any frame) replayed through the humanoid: per frame, the person's own body frame
    is found from the recorded shoulders (left), neck and torso (up); each hand's offset
    from its shoulder, scaled to ``body``'s reach, drives the arm IK, and the thighs give
    the hips and knees, as for motion capture. The person stays where they stand (the
    recording's position relative to its camera is not reproduced). 30 Hz from the first
    frame's stamp."""
    from ..sensing.skeleton import JOINT_INDEX as J

    frames = list(frames)
    if len(frames) < 2:
        raise ValueError("need at least two frames to replay")
    body = body or BodyProportions.from_height(1.75)
    stamps = np.array([f.stamp for f in frames])
    pos = np.stack([f.positions for f in frames])
    left = pos[:, J["left_shoulder"]] - pos[:, J["right_shoulder"]]
    up = pos[:, J["neck"]] - pos[:, J["torso"]]
    fwd = np.cross(left, up)
    fwd /= np.linalg.norm(fwd, axis=1, keepdims=True)
    up = np.cross(fwd, left)
    up /= np.linalg.norm(up, axis=1, keepdims=True)
    left = np.cross(up, fwd)
    R = np.stack([fwd, left, up], axis=1)  # rows: the body axes in the recording's frame

    def to_body(v):
        return np.einsum("tij,tj->ti", R, v)

    angles: dict[str, np.ndarray] = {n: np.zeros(len(frames)) for n in ANGLES}
    reach = sum(arm_lengths(body))
    for side in ("left", "right"):
        sh, el, ha = (pos[:, J[f"{side}_{j}"]] for j in ("shoulder", "elbow", "hand"))
        rec_reach = np.median(np.linalg.norm(el - sh, axis=1) + np.linalg.norm(ha - el, axis=1))
        target = shoulder_offset(body, side) + to_body(ha - sh) * (reach / rec_reach)
        angles.update(arm_ik(body, side, target))
        angles.update(
            _leg(
                side,
                to_body(pos[:, J[f"{side}_knee"]] - pos[:, J[f"{side}_hip"]]),
                to_body(pos[:, J[f"{side}_foot"]] - pos[:, J[f"{side}_knee"]]),
            )
        )
    for n, (lo, hi) in ANGLE_LIMITS.items():
        angles[n] = np.clip(angles[n], lo, hi)
    t = stamps - stamps[0]
    out_t = np.arange(0.0, t[-1] + 1e-9, 1.0 / POSE_HZ)
    out = {n: np.interp(out_t, t, v) for n, v in angles.items()}
    return Performance(label, out_t, out, (0.0, float(out_t[-1])))
