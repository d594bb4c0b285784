"""A kinematic humanoid: built from a body height, posed joint by joint.

The body plan (segment sizes as fractions of stature, for an adult and for a 1.1 m
child, blended in between) is ``sim_assets/humanoid/anthropometry.json``. Each body
segment is a separate *static* PyBullet body (mass 0) made of primitive shapes, placed
by this module's forward kinematics whenever the pose or the placement changes. Static
bodies cost the physics step nothing (a jointed multibody of 20 links cost 35 µs per
step, measured: more than the whole TurtleBot), yet they render, appear in the
segmentation image with their own ids, and are obstacles to the robot. The humanoid is
posed, never balanced.

Body frame (REP 103, like everything in the project): x forward (the way the person
faces), y to the person's left, z up; origin midway between the hip joints. At all-zero
joint angles the person stands upright with the arms hanging at the sides.

Joint angles (radians) are anatomical and mirror-symmetric: the same positive value
means the same movement on the left and the right side.

============================  ============================================  ============
angle                         positive means                                limits (deg)
============================  ============================================  ============
``<side>_shoulder_flexion``   arm raised forward (180: straight up)         −60 … 180
``<side>_shoulder_abduction`` arm raised sideways (90: T-pose)              −30 … 180
``<side>_shoulder_rotation``  internal rotation of the upper arm            −90 … 90
``<side>_elbow_flexion``      forearm bent toward the upper arm             0 … 150
``<side>_hip_flexion``        thigh raised forward                          −30 … 120
``<side>_hip_abduction``      leg out to the side                           −30 … 45
``<side>_knee_flexion``       shank bent backward                           0 … 150
``neck_yaw``                  head turned to the person's left              −80 … 80
``neck_pitch``                head tilted down (chin to chest)              −45 … 60
============================  ============================================  ============

The shoulder's three rotations apply in the order flexion, abduction, rotation (each
about the axis as moved by the previous ones), as do the hip's two.
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING

import numpy as np

from ..sensing.skeleton import JOINTS
from .assets import assets_root

if TYPE_CHECKING:
    from .world import World

__all__ = ["ANGLES", "ANGLE_LIMITS", "MAX_HEIGHT", "MIN_HEIGHT", "BodyProportions", "Humanoid"]

_DEG = math.pi / 180.0

#: Every posable angle.
ANGLES: tuple[str, ...] = (
    "neck_yaw",
    "neck_pitch",
    "left_shoulder_flexion",
    "left_shoulder_abduction",
    "left_shoulder_rotation",
    "left_elbow_flexion",
    "right_shoulder_flexion",
    "right_shoulder_abduction",
    "right_shoulder_rotation",
    "right_elbow_flexion",
    "left_hip_flexion",
    "left_hip_abduction",
    "left_knee_flexion",
    "right_hip_flexion",
    "right_hip_abduction",
    "right_knee_flexion",
)

_LIMITS_DEG = {
    "neck_yaw": (-80, 80),
    "neck_pitch": (-45, 60),
    "shoulder_flexion": (-60, 180),
    "shoulder_abduction": (-30, 180),
    "shoulder_rotation": (-90, 90),
    "elbow_flexion": (0, 150),
    "hip_flexion": (-30, 120),
    "hip_abduction": (-30, 45),
    "knee_flexion": (0, 150),
}
#: angle name → (lower, upper) in radians.
ANGLE_LIMITS: dict[str, tuple[float, float]] = {}
for _name in ANGLES:
    _key = _name.split("_", 1)[1] if _name.startswith(("left_", "right_")) else _name
    ANGLE_LIMITS[_name] = (_LIMITS_DEG[_key][0] * _DEG, _LIMITS_DEG[_key][1] * _DEG)

MIN_HEIGHT = 1.0
MAX_HEIGHT = 2.1


@functools.cache
def _anthropometry() -> dict:
    path = assets_root() / "humanoid" / "anthropometry.json"
    try:
        table = json.loads(path.read_text())
        return {"child_height": float(table["child_height"]),
                "adult_height": float(table["adult_height"]),
                "adult": {k: float(v) for k, v in table["adult"].items()},
                "child": {k: float(v) for k, v in table["child"].items()}}  # fmt: skip
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise RuntimeError(f"cannot read the humanoid's body plan {path}: {exc}") from exc


@dataclass(frozen=True, slots=True)
class BodyProportions:
    """Segment sizes of one person, metres (see ``sim_assets/humanoid``)."""

    height: float
    head: float  # chin to crown
    neck: float
    hip_height: float  # ground to the hip joints
    ankle_height: float
    shoulder_width: float  # between the shoulder joints
    hip_width: float  # between the hip joints
    upper_arm: float
    forearm: float
    hand: float
    foot_length: float
    foot_width: float
    chest_depth: float
    arm_radius: float
    forearm_radius: float
    thigh_radius: float
    shank_radius: float

    @classmethod
    def from_height(cls, height: float) -> BodyProportions:
        """Proportions of a person ``height`` metres tall (1.0–2.1 m): adult fractions of
        stature from 1.6 m up, a 1.1 m child's at and below 1.1 m, blended between."""
        if isinstance(height, bool) or not isinstance(height, int | float | np.floating):
            raise ValueError(f"height must be a number of metres, got {height!r}")
        if not (math.isfinite(height) and MIN_HEIGHT <= height <= MAX_HEIGHT):
            raise ValueError(f"height {height!r} m is outside the supported "
                             f"{MIN_HEIGHT}–{MAX_HEIGHT} m")  # fmt: skip
        table = _anthropometry()
        lo, hi = table["child_height"], table["adult_height"]
        c = min(1.0, max(0.0, (hi - height) / (hi - lo)))  # 1: child, 0: adult
        H = float(height)
        values = {}
        for f in fields(cls):
            if f.name == "height":
                continue
            a, k = table["adult"][f.name], table["child"][f.name]
            values[f.name] = H * ((1.0 - c) * a + c * k)
        return cls(height=H, **values)

    @property
    def shoulder_height(self) -> float:
        """Ground to the shoulder joints."""
        return self.height - self.head - self.neck

    @property
    def thigh(self) -> float:
        return 0.498 * (self.hip_height - self.ankle_height)

    @property
    def shank(self) -> float:
        return self.hip_height - self.ankle_height - self.thigh

    @property
    def head_radius(self) -> float:
        return 0.42 * self.head


