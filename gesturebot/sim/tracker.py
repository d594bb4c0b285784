"""A skeleton tracker that emulates openni_tracker on the robot's depth camera.

Per capture (30 Hz by default) and per person in the world:

1. **Truth.** The 15 OpenNI joints of the humanoid, from PyBullet's forward kinematics,
   transformed into the sensor frame (REP 103: x along the optical axis).
2. **In view.** A joint is in view when it projects inside the image and its depth is
   within the camera's range (0.5–4.5 m).
3. **Occlusion** (needs the rendered images). At the joint's pixel the segmentation image
   says what the camera sees. The joint is hidden when a surface nearer than the joint
   by more than ``occlusion_tolerance`` is seen there and that surface is not one of the
   joint's own links (a hand is seen through its own hand or forearm): another person, an
   object, or another part of the user's own body (a hand behind the back).
4. **Users.** A person is *in view* while at least ``min_joints_seen`` joints are seen. A
   person who comes into view is tracked only after ``calibration_delay`` seconds of
   being in view continuously, and then gets a new id (ids count up from 1 and are never
   reused). A tracked user out of view for ``lose_after`` seconds is lost. While the
   camera turns faster than ``rotation_threshold`` each tracked user is lost at a rate of
   ``rotation_hazard`` per second per rad/s above it (the paper's robot lost its user
   while turning and needed a few seconds to recalibrate).
5. **Joints.** A seen joint is reported at its true position plus the Kinect's depth noise
   (axial σ growing with the square of the depth, lateral σ growing with depth),
   confidence 1. A joint not seen is *estimated*: it keeps its last reported offset from
   the torso (or, never seen, sits at the torso), with confidence 0.5 for up to
   ``estimate_timeout`` seconds and 0 after.

Every effect has a parameter; :meth:`TrackerConfig.ideal` switches them all off.
Randomness comes from the World's seeded generators, and noise is drawn for every joint
of every person at every capture whether or not it is used, so the same seed gives
bit-identical output and changing one effect does not reshuffle the others' noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from ..sensing.skeleton import (
    CONFIDENCE_ESTIMATED,
    CONFIDENCE_LOST,
    CONFIDENCE_TRACKED,
    JOINT_INDEX,
    SkeletonFrame,
)
from .camera import CameraSpec, DepthImage, DepthNoise

if TYPE_CHECKING:
    from .humanoid import Humanoid
    from .turtlebot import SimTurtleBot
    from .world import World

__all__ = ["SkeletonTracker", "TrackerConfig", "UserState"]

_TORSO = JOINT_INDEX["torso"]


@dataclass(frozen=True, slots=True)
class TrackerConfig:
    """Parameters of the emulated openni_tracker (seconds, metres, rad/s)."""

    rate_hz: float = 30.0
    noise: DepthNoise = field(default_factory=DepthNoise)
    field_of_view: bool = True  # False: every joint is in view, whatever the camera sees
    occlusion: bool = True  # needs rendering
    occlusion_tolerance: float = 0.10
    min_joints_seen: int = 6
    calibration_delay: float = 3.0
    lose_after: float = 0.5
    estimate_timeout: float = 1.0
    rotation_loss: bool = True
    rotation_threshold: float = 0.8  # rad/s
    rotation_hazard: float = 3.0  # losses per second per rad/s above the threshold

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_hz) and 0 < self.rate_hz <= 120):
            raise ValueError(f"rate_hz must be in (0, 120], got {self.rate_hz!r}")
        for name in ("occlusion_tolerance", "calibration_delay", "lose_after",
                     "estimate_timeout", "rotation_threshold", "rotation_hazard"):  # fmt: skip
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"TrackerConfig.{name} must be ≥ 0, got {value!r}")
        if not (isinstance(self.min_joints_seen, int) and 1 <= self.min_joints_seen <= 15):
            raise ValueError(f"min_joints_seen must be 1–15, got {self.min_joints_seen!r}")

    @classmethod
    def ideal(cls, **changes) -> TrackerConfig:
        """An ideal sensor: no noise, no occlusion, no field-of-view limit, no calibration
        delay, no loss while turning."""
        base = cls(noise=DepthNoise(enabled=False), field_of_view=False, occlusion=False,
                   calibration_delay=0.0, lose_after=0.0, rotation_loss=False)  # fmt: skip
        return replace(base, **changes)


ABSENT, CALIBRATING, TRACKED = "absent", "calibrating", "tracked"


@dataclass(slots=True)
class UserState:
    """What the tracker knows about one person of the world."""

    humanoid: Humanoid
    state: str = ABSENT
    user_id: int | None = None
    since: float = 0.0  # when the current state began (s)
    unseen_since: float | None = None  # tracked but out of view since (s)
    last: np.ndarray | None = None  # last reported positions (15, 3)
    last_seen: np.ndarray = field(default_factory=lambda: np.full(15, -np.inf))
    seen: np.ndarray = field(default_factory=lambda: np.zeros(15, dtype=bool))


class SkeletonTracker:
    """Watches every humanoid of the world through one robot's depth camera (create it
    with :meth:`World.add_tracker`). :meth:`poll` returns the frames captured since the
    last call; :attr:`image` is the last rendered :class:`DepthImage` (None without
    rendering)."""

    def __init__(self, world: World, robot: SimTurtleBot, config: TrackerConfig,
                 camera: CameraSpec, render: bool, rng: np.random.Generator) -> None:  # fmt: skip
        if config.occlusion and not render:
            raise ValueError("occlusion is decided from the rendered segmentation image: "
                             "use render=True, or TrackerConfig(occlusion=False)")  # fmt: skip
        self.world = world
        self.robot = robot
        self.config = config
        self.camera = camera
        self.render = render
        self._rng = rng
        self._frames: list[SkeletonFrame] = []
        self._users: dict[int, UserState] = {}
        self._next_id = 1
        self._owners: dict[int, Humanoid] = {}
        self.image: DepthImage | None = None
        self._rays: np.ndarray | None = None
        self.captures = 0
        self._period = 1.0 / config.rate_hz
        self._next_time = world.time + self._period  # the first capture one period in

    # -- public ------------------------------------------------------------------------
    def poll(self) -> list[SkeletonFrame]:
        """Frames captured since the last poll, oldest first (one per tracked user per
        capture)."""
        frames, self._frames = self._frames, []
        return frames

    def users(self) -> list[UserState]:
        """The tracker's view of every person in the world."""
        self._sync_users()
        return list(self._users.values())

    def owner(self, user_id: int) -> Humanoid | None:
        """The humanoid a user id was given to (ids are never reused), or None."""
        return self._owners.get(user_id)

    def state_of(self, humanoid: Humanoid) -> UserState:
        self._sync_users()
        return self._users[id(humanoid)]

    # -- called by the World ------------------------------------------------------------
    def _due(self, time: float) -> bool:
        return time >= self._next_time - 1e-9

    def _capture(self) -> None:
        cfg = self.config
        now = self.world.time
        self._next_time += self._period
        self.captures += 1
        cam_pos, cam_rot = self.robot.camera_pose()
        if self.render:
            self.image = self._render(now, cam_pos, cam_rot)
        self._sync_users()
        turn = abs(self.robot.true_velocity()[1])
        p_loss = 0.0
        if cfg.rotation_loss and turn > cfg.rotation_threshold:
            p_loss = 1.0 - math.exp(-cfg.rotation_hazard * (turn - cfg.rotation_threshold)
                                    * self._period)  # fmt: skip
        for user in self._users.values():
            # one fixed draw per person and capture, used or not (see the module docstring)
            noise = self._rng.standard_normal((15, 3))
            loss_draw = self._rng.random()
            truth = (user.humanoid.joint_positions() - cam_pos) @ cam_rot  # sensor frame
            seen = self._seen(user.humanoid, truth)
            user.seen = seen
            in_view = int(seen.sum()) >= cfg.min_joints_seen
            self._advance(user, in_view, now, loss_draw < p_loss)
            if user.state == TRACKED:
                self._frames.append(self._report(user, truth, seen, noise, now))

    # -- internals ------------------------------------------------------------------------
    def _sync_users(self) -> None:
        for h in self.world.humanoids:
            if id(h) not in self._users:
                self._users[id(h)] = UserState(h, since=self.world.time)
        for body in [b for b in self._users if b not in {id(h) for h in self.world.humanoids}]:
            del self._users[body]

    def _render(self, now: float, cam_pos: np.ndarray, cam_rot: np.ndarray) -> DepthImage:
        p, cam = self.world.p, self.camera
        view = p.computeViewMatrix(cam_pos.tolist(), (cam_pos + cam_rot[:, 0]).tolist(),
                                   cam_rot[:, 2].tolist())  # fmt: skip
        _, _, _, depth_buf, seg = p.getCameraImage(
            cam.width, cam.height, view, cam.projection_matrix(),
            renderer=p.ER_TINY_RENDERER, flags=p.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX,
            shadow=0, physicsClientId=self.world.client,
        )  # fmt: skip
        depth = cam.linear_depth(np.reshape(depth_buf, (cam.height, cam.width)))
        seg = np.reshape(np.asarray(seg, dtype=np.int64), (cam.height, cam.width))
        body = np.where(seg >= 0, seg & ((1 << 24) - 1), -1).astype(np.int32)
        link = np.where(seg >= 0, (seg >> 24) - 1, -1).astype(np.int32)
        self._fill_ground(depth, body, link, cam_pos, cam_rot)
        valid = (depth >= cam.min_range) & (depth <= cam.max_range) & (body >= 0)
        # occlusion is decided on the clean geometry; only the published image is noisy
        self._clean_depth = np.where(body >= 0, depth, np.inf)
        self._seg_body = body
        self._seg_link = link
        if self.config.noise.enabled:
            sigma = self.config.noise.axial_sigma(depth)
            depth = depth + sigma * self._rng.standard_normal(depth.shape)
        else:
            self._rng.standard_normal(depth.shape)  # keep the stream aligned
        depth = np.where(valid, depth, 0.0).astype(np.float32)
        return DepthImage(now, depth, body, link)

    def _fill_ground(self, depth, body, link, cam_pos, cam_rot) -> None:
        """Where the image shows nothing, put the ground plane (z = 0) if the pixel's ray
        meets it: the same depth the rasteriser would give, without its cost (see
        World). In place."""
        if not self.world._ground_hidden:
            return
        if self._rays is None:
            self._rays = self.camera.pixel_rays()
        dz = self._rays @ cam_rot[2]  # world z of each ray per metre of depth
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(dz < -1e-9, -cam_pos[2] / dz, np.inf)
        hit = (body < 0) & (t <= self.camera.far)
        depth[hit] = t[hit]
        body[hit] = self.world.ground
        link[hit] = -1

    def _seen(self, humanoid: Humanoid, truth: np.ndarray) -> np.ndarray:
        cfg, cam = self.config, self.camera
        if not cfg.field_of_view:
            return np.ones(15, dtype=bool)
        u, v, inside = cam.project(truth)
        x = truth[:, 0]
        seen = inside & (x >= cam.min_range) & (x <= cam.max_range)
        if cfg.occlusion and self.image is not None:
            true_depth = self._clean_depth
            for j in np.flatnonzero(seen):
                col, row = round(u[j]), round(v[j])
                surface = true_depth[row, col]
                if surface >= x[j] - cfg.occlusion_tolerance:
                    continue  # nothing (or only the joint's own surface) in front
                if self._seg_body[row, col] in humanoid.visible_bodies[j]:
                    continue  # the joint's own segments, seen from the front
                seen[j] = False
        return seen

    def _advance(self, user: UserState, in_view: bool, now: float, rotation_lost: bool) -> None:
        cfg = self.config
        if user.state == ABSENT and in_view:
            user.state, user.since = CALIBRATING, now
        if user.state == CALIBRATING:
            if not in_view:
                user.state, user.since = ABSENT, now
            elif now - user.since >= cfg.calibration_delay - 1e-9:
                user.state, user.since = TRACKED, now
                user.user_id = self._next_id
                self._owners[user.user_id] = user.humanoid
                self._next_id += 1
                user.unseen_since = None
                user.last = None
                user.last_seen[:] = -np.inf
            return
        if user.state == TRACKED:
            if rotation_lost:
                self._lose(user, now)
                return
            if in_view:
                user.unseen_since = None
            else:
                if user.unseen_since is None:
                    user.unseen_since = now
                if now - user.unseen_since >= cfg.lose_after - 1e-9:
                    self._lose(user, now)

    @staticmethod
    def _lose(user: UserState, now: float) -> None:
        user.state, user.since = ABSENT, now
        user.user_id = None
        user.unseen_since = None
        user.last = None

    def _report(self, user: UserState, truth: np.ndarray, seen: np.ndarray,
                noise: np.ndarray, now: float) -> SkeletonFrame:  # fmt: skip
        cfg = self.config
        x = np.maximum(truth[:, 0], 1e-3)
        axial = cfg.noise.axial_sigma(x) * noise[:, 0]
        lateral = cfg.noise.lateral_sigma(x)[:, None] * noise[:, 1:]
        measured = truth * ((x + axial) / x)[:, None]  # along the ray: depth changes
        measured[:, 1:] += lateral
        out = np.empty((15, 3))
        conf = np.empty(15)
        last = user.last
        if seen[_TORSO]:
            torso = measured[_TORSO]
        elif last is not None:
            torso = last[_TORSO]
        else:
            torso = truth[_TORSO]  # first frame with the torso hidden: NiTE's body model
        for j in range(15):
            if seen[j]:
                out[j] = measured[j]
                conf[j] = CONFIDENCE_TRACKED
                user.last_seen[j] = now
            else:
                out[j] = torso + (last[j] - last[_TORSO]) if last is not None else torso
                recent = now - user.last_seen[j] <= cfg.estimate_timeout
                conf[j] = CONFIDENCE_ESTIMATED if recent else CONFIDENCE_LOST
        user.last = out.copy()
        return SkeletonFrame(now, int(user.user_id), out, conf)
