"""A skeleton tracker that emulates openni_tracker on the robot's depth camera.

Per capture (30 Hz by default) and per person in the world:

1. **Truth.** The 15 OpenNI joints of the humanoid, from PyBullet's forward kinematics,
   transformed into the sensor frame (REP 103: x along the optical axis).
2. **In view.** A joint is in view when it projects inside the image and its depth is
   within the camera's range (0.5–4.5 m).
3. **Occlusion.** The joint's pixel is looked through: one ray from the camera through
   that pixel's centre, cast against every body's shape in the world (PyBullet's
   ``rayTestBatch``; the people's, robots' and objects' collision shapes are the shapes
   the depth image draws). The joint is hidden when a surface nearer than the joint by
   more than ``occlusion_tolerance`` is hit first and that surface is not one of the
   joint's own links (a hand is seen through its own hand or forearm): another person,
   an object, or another part of the user's own body (a hand behind the back). Exact
   geometry, 15 rays a person: no depth image is needed (see docs/bench.md for how this
   compares with reading the rendered segmentation image, which it replaced: docs/simulation.md).
4. **Users.** A person is *in view* while at least ``min_joints_seen`` joints are seen. A
   person who comes into view is tracked only after ``calibration_delay`` seconds of
   being in view continuously, and then gets a new id (ids count up from 1 and are never
   reused). A tracked user out of view for ``lose_after`` seconds is lost. While the
   camera turns faster than ``rotation_threshold`` each tracked user is lost at a rate of
   ``rotation_hazard`` per second per rad/s above it (the paper's robot lost its user
   while turning and needed a few seconds to recalibrate).
5. **Joints.** A seen joint is reported where a body tracker fitted to real Kinect v2
   takes (docs/real.md) reports it: its true position through the tracker's own
   smoothing (a first-order low pass of ``smoothing`` s), plus the tracker's joint noise
   (:class:`JointNoise`: temporally correlated, growing with the body's and the joint's
   speed and with depth), confidence 1. The depth camera's per-pixel noise
   (``noise``, :class:`~gesturebot.sim.camera.DepthNoise`) is in the depth images only:
   a tracker fits each joint to thousands of pixels. A joint not seen is *estimated*: it
   keeps its last offset from the torso (or, never seen, sits at the torso), with the
   joint noise, confidence 0.5 for up to ``estimate_timeout`` seconds and 0 after.

6. **Body-tracker errors** (:class:`TrackerErrors`, off by default; ``TrackerErrors.kinect_v2()``
   for a Kinect v2 body tracker's failures): crossed legs lost (knees and feet held where
   they were, confidence 0); optionally a first-order jitter, a hand or foot moving fast
   now and then *snapping* away for a moment, two hands (or feet) close together now and
   then *swapped*. These draws, and the joint noise's, come from a generator of their
   own, so switching them on or off leaves every other draw as it was.

Depth images (``render=True``, or :meth:`SkeletonTracker.render_image` on demand) are for
whoever looks at them — the environments' observations, pictures, rerun logs: they change
nothing the tracker reports, and their noise comes from a generator of their own.

Every effect has a parameter; :meth:`TrackerConfig.ideal` switches them all off.
Randomness comes from the World's seeded generators, and the joint noise and the errors
are drawn for every person at every capture whether or not they are used, so the same
seed gives bit-identical output and changing one effect does not reshuffle the others'
noise.
"""

from __future__ import annotations

import functools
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

__all__ = [
    "NOISE_GROUPS",
    "TRACKER_ERRORS",
    "JointNoise",
    "SkeletonTracker",
    "TrackerConfig",
    "TrackerErrors",
    "UserState",
]

_TORSO = JOINT_INDEX["torso"]


_HANDS = (JOINT_INDEX["left_hand"], JOINT_INDEX["right_hand"])
_FEET = (JOINT_INDEX["left_foot"], JOINT_INDEX["right_foot"])
_KNEES = (JOINT_INDEX["left_knee"], JOINT_INDEX["right_knee"])
_HIPS = (JOINT_INDEX["left_hip"], JOINT_INDEX["right_hip"])
_ENDS = (*_HANDS, *_FEET)  # the joints that snap