@dataclass(frozen=True, slots=True)
class _Segment:
    name: str
    parent: str | None  # None: the trunk (placed by the humanoid's pose on the ground)
    offset: tuple[float, float, float]  # joint position in the parent's frame
    axis: tuple[float, float, float] | None  # rotation axis in the parent's frame
    angle: str | None  # name in ANGLES driving the axis
    shapes: tuple  # () or ((kind, size..., centre (3,), rgba),): no body, or one shape


def _segments(b: BodyProportions, shirt) -> list[_Segment]:
    """The kinematic tree, parents before children."""
    skin = (0.85, 0.65, 0.5, 1.0)
    trousers = (0.25, 0.25, 0.3, 1.0)
    shoes = (0.1, 0.1, 0.1, 1.0)
    top = b.shoulder_height - b.hip_height
    trunk_w = b.shoulder_width - 2.3 * b.arm_radius  # the arms hang beside the chest
    neck_len = max(b.neck, 0.01)
    segs = [
        _Segment("trunk", None, (0, 0, 0), None, None, (
            ("box", (b.chest_depth, trunk_w, 0.92 * top), (0, 0, 0.54 * top), shirt),)),
        _Segment("pelvis", "trunk", (0, 0, 0), None, None, (
            ("box", (0.9 * b.chest_depth, 1.7 * b.hip_width, 0.16 * top), (0, 0, 0), trousers),)),
        _Segment("neck", "trunk", (0, 0, top), (0, 0, 1), "neck_yaw", (
            ("capsule", 0.25 * b.head_radius, neck_len, (0, 0, 0.5 * neck_len), skin),
        )),
        _Segment("head", "neck", (0, 0, neck_len), (0, 1, 0), "neck_pitch", (
            ("sphere", b.head_radius, (0, 0, b.head_radius), skin),
        )),
    ]  # fmt: skip
    for side, s in (("left", 1.0), ("right", -1.0)):
        ua, fa = b.upper_arm, b.forearm
        th, sh = b.thigh, b.shank
        segs += [
            _Segment(f"{side}_shoulder_a", "trunk", (0, s * 0.5 * b.shoulder_width, top),
                     (0, -1, 0), f"{side}_shoulder_flexion", ()),
            _Segment(f"{side}_shoulder_b", f"{side}_shoulder_a", (0, 0, 0), (s, 0, 0),
                     f"{side}_shoulder_abduction", ()),
            _Segment(f"{side}_upper_arm", f"{side}_shoulder_b", (0, 0, 0), (0, 0, -s),
                     f"{side}_shoulder_rotation", (
                ("capsule", b.arm_radius, max(ua - 2 * b.arm_radius, 0.01), (0, 0, -0.5 * ua),
                 shirt),)),
            _Segment(f"{side}_forearm", f"{side}_upper_arm", (0, 0, -ua), (0, -1, 0),
                     f"{side}_elbow_flexion", (
                ("capsule", b.forearm_radius, max(fa - 2 * b.forearm_radius, 0.01),
                 (0, 0, -0.5 * fa), skin),)),
            # the hand's origin is OpenNI's "hand" point: 40 % of the hand from the wrist
            _Segment(f"{side}_hand", f"{side}_forearm", (0, 0, -fa - 0.4 * b.hand), None, None, (
                ("box", (0.5 * b.foot_width, 0.9 * b.foot_width, b.hand), (0, 0, -0.1 * b.hand),
                 skin),)),
            _Segment(f"{side}_hip_a", "trunk", (0, s * 0.5 * b.hip_width, 0), (0, -1, 0),
                     f"{side}_hip_flexion", ()),
            _Segment(f"{side}_thigh", f"{side}_hip_a", (0, 0, 0), (s, 0, 0),
                     f"{side}_hip_abduction", (
                ("capsule", b.thigh_radius, max(th - 2 * b.thigh_radius, 0.01),
                 (0, 0, -0.5 * th), trousers),)),
            _Segment(f"{side}_shank", f"{side}_thigh", (0, 0, -th), (0, 1, 0),
                     f"{side}_knee_flexion", (
                ("capsule", b.shank_radius, max(sh - 2 * b.shank_radius, 0.01),
                 (0, 0, -0.5 * sh), trousers),)),
            # the foot's origin is the ankle (OpenNI's "foot" point)
            _Segment(f"{side}_foot", f"{side}_shank", (0, 0, -sh), None, None, (
                ("box", (b.foot_length, b.foot_width, b.ankle_height),
                 (0.3 * b.foot_length, 0, -0.5 * b.ankle_height), shoes),)),
        ]  # fmt: skip
    return segs


