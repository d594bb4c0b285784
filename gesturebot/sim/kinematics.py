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
    # Every frame's candidate postures at once, (T, 2 × swivels, 5): per swivel angle and
    # abduction branch, (flexion, abduction, rotation, elbow, miss). Only the choice among
    # them depends on the frame before, so only that runs frame by frame below. The
    # arithmetic is the frame-by-frame code's, elementwise, so the angles are bit for bit
    # those of computing each frame alone (tests/test_sim_users.py).
    n = len(t)
    th = -s * _SWIVELS  # rotation about −s·z by r is about z by −s·r
    cos_th, sin_th = np.cos(th), np.sin(th)
    e_list = e.tolist()
    reach = np.array([L2 * math.sin(x) for x in e_list])[:, None]  # (T, 1)
    vx = reach * cos_th
    vy = reach * sin_th
    vz = np.repeat(np.array([-L1 - L2 * math.cos(x) for x in e_list])[:, None], len(th), axis=1)
    rr = np.hypot(vy, vz)
    ty = np.ascontiguousarray(t[:, 1])[:, None]
    c = np.clip(ty / np.maximum(rr, 1e-12), -1.0, 1.0)
    phi = np.arctan2(vz, vy)
    heading = np.arctan2(np.ascontiguousarray(t[:, 2]), np.ascontiguousarray(t[:, 0]))[:, None]
    acos_c = np.arccos(c)
    elbow = np.repeat(e[:, None], len(th), axis=1)
    swivels = np.broadcast_to(_SWIVELS, (n, len(th)))
    cands = []
    for branch in (1.0, -1.0):
        ap = branch * acos_c - phi  # abduction about x (= s · abduction)
        ap = (ap + np.pi) % (2 * np.pi) - np.pi
        wy = vy * np.cos(ap) - vz * np.sin(ap)
        wz = vy * np.sin(ap) + vz * np.cos(ap)
        f = heading - np.arctan2(wz, vx)
        f = (f + np.pi) % (2 * np.pi) - np.pi
        f = np.where(f < lo[0] - 1e-9, f + 2 * np.pi, f)  # up to 180° flexion
        a = s * ap
        a = np.where(a < lo[1] - 1e-9, a + 2 * np.pi, a)
        miss = np.abs(wy - ty)  # where |t_y| > rr the branch cannot reach
        cands.append(np.stack([f, a, swivels, elbow, miss], -1))
    cand_all = np.concatenate(cands, axis=1)  # (T, 2S, 5)
    inside_all = np.all((cand_all[:, :, :4] >= lo - 1e-9) & (cand_all[:, :, :4] <= hi + 1e-9),
                        axis=2)  # fmt: skip
    inside_all &= cand_all[:, :, 4] < 1e-6
    reachable = inside_all.any(axis=1)
    twist = 0.05 * cand_all[:, :, 2] ** 2  # the preference for little rotation, (T, 2S)
    out = np.empty((n, 4))
    prev = np.array([previous.get(name, 0.0) for name in names]) if previous else np.zeros(4)
    for k in range(n):
        cand = cand_all[k]
        # nearest the previous posture, with a mild preference for little rotation
        if reachable[k]:
            cost = np.sum((cand[:, :4] - prev) ** 2, axis=1) + twist[k]
            best = cand[int(np.argmin(np.where(inside_all[k], cost, np.inf))), :4]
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