#: The joint groups of :class:`JointNoise` (OpenNI names).
NOISE_GROUPS: dict[str, tuple[str, ...]] = {
    "torso": ("torso",),
    "neck and head": ("neck", "head"),
    "arms and legs": ("left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
                      "left_hip", "right_hip", "left_knee", "right_knee"),
    "hands": ("left_hand", "right_hand"),
    "feet": ("left_foot", "right_foot"),
}  # fmt: skip


@dataclass(frozen=True, slots=True)
class JointNoise:
    """A body tracker's error on each joint it reports: a temporally correlated noise whose
    size grows with the motion and with the distance (mm, m/s, m).

    Per group of joints (:data:`NOISE_GROUPS`), a tuple in that order: σ = ``still`` +
    ``body`` × the body's speed (the mean of the 15 joints' true speeds) + ``own`` × the
    joint's own true speed, × depth / ``reference_m``; the noise itself is white noise
    through two first-order low passes of gain ``smoothness`` per frame (1: white; 0.45:
    correlated over about 0.07 s, its residual from a 5-frame average positively
    autocorrelated, as a real tracker's torso is), scaled to unit variance. Fitted to the
    real Kinect v2 takes (docs/real.md) with :data:`TrackerErrors.smoothing` 0.1 s."""

    still: tuple[float, ...] = (0.7, 0.5, 0.5, 0.95, 0.6)
    body: tuple[float, ...] = (1.0, 2.0, 11.0, 15.0, 16.0)
    own: tuple[float, ...] = (45.0, 60.0, 0.0, 0.0, 0.0)
    smoothness: tuple[float, ...] = (0.45, 0.45, 0.95, 0.9, 1.0)
    reference_m: float = 2.87

    def __post_init__(self) -> None:
        n = len(NOISE_GROUPS)
        for name in ("still", "body", "own", "smoothness"):
            v = getattr(self, name)
            if len(v) != n or not all(math.isfinite(x) and x >= 0 for x in v):
                raise ValueError(f"JointNoise.{name} must be {n} values ≥ 0, got {v!r}")
        if not all(0 < x <= 1 for x in self.smoothness):
            raise ValueError(f"JointNoise.smoothness must be in (0, 1], got {self.smoothness!r}")
        if not (math.isfinite(self.reference_m) and self.reference_m > 0):
            raise ValueError(f"JointNoise.reference_m must be > 0, got {self.reference_m!r}")

    def per_joint(self, name: str) -> np.ndarray:
        """One of the tuples as a value per joint (15,)."""
        out = np.zeros(15)
        for k, joints in enumerate(NOISE_GROUPS.values()):
            for j in joints:
                out[JOINT_INDEX[j]] = getattr(self, name)[k]
        return out


@functools.lru_cache(maxsize=8)
def _noise_arrays(noise: JointNoise) -> tuple[np.ndarray, ...]:
    """(gain (15, 1), still, body, own (15,) in m, the cascade's σ (15, 1)) of ``noise``,
    computed once per model rather than at every capture."""
    gain = noise.per_joint("smoothness")[:, None]
    out = (gain, *(noise.per_joint(k) / 1000.0 for k in ("still", "body", "own")),
           _cascade_std(gain))  # fmt: skip
    for a in out:
        a.flags.writeable = False
    return out


def _cascade_std(gain: np.ndarray) -> np.ndarray:
    """The stationary σ of white noise (σ 1) through two first-order low passes of
    ``gain`` per step: √(g⁴ (1 + p²) / (1 − p²)³), p = 1 − g."""
    p2 = (1.0 - gain) ** 2
    return np.sqrt(gain**4 * (1.0 + p2) / (1.0 - p2) ** 3)


