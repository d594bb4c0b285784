"""The humanoid's arms in numpy: forward and inverse kinematics, vectorised over time.

The chain is the humanoid's (:mod:`gesturebot.sim.humanoid`): from the shoulder joint,
flexion about −y, abduction about s·x, rotation about −s·z (s = +1 left, −1 right), the
upper arm down to the elbow, elbow flexion about −y, the forearm down to the OpenNI hand
point (40 % of the hand past the wrist). Positions are in the body frame (x forward, y to
the person's left, z up), metres. A test checks this forward kinematics against
PyBullet's placement of the humanoid's segments.

Inverse kinematics is analytic: the elbow angle follows from the shoulder–hand distance
(law of cosines); the arm's swivel about the shoulder–hand line is the one free degree
of freedom, chosen per frame from a grid of shoulder rotations as the solution inside the
joint limits nearest the previous frame's (so a path gives a smooth joint trajectory).
Targets out of reach are pulled in along their direction to the reach; where no posture
inside the limits reaches a target, the hand slides as near it as the limits allow, from
the previous posture (never a jump to a far-away clipped posture).
"""

from __future__ import annotations

import math

import numpy as np

from .humanoid import ANGLE_LIMITS, BodyProportions

__all__ = ["arm_fk", "arm_ik", "arm_lengths", "shoulder_offset", "torso_offset"]

_SWIVELS = np.radians(np.arange(-80.0, 81.0, 4.0))


def arm_lengths(body: BodyProportions) -> tuple[float, float]:
    """(shoulder to elbow, elbow to the OpenNI hand point), m."""
    return body.upper_arm, body.forearm + 0.4 * body.hand


def shoulder_offset(body: BodyProportions, side: str) -> np.ndarray:
    """The shoulder joint in the body frame (origin midway between the hip joints), m."""
    s = 1.0 if side == "left" else -1.0
    return np.array([0.0, s * 0.5 * body.shoulder_width, body.shoulder_height - body.hip_height])


def torso_offset(body: BodyProportions) -> np.ndarray:
    """OpenNI's torso point in the body frame, m."""
    return np.array([0.0, 0.0, 0.55 * (body.shoulder_height - body.hip_height)])