def _openni_points(b: BodyProportions) -> list[tuple[str, tuple[float, float, float]]]:
    """Each OpenNI joint (JOINTS order) as (segment, offset in its frame, m)."""
    top = b.shoulder_height - b.hip_height
    table = {
        "head": ("head", (0.0, 0.0, b.head_radius)),
        "neck": ("trunk", (0.0, 0.0, top)),
        # NiTE's torso point is on the spine, a little above midway from hips to neck
        "torso": ("trunk", (0.0, 0.0, 0.55 * top)),
    }
    for side in ("left", "right"):
        for joint, seg in (("shoulder", "upper_arm"), ("elbow", "forearm"), ("hand", "hand"),
                           ("hip", "thigh"), ("knee", "shank"), ("foot", "foot")):  # fmt: skip
            table[f"{side}_{joint}"] = (f"{side}_{seg}", (0.0, 0.0, 0.0))
    return [table[j] for j in JOINTS]


#: The segments whose surface counts as "the joint seen" when the segmentation image is
#: read at a joint's pixel (a hand is seen if its hand or forearm is what the camera sees).
VISIBLE_AS: dict[str, tuple[str, ...]] = {
    "head": ("head", "neck"),
    "neck": ("trunk", "neck", "head"),
    "torso": ("trunk", "pelvis"),
}
for _side in ("left", "right"):
    VISIBLE_AS[f"{_side}_shoulder"] = ("trunk", f"{_side}_upper_arm")
    VISIBLE_AS[f"{_side}_elbow"] = (f"{_side}_upper_arm", f"{_side}_forearm")
    VISIBLE_AS[f"{_side}_hand"] = (f"{_side}_forearm", f"{_side}_hand")
    VISIBLE_AS[f"{_side}_hip"] = ("pelvis", "trunk", f"{_side}_thigh")
    VISIBLE_AS[f"{_side}_knee"] = (f"{_side}_thigh", f"{_side}_shank")
    VISIBLE_AS[f"{_side}_foot"] = (f"{_side}_shank", f"{_side}_foot")