@dataclass(frozen=True, slots=True)
class TrackerErrors:
    """What a body tracker gets wrong beyond its noise (metres, seconds, m/s).

    ``jitter``: σ of each seen joint's jitter per metre of depth (a joint at 3.9 m jitters
    by 3.9 · ``jitter``), correlated over ``jitter_time`` (a first-order process, as a
    tracker's temporal filter leaves it). ``snap_speed``, ``snap_hazard``: a hand or foot
    moving faster than ``snap_speed`` snaps away at a rate of ``snap_hazard`` per second per
    m/s above it, by up to ``snap_size`` (uniform in a ball), for ``snap_duration``.
    ``swap_distance``, ``swap_hazard``: the two hands (or the two feet) closer than
    ``swap_distance`` are reported swapped at a rate of ``swap_hazard`` per second, for
    ``swap_duration``. ``crossed_legs``: when the knees or the feet cross (the left one to
    the right of the right one, across the hips' line), the knees and feet are lost: held
    where they were last reported, confidence 0. All zero / False (the default): none.
    The tracker's noise on the joints and its smoothing are not errors:
    :attr:`TrackerConfig.joint_noise`, :attr:`TrackerConfig.smoothing`.
    """

    jitter: float = 0.0
    jitter_time: float = 0.1
    snap_speed: float = 1.5
    snap_hazard: float = 0.0
    snap_size: float = 0.25
    snap_duration: float = 0.1
    swap_distance: float = 0.15
    swap_hazard: float = 0.0
    swap_duration: float = 0.3
    crossed_legs: bool = False

    def __post_init__(self) -> None:
        for name in (
            "jitter",
            "snap_speed",
            "snap_hazard",
            "snap_size",
            "snap_duration",
            "swap_distance",
            "swap_hazard",
            "swap_duration",
        ):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise ValueError(f"TrackerErrors.{name} must be ≥ 0, got {value!r}")
        t = self.jitter_time
        if not (isinstance(t, int | float) and math.isfinite(t) and t > 0):
            raise ValueError(f"TrackerErrors.jitter_time must be > 0 s, got {t!r}")

    @property
    def enabled(self) -> bool:
        return bool(self.jitter or self.snap_hazard or self.swap_hazard or self.crossed_legs)

    @classmethod
    def kinect_v2(cls, **changes) -> TrackerErrors:
        """A Kinect v2 body tracker's failures: crossed legs lost. Snapping and swapped
        hands or feet are off (the real takes give no measure of them):
        ``kinect_v2(snap_hazard=1.5, swap_hazard=2.0)`` turns them on with the other
        defaults of this class. (Its noise and smoothing, fitted to real takes, are the
        tracker's own: :class:`TrackerConfig`.)"""
        base = cls(jitter=0.0, snap_hazard=0.0, swap_hazard=0.0, crossed_legs=True)
        return replace(base, **changes)


#: Body-tracker error models by name (scenario key ``tracker.errors``).
TRACKER_ERRORS = {"none": TrackerErrors, "kinect_v2": TrackerErrors.kinect_v2}