def _rot(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """(T, 3, 3) rotations by ``angle`` (T,) about the unit ``axis`` (3,)."""
    x, y, z = axis
    c, s = np.cos(angle), np.sin(angle)
    C = 1.0 - c
    return np.stack([
        np.stack([c + x * x * C, x * y * C - z * s, x * z * C + y * s], -1),
        np.stack([y * x * C + z * s, c + y * y * C, y * z * C - x * s], -1),
        np.stack([z * x * C - y * s, z * y * C + x * s, c + z * z * C], -1),
    ], -2)  # fmt: skip


def arm_fk(body: BodyProportions, side: str, flexion, abduction, rotation, elbow):
    """Elbow and hand positions (T, 3) each, body frame, for angle arrays (T,)."""
    s = 1.0 if side == "left" else -1.0
    f, a, r, e = (np.atleast_1d(np.asarray(v, dtype=np.float64)) for v in
                  (flexion, abduction, rotation, elbow))  # fmt: skip
    L1, L2 = arm_lengths(body)
    R = (_rot(np.array([0.0, -1.0, 0.0]), f) @ _rot(np.array([s, 0.0, 0.0]), a)
         @ _rot(np.array([0.0, 0.0, -s]), r))  # fmt: skip
    upper = np.array([0.0, 0.0, -L1])
    fore = np.stack([L2 * np.sin(e), np.zeros_like(e), -L2 * np.cos(e)], -1)
    shoulder = shoulder_offset(body, side)
    elbow_pos = shoulder + R @ upper
    hand = shoulder + np.einsum("tij,tj->ti", R, upper + fore)
    return elbow_pos, hand


def arm_ik(body: BodyProportions, side: str, targets: np.ndarray,
           previous: dict[str, float] | None = None) -> dict[str, np.ndarray]:  # fmt: skip
    """Joint angles (T,) per name that put the ``side`` hand at ``targets`` (T, 3), body
    frame, m. ``previous`` (the arm's four angles before the first frame) steers the
    choice among equivalent arm postures; default: the arm hanging."""
    s = 1.0 if side == "left" else -1.0
    names = [f"{side}_shoulder_flexion", f"{side}_shoulder_abduction",
             f"{side}_shoulder_rotation", f"{side}_elbow_flexion"]  # fmt: skip
    lo = np.array([ANGLE_LIMITS[n][0] for n in names])
    hi = np.array([ANGLE_LIMITS[n][1] for n in names])
    L1, L2 = arm_lengths(body)
    t = np.asarray(targets, dtype=np.float64) - shoulder_offset(body, side)
    if t.ndim != 2 or t.shape[1] != 3 or not np.all(np.isfinite(t)):
        raise ValueError(f"targets must be finite (T, 3), got shape {t.shape}")
    d = np.linalg.norm(t, axis=1)
    d_min = math.sqrt(L1 * L1 + L2 * L2 + 2 * L1 * L2 * math.cos(hi[3]))
    d_max = L1 + L2
    d_ok = np.clip(d, d_min, d_max)
    t = t * (d_ok / np.maximum(d, 1e-9))[:, None]
    cos_e = np.clip((d_ok**2 - L1 * L1 - L2 * L2) / (2 * L1 * L2), -1.0, 1.0)
    e = np.arccos(cos_e)
    out = np.empty((len(t), 4))
    prev = np.array([previous.get(n, 0.0) for n in names]) if previous else np.zeros(4)
    th = -s * _SWIVELS  # rotation about −s·z by r is about z by −s·r
    for k in range(len(t)):
        vx = L2 * math.sin(e[k]) * np.cos(th)
        vy = L2 * math.sin(e[k]) * np.sin(th)
        vz = np.full_like(th, -L1 - L2 * math.cos(e[k]))
        rr = np.hypot(vy, vz)
        c = np.clip(t[k, 1] / np.maximum(rr, 1e-12), -1.0, 1.0)
        phi = np.arctan2(vz, vy)
        cands = []
        for branch in (1.0, -1.0):
            ap = branch * np.arccos(c) - phi  # abduction about x (= s · abduction)
            ap = (ap + np.pi) % (2 * np.pi) - np.pi
            wy = vy * np.cos(ap) - vz * np.sin(ap)
            wz = vy * np.sin(ap) + vz * np.cos(ap)
            f = np.arctan2(t[k, 2], t[k, 0]) - np.arctan2(wz, vx)
            f = (f + np.pi) % (2 * np.pi) - np.pi
            f = np.where(f < lo[0] - 1e-9, f + 2 * np.pi, f)  # up to 180° flexion
            a = s * ap
            a = np.where(a < lo[1] - 1e-9, a + 2 * np.pi, a)
            miss = np.abs(wy - t[k, 1])  # where |t_y| > rr the branch cannot reach
            cands.append(np.stack([f, a, _SWIVELS, np.full_like(f, e[k]), miss], -1))
        cand = np.concatenate(cands)
        inside = np.all((cand[:, :4] >= lo - 1e-9) & (cand[:, :4] <= hi + 1e-9), axis=1)
        inside &= cand[:, 4] < 1e-6
        # nearest the previous posture, with a mild preference for little rotation
        if inside.any():
            cost = np.sum((cand[:, :4] - prev) ** 2, axis=1) + 0.05 * cand[:, 2] ** 2
            best = cand[int(np.argmin(np.where(inside, cost, np.inf))), :4]
        else:
            # No posture inside the limits reaches the target. Ranking the clipped
            # candidates can pick an arm folded over the shoulder (the hand jumps by a
            # metre between two frames, which no person does), so instead the hand slides
            # as near the target as the limits allow, starting from the previous posture:
            # a few damped least-squares steps, clipped to the limits.
            best = _reach_within_limits(body, side, t[k], prev, lo, hi)
        best = np.clip(best, lo, hi)
        out[k] = best
        prev = best
    return {n: out[:, i].copy() for i, n in enumerate(names)}


def _reach_within_limits(body: BodyProportions, side: str, target: np.ndarray,
                         start: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                         steps: int = 12) -> np.ndarray:  # fmt: skip
    """The posture (4,) within [lo, hi] near ``start`` whose hand is nearest ``target``
    (3,), shoulder frame, m: damped least squares on a numeric Jacobian, clipped."""
    q = np.clip(np.asarray(start, dtype=np.float64), lo, hi)
    shoulder = shoulder_offset(body, side)
    h = 1e-4
    for _ in range(steps):
        probe = np.vstack([q, q + h * np.eye(4)])
        _, hand = arm_fk(body, side, *probe.T)
        err = target - (hand[0] - shoulder)
        if float(err @ err) < 1e-8:
            break
        jac = (hand[1:] - hand[0]).T / h  # (3, 4)
        step = jac.T @ np.linalg.solve(jac @ jac.T + 1e-3 * np.eye(3), err)
        q = np.clip(q + step, lo, hi)
    return q