def _axis_quaternion(axis, angle: float) -> tuple[float, float, float, float]:
    h = 0.5 * angle
    s = math.sin(h)
    return (axis[0] * s, axis[1] * s, axis[2] * s, math.cos(h))


class Humanoid:
    """A posed (kinematic) person in a :class:`~gesturebot.sim.World`; create it with
    :meth:`World.add_humanoid`.

    ``script``, if set, is called by the World at its pose rate with the time (s) and
    returns the angles to apply (a mapping of names in :data:`ANGLES` to radians; angles
    it leaves out keep their values), and optionally ``"base": (x, y, yaw)`` to move the
    person (see :meth:`place`).
    """

    def __init__(self, world: World, proportions: BodyProportions, name: str,
                 x: float, y: float, yaw: float, shirt) -> None:  # fmt: skip
        self.world = world
        self.proportions = proportions
        self.name = name
        self.script: Callable[[float], Mapping[str, float]] | None = None
        self.angles: dict[str, float] = dict.fromkeys(ANGLES, 0.0)
        self._segments = _segments(proportions, shirt)
        p, cid = world.p, world.client
        #: segment name → PyBullet body id (segments without shapes have none)
        self.bodies: dict[str, int] = {}
        for seg in self._segments:
            if not seg.shapes:
                continue
            ((kind, *size, centre, rgba),) = seg.shapes  # one shape: one segmentation id
            if kind == "box":
                geom, vis_size = p.GEOM_BOX, {"halfExtents": [0.5 * v for v in size[0]]}
                col_size = vis_size
            elif kind == "sphere":
                geom, vis_size = p.GEOM_SPHERE, {"radius": size[0]}
                col_size = vis_size
            else:  # a capsule along z (the visual calls its length "length", collision "height")
                geom, vis_size = p.GEOM_CAPSULE, {"radius": size[0], "length": size[1]}
                col_size = {"radius": size[0], "height": size[1]}
            vis = p.createVisualShape(geom, rgbaColor=rgba, visualFramePosition=centre,
                                      physicsClientId=cid, **vis_size)  # fmt: skip
            col = p.createCollisionShape(geom, collisionFramePosition=centre, physicsClientId=cid,
                                         **col_size)  # fmt: skip
            # mass 0: a static body, which the physics step does not simulate; and a
            # rigid body (maximal coordinates), not a fixed-base multibody, which the step
            # would still visit: 5 µs of a 37 µs step less (docs/simulation.md), the
            # robot bumping into a person moves bit for bit the same
            body = p.createMultiBody(0.0, col, vis, (0, 0, -10), useMaximalCoordinates=True,
                                     physicsClientId=cid)  # fmt: skip
            self.bodies[seg.name] = body
        self._body_set = frozenset(self.bodies.values())
        self._points = _openni_points(proportions)
        #: per OpenNI joint (JOINTS order): the body ids whose surface counts as it, seen
        self.visible_bodies = [frozenset(self.bodies[s] for s in VISIBLE_AS[j]) for j in JOINTS]
        self._base = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
        self._joints_world: np.ndarray | None = None
        self._placed: dict[int, tuple] = {}  # body id -> the frame it was last reset to
        self.place(x, y, yaw)

    # -- placement and pose -------------------------------------------------------------
    @property
    def height(self) -> float:
        return self.proportions.height

    def place(self, x: float, y: float, yaw: float) -> None:
        """Stand at (x, y) on the ground (m), facing ``yaw`` (rad, 0 = the world's +x)."""
        for label, value in (("x", x), ("y", y), ("yaw", yaw)):
            if not (isinstance(value, int | float | np.floating) and math.isfinite(value)):
                raise ValueError(f"humanoid {label} must be a finite number, got {value!r}")
        self._base = ((float(x), float(y), self.proportions.hip_height),
                      (0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)))  # fmt: skip
        self._update()

    def pose(self) -> tuple[float, float, float]:
        """(x, y, yaw) on the ground."""
        (x, y, _), q = self._base
        return x, y, 2.0 * math.atan2(q[2], q[3])

    def set_angles(self, angles: Mapping[str, float]) -> None:
        """Apply joint angles (names in :data:`ANGLES`, radians); the others keep theirs.

        Unknown names and angles outside :data:`ANGLE_LIMITS` raise ``ValueError``, and
        then nothing changes.
        """
        new = dict(self.angles)
        for name, value in angles.items():
            if name == "base":  # a script that moves the person: (x, y, yaw)
                self.place(*value)
                continue
            if name not in ANGLE_LIMITS:
                raise ValueError(f"unknown joint angle {name!r}; angles are {', '.join(ANGLES)}")
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise ValueError(f"{name} must be a number of radians, got {value!r}") from None
            lo, hi = ANGLE_LIMITS[name]
            if not (math.isfinite(value) and lo - 1e-9 <= value <= hi + 1e-9):
                raise ValueError(
                    f"{name} = {value!r} rad is outside its limits [{lo:.3f}, {hi:.3f}] rad "
                    f"({math.degrees(lo):.0f}° … {math.degrees(hi):.0f}°)"
                )
            new[name] = min(max(value, lo), hi)
        if new != self.angles:
            self.angles = new
            self._update()

    def joint_positions(self) -> np.ndarray:
        """True positions (15, 3) of the OpenNI joints in the world frame (m), in
        :data:`~gesturebot.sensing.JOINTS` order."""
        assert self._joints_world is not None
        return self._joints_world.copy()

    def owns(self, body: int) -> bool:
        """Whether PyBullet body ``body`` is a segment of this person."""
        return body in self._body_set

    # -- forward kinematics ----------------------------------------------------------------
    def _update(self) -> None:
        p, cid = self.world.p, self.world.client
        frames: dict[str, tuple] = {}
        for seg in self._segments:
            if seg.parent is None:
                frame = self._base
            else:
                rot = (0.0, 0.0, 0.0, 1.0)
                if seg.axis is not None:
                    rot = _axis_quaternion(seg.axis, self.angles[seg.angle])
                parent = frames[seg.parent]
                frame = p.multiplyTransforms(parent[0], parent[1], seg.offset, rot)
            frames[seg.name] = frame
            body = self.bodies.get(seg.name)
            # a segment that did not move is not reset (a wave moves one arm's three)
            if body is not None and self._placed.get(body) != frame:
                p.resetBasePositionAndOrientation(body, frame[0], frame[1], physicsClientId=cid)
                self._placed[body] = frame
        out = np.empty((len(self._points), 3))
        for row, (seg, offset) in enumerate(self._points):
            pos, orn = frames[seg]
            out[row] = p.multiplyTransforms(pos, orn, offset, (0, 0, 0, 1))[0]
        self._joints_world = out

    def _remove(self) -> None:
        for body in self.bodies.values():
            self.world.p.removeBody(body, physicsClientId=self.world.client)
        self.bodies.clear()
