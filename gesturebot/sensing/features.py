"""From skeleton frames to the recogniser's features.

The paper's features (§IV): both hands minus the torso, in the sensor frame, sampled at
10 Hz. Frames arrive at the tracker's rate (30 Hz) with their own time stamps, so the
features are **resampled by time stamp**: sample k is the linear interpolation of the
frames at ``start + k / rate_hz``. numpy only.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .skeleton import JOINT_INDEX, SkeletonFrame

__all__ = ["FEATURE_RATE_HZ", "hands_minus_torso"]

FEATURE_RATE_HZ = 10.0

_L, _R, _T = JOINT_INDEX["left_hand"], JOINT_INDEX["right_hand"], JOINT_INDEX["torso"]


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
    pos = np.stack([f.positions for f in frames])
    feats = np.concatenate([pos[:, _L] - pos[:, _T], pos[:, _R] - pos[:, _T]], axis=1)
    t = lo + np.arange(int(np.floor((hi - lo) * rate_hz + 1e-9)) + 1) / rate_hz
    if len(t) < 2:
        raise ValueError(f"the span {lo:.3f}–{hi:.3f} s holds fewer than two samples")
    return np.stack([np.interp(t, stamps, feats[:, d]) for d in range(6)], axis=1)