@dataclass(frozen=True, slots=True)
class TrackerConfig:
    """Parameters of the emulated openni_tracker (seconds, metres, rad/s).

    ``noise``: the depth camera's per-pixel noise, in the depth images only.
    ``joint_noise`` (None: none) and ``smoothing`` (s, 0: none): the body tracker's noise
    on every joint it reports and its first-order low pass on the joints it sees, fitted
    to real Kinect v2 takes (docs/real.md). ``errors``: its failures (none by default)."""

    rate_hz: float = 30.0
    noise: DepthNoise = field(default_factory=DepthNoise)
    joint_noise: JointNoise | None = field(default_factory=JointNoise)
    smoothing: float = 0.1
    field_of_view: bool = True  # False: every joint is in view, whatever the camera sees
    occlusion: bool = True  # by ray casts against the scene's shapes
    occlusion_tolerance: float = 0.10
    min_joints_seen: int = 6
    calibration_delay: float = 3.0
    lose_after: float = 0.5
    estimate_timeout: float = 1.0
    rotation_loss: bool = True
    rotation_threshold: float = 0.8  # rad/s
    rotation_hazard: float = 3.0  # losses per second per rad/s above the threshold
    errors: TrackerErrors = field(default_factory=TrackerErrors)  # none by default

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_hz) and 0 < self.rate_hz <= 120):
            raise ValueError(f"rate_hz must be in (0, 120], got {self.rate_hz!r}")
        names = (
            "occlusion_tolerance",
            "calibration_delay",
            "lose_after",
            "estimate_timeout",
            "rotation_threshold",
            "rotation_hazard",
            "smoothing",
        )
        for name in names:
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"TrackerConfig.{name} must be ≥ 0, got {value!r}")
        if not (isinstance(self.min_joints_seen, int) and 1 <= self.min_joints_seen <= 15):
            raise ValueError(f"min_joints_seen must be 1–15, got {self.min_joints_seen!r}")

    @classmethod
    def ideal(cls, **changes) -> TrackerConfig:
        """An ideal sensor: no noise, no smoothing, no occlusion, no field-of-view limit, no
        calibration delay, no loss while turning."""
        base = cls(noise=DepthNoise(enabled=False), joint_noise=None, smoothing=0.0,
                   field_of_view=False, occlusion=False,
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
    # the last positions before the body-tracker errors (15, 3): where hidden joints are
    # estimated from (the errors' smoothing and noise are not carried into their offsets)
    last_estimate: np.ndarray | None = None
    last_seen: np.ndarray = field(default_factory=lambda: np.full(15, -np.inf))
    seen: np.ndarray = field(default_factory=lambda: np.zeros(15, dtype=bool))
    # body-tracker errors (TrackerErrors): the jitter's state (15, 3) in units of σ, the
    # previous true positions (for speeds), each snapping joint's (offset, until), and
    # until when the hands / feet are swapped
    jitter: np.ndarray = field(default_factory=lambda: np.zeros((15, 3)))
    noise_filter: np.ndarray = field(default_factory=lambda: np.zeros((2, 15, 3)))
    smoothed: np.ndarray | None = None
    previous: np.ndarray | None = None
    snaps: dict = field(default_factory=dict)
    swapped: list = field(default_factory=lambda: [-np.inf, -np.inf])


class SkeletonTracker:
    """Watches every humanoid of the world through one robot's depth camera (create it
    with :meth:`World.add_tracker`). :meth:`poll` returns the frames captured since the
    last call; :attr:`image` is the last rendered :class:`DepthImage` (None without
    rendering)."""

    def __init__(self, world: World, robot: SimTurtleBot, config: TrackerConfig,
                 camera: CameraSpec, render: bool, rng: np.random.Generator) -> None:  # fmt: skip
        self.world = world
        self.robot = robot
        self.config = config
        self.camera = camera
        self.render = render
        self._rng = rng
        # the body-tracker errors' and the depth images' own generators, derived from the
        # tracker's seed without drawing from its stream: switching either on changes no
        # other draw
        seq = rng.bit_generator.seed_seq
        self._err_rng = np.random.default_rng(
            np.random.SeedSequence(seq.entropy, spawn_key=(*seq.spawn_key, 0xE220))
        )
        self._image_rng = np.random.default_rng(
            np.random.SeedSequence(seq.entropy, spawn_key=(*seq.spawn_key, 0x1A6E))
        )
        self._frames: list[SkeletonFrame] = []
        self._users: dict[int, UserState] = {}
        self._next_id = 1
        self._owners: dict[int, Humanoid] = {}
        self.image: DepthImage | None = None
        self._rays: np.ndarray | None = None
        self._pose: tuple[np.ndarray, np.ndarray] | None = None  # the camera at the capture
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
        self._pose = (cam_pos, cam_rot)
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
            loss_draw = self._rng.random()
            truth = (user.humanoid.joint_positions() - cam_pos) @ cam_rot  # sensor frame
            seen = self._seen(user.humanoid, truth)
            user.seen = seen
            in_view = int(seen.sum()) >= cfg.min_joints_seen
            self._advance(user, in_view, now, loss_draw < p_loss)
            draws = self._error_draws()
            if user.state == TRACKED:
                self._frames.append(self._report(user, truth, seen, now, draws))
            else:  # the errors' state starts afresh with the next tracking
                user.previous = user.smoothed = None
                user.noise_filter[:] = 0.0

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
        noise = self._image_rng.standard_normal(depth.shape)  # one draw a pixel, used or not
        if self.config.noise.enabled:
            depth = depth + self.config.noise.axial_sigma(depth) * noise
        depth = np.where(valid, depth, 0.0).astype(np.float32)
        return DepthImage(now, depth, body, link)

    def render_image(self) -> DepthImage:
        """Render the depth and segmentation images now (for a picture or a log, whatever
        ``render`` says); kept as :attr:`image`. Changes nothing the tracker reports."""
        self.image = self._render(self.world.time, *self.robot.camera_pose())
        return self.image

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
        if cfg.occlusion and seen.any():
            self._occlude(humanoid, u, v, x, seen)
        return seen

    def _occlude(self, humanoid: Humanoid, u: np.ndarray, v: np.ndarray, x: np.ndarray,
                 seen: np.ndarray) -> None:  # fmt: skip
        """Hide, in ``seen`` (15,), the joints in view whose pixel (``u``, ``v``) shows a
        surface more than ``occlusion_tolerance`` nearer than the joint's depth ``x`` (m)
        that is not one of the joint's own links: one ray per joint through its pixel's
        centre, from the camera to the tolerance before the joint, cast against every body
        of the world."""
        cam, tol = self.camera, self.config.occlusion_tolerance
        if self._rays is None:
            self._rays = cam.pixel_rays()
        cam_pos, cam_rot = self._pose
        joints = np.flatnonzero(seen)
        cols = np.rint(u[joints]).astype(np.int64)
        rows = np.rint(v[joints]).astype(np.int64)
        # per metre of depth, in the world frame: the ray's parameter is the linear depth.
        # Each ray stops short of its joint by the tolerance: only a surface nearer than
        # that can hide it, and the nearest surface is the first hit either way.
        reach = np.maximum(x[joints] - tol, 0.0)
        ends = cam_pos + reach[:, None] * (self._rays[rows, cols] @ cam_rot.T)
        starts = np.broadcast_to(cam_pos, ends.shape)
        hits = self.world.p.rayTestBatch(starts, ends, numThreads=1,
                                         physicsClientId=self.world.client)  # fmt: skip
        for j, (body, *_) in zip(joints.tolist(), hits, strict=True):
            if body < 0:
                continue  # nothing in front
            if body in humanoid.visible_bodies[j]:
                continue  # the joint's own segments, seen from the front
            seen[j] = False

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
                user.last = user.last_estimate = None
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
        user.last = user.last_estimate = None

    def _error_draws(self) -> dict:
        """One fixed set of draws per person and capture for the joint noise and the
        body-tracker errors, used or not."""
        r = self._err_rng
        return {
            "jitter": r.standard_normal((15, 3)),
            "snap": r.random(4),
            "ball": r.standard_normal((4, 3)),
            "radius": r.random(4),
            "swap": r.random(2),
            "joint": r.standard_normal((15, 3)),
        }

    def _apply_tracker_model(self, user: UserState, truth: np.ndarray, seen: np.ndarray,
                      out: np.ndarray, conf: np.ndarray, now: float, d: dict) -> None:  # fmt: skip
        """The tracker's smoothing and joint noise (:class:`TrackerConfig`) and its errors
        (:class:`TrackerErrors`) on one report, in place."""
        cfg, period = self.config, self._period
        e = cfg.errors
        if e.jitter > 0:
            a = math.exp(-period / e.jitter_time)
            user.jitter = a * user.jitter + math.sqrt(1.0 - a * a) * d["jitter"]
            depth = np.maximum(truth[:, 0], 0.0)[:, None]
            out[seen] += (e.jitter * depth * user.jitter)[seen]
        fresh = user.previous is None
        speeds = (np.zeros(15) if fresh
                  else np.linalg.norm(truth - user.previous, axis=1) / period)  # fmt: skip
        user.previous = truth.copy()
        if cfg.smoothing > 0:  # the tracker's own low pass on the joints it sees
            a = 1.0 - math.exp(-period / cfg.smoothing)
            if user.smoothed is None:
                user.smoothed = out.copy()
            user.smoothed[seen] += a * (out[seen] - user.smoothed[seen])
            user.smoothed[~seen] = out[~seen]
            out[seen] = user.smoothed[seen]
        if cfg.joint_noise is not None:
            n = cfg.joint_noise
            gain, still, body, own, scale = _noise_arrays(n)
            f = user.noise_filter
            if fresh:  # a new tracking: the filter starts in its steady state
                for _ in range(30):
                    w = self._err_rng.standard_normal((15, 3))
                    f[0] += gain * (w - f[0])
                    f[1] += gain * (f[0] - f[1])
            f[0] += gain * (d["joint"] - f[0])
            f[1] += gain * (f[0] - f[1])
            sigma = still + body * float(np.mean(speeds)) + own * speeds
            depth = np.maximum(truth[:, 0], 0.0) / n.reference_m
            # on every joint reported: an estimated (hidden) one jitters as a seen one does
            out += f[1] / scale * (sigma * depth)[:, None]
        for k, j in enumerate(_ENDS):
            if j in user.snaps and user.snaps[j][1] <= now:
                del user.snaps[j]
            over = speeds[j] - e.snap_speed
            p_snap = 1.0 - math.exp(-e.snap_hazard * max(over, 0.0) * period)
            if j not in user.snaps and seen[j] and d["snap"][k] < p_snap:
                ball = d["ball"][k] / max(float(np.linalg.norm(d["ball"][k])), 1e-12)
                offset = ball * e.snap_size * float(d["radius"][k]) ** (1.0 / 3.0)
                user.snaps[j] = (offset, now + e.snap_duration)
            if j in user.snaps and seen[j]:
                out[j] += user.snaps[j][0]
        for k, (left, right) in enumerate((_HANDS, _FEET)):
            close = float(np.linalg.norm(truth[left] - truth[right])) < e.swap_distance
            p_swap = 1.0 - math.exp(-e.swap_hazard * period)
            ready = user.swapped[k] <= now and seen[left] and seen[right]
            if close and ready and d["swap"][k] < p_swap:
                user.swapped[k] = now + e.swap_duration
            if user.swapped[k] > now:
                out[[left, right]] = out[[right, left]]
                conf[[left, right]] = conf[[right, left]]
        if e.crossed_legs and user.last is not None:
            across = truth[_HIPS[0]] - truth[_HIPS[1]]  # right hip to left hip
            crossed = any(float(np.dot(truth[a] - truth[b], across)) < 0.0
                          for a, b in (_KNEES, _FEET))  # fmt: skip
            if crossed:
                for j in (*_KNEES, *_FEET):
                    out[j] = user.last[j]
                    conf[j] = CONFIDENCE_LOST

    def _report(
        self, user: UserState, truth: np.ndarray, seen: np.ndarray, now: float, draws: dict
    ) -> SkeletonFrame:
        cfg = self.config
        out = np.empty((15, 3))
        conf = np.empty(15)
        last = user.last_estimate
        if seen[_TORSO]:
            torso = truth[_TORSO]
        elif last is not None:
            torso = last[_TORSO]
        else:
            torso = truth[_TORSO]  # first frame with the torso hidden: NiTE's body model
        # seen joints where they are (the smoothing and noise come after); the others
        # estimated from the torso (where they were relative to it, or at it), ESTIMATED
        # for a while, then LOST
        hidden = ~seen
        out[seen] = truth[seen]
        out[hidden] = torso + (last[hidden] - last[_TORSO]) if last is not None else torso
        conf[seen] = CONFIDENCE_TRACKED
        user.last_seen[seen] = now
        recent = now - user.last_seen[hidden] <= cfg.estimate_timeout
        conf[hidden] = np.where(recent, CONFIDENCE_ESTIMATED, CONFIDENCE_LOST)
        user.last_estimate = out.copy()
        if cfg.errors.enabled or cfg.joint_noise is not None or cfg.smoothing > 0:
            self._apply_tracker_model(user, truth, seen, out, conf, now, draws)
        user.last = out.copy()
        return SkeletonFrame(now, int(user.user_id), out, conf)
