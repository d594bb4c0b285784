"""How a body tracker's joints move from frame to frame: the statistics that compare the
simulated tracker with real sensors (docs/real.md), computed by the same code on any takes.

For every take and joint (positions (T, 3) at the tracker's rate, m), the *residual* at
frame t is the joint's position minus its centred moving average over :data:`WINDOW`
frames (t − 2 … t + 2), for the frames that have a whole window; its size is the RMS over
the three axes (√(mean of the squared components)). A frame is *still* for a joint when
the joint's speed (|Δp| / Δt between consecutive frames), averaged over the same centred
window, is below :data:`STILL_SPEED`. Per group of joints (:data:`GROUPS`: the two elbows
together, and so on), pooled over every take:

* ``still_rms_mm``: the residual's RMS in the frames where the joint is still, mm;
* ``all_rms_mm``: over all frames of the takes, mm, and ``all_p90_mm`` its 90th percentile
  (per frame: the RMS over the three axes);
* ``lag1``: the residual's lag-1 autocorrelation over all frames (Σ r_t · r_{t+1} over
  Σ r_t · r_t, per axis, pooled: the residual is centred by construction).

And over the takes: :func:`duration_ratios`, one person's longest take of a gesture over
their shortest (median and largest over person × gesture), and the torso's distance from
the sensor (median, 10th and 90th percentiles, m).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..sensing.skeleton import JOINT_INDEX, SkeletonFrame

__all__ = [
    "GROUPS",
    "STILL_SPEED",
    "WINDOW",
    "duration_ratios",
    "joint_statistics",
    "take_statistics",
]

#: Frames of the centred moving average the residual is taken from.
WINDOW = 5
#: m/s: a joint slower than this (averaged over the window) is still.
STILL_SPEED = 0.1
#: The groups of joints reported (OpenNI names), pooled within a group.
GROUPS: dict[str, tuple[str, ...]] = {
    "torso": ("torso",),
    "neck and head": ("neck", "head"),
    "elbows": ("left_elbow", "right_elbow"),
    "hands": ("left_hand", "right_hand"),
    "feet": ("left_foot", "right_foot"),
}


def _windowed(x: np.ndarray, w: int) -> np.ndarray:
    """The centred moving average of ``x`` (T, …) over ``w`` frames, for frames
    w//2 … T − 1 − w//2: (T − w + 1, …)."""
    c = np.cumsum(np.concatenate([np.zeros((1, *x.shape[1:])), x]), axis=0)
    return (c[w:] - c[:-w]) / w


def _take_residuals(frames: Sequence[SkeletonFrame], joint: int):
    """(residuals (T', 3), still mask (T',)) of one joint in one take; None if too short."""
    if len(frames) < WINDOW + 1:
        return None
    p = np.stack([f.positions[joint] for f in frames]).astype(np.float64)
    t = np.array([f.stamp for f in frames], dtype=np.float64)
    h = WINDOW // 2
    resid = p[h : len(p) - h] - _windowed(p, WINDOW)
    dt = np.maximum(np.diff(t), 1e-6)
    speed = np.linalg.norm(np.diff(p, axis=0), axis=1) / dt  # (T-1,): frame k to k+1
    # the speed at frame k: the mean of the steps on either side of it
    at = np.concatenate([[speed[0]], (speed[:-1] + speed[1:]) / 2, [speed[-1]]])
    still = _windowed(at, WINDOW) < STILL_SPEED
    return resid, still


def joint_statistics(
    takes: Sequence[Sequence[SkeletonFrame]], groups: Mapping[str, Sequence[str]] = GROUPS
) -> dict[str, dict[str, Any]]:
    """Per group of joints, the residual statistics of the module docstring over
    ``takes`` (each a sequence of one person's frames, oldest first)."""
    out: dict[str, dict[str, Any]] = {}
    for name, joints in groups.items():
        still_sq, all_sq, per_frame = [], [], []
        num = den = 0.0
        for frames in takes:
            for j in joints:
                got = _take_residuals(frames, JOINT_INDEX[j])
                if got is None:
                    continue
                r, still = got
                sq = np.mean(r * r, axis=1)  # per frame: the mean over the three axes
                all_sq.append(sq)
                still_sq.append(sq[still])
                per_frame.append(np.sqrt(sq))
                num += float(np.sum(r[1:] * r[:-1]))
                den += float(np.sum(r * r))
        a = np.concatenate(all_sq) if all_sq else np.empty(0)
        s = np.concatenate(still_sq) if still_sq else np.empty(0)
        f = np.concatenate(per_frame) if per_frame else np.empty(0)
        out[name] = {
            "still_rms_mm": 1000 * float(np.sqrt(np.mean(s))) if len(s) else None,
            "all_rms_mm": 1000 * float(np.sqrt(np.mean(a))) if len(a) else None,
            "all_p90_mm": 1000 * float(np.percentile(f, 90)) if len(f) else None,
            "lag1": num / den if den > 0 else None,
            "still_frames": len(s),
            "frames": len(a),
        }
    return out


def duration_ratios(takes: Sequence[Any]) -> dict[str, Any] | None:
    """One person's longest take of a gesture over their shortest (takes with ``person``,
    ``label``, ``negative`` and ``frames``; negatives left out): ``median``, ``max`` and
    ``groups`` (person × gesture with two takes or more); None without such a group."""
    by: dict[tuple[str, str], list[float]] = {}
    for t in takes:
        if t.negative or len(t.frames) < 2:
            continue
        by.setdefault((t.person, t.label), []).append(t.frames[-1].stamp - t.frames[0].stamp)
    ratios = [max(d) / min(d) for d in by.values() if len(d) > 1 and min(d) > 0]
    if not ratios:
        return None
    return {"median": float(np.median(ratios)), "max": float(np.max(ratios)), "groups": len(ratios)}


def take_statistics(takes: Sequence[Any]) -> dict[str, Any]:
    """Everything the module docstring lists, for labelled takes (``frames``, ``person``,
    ``label``, ``negative``): ``joints`` (:func:`joint_statistics`), ``durations``
    (:func:`duration_ratios`) and ``torso_distance_m`` (median, p10, p90 of the torso's
    distance from the sensor over every frame)."""
    frames = [t.frames for t in takes if len(t.frames)]
    torso = (
        np.concatenate(
            [[np.linalg.norm(f.positions[JOINT_INDEX["torso"]]) for f in fs] for fs in frames]
        )
        if frames
        else np.empty(0)
    )
    dist = None
    if len(torso):
        p10, p50, p90 = np.percentile(torso, [10, 50, 90])
        dist = {"median": float(p50), "p10": float(p10), "p90": float(p90)}
    return {
        "joints": joint_statistics(frames),
        "durations": duration_ratios(takes),
        "torso_distance_m": dist,
        "takes": len(frames),
    }
