"""The World: one PyBullet client, a fixed time step, seeded randomness.

Everything simulated lives in a World: the ground, TurtleBots, humanoids, obstacles
and skeleton trackers. The World owns its PyBullet client and passes
``physicsClientId`` to every call, so several Worlds can live in one process (tests,
vector environments). It runs headless (``DIRECT``) unless ``gui=True``.

One :meth:`step` is one physics step of ``1/physics_hz`` seconds:

1. each robot whose control tick is due (50 Hz) reads its encoders, integrates odometry
   and sets its wheel motors;
2. PyBullet steps — unless every robot is parked (no command, motors at zero, still for
   0.1 s) and ``skip_at_rest`` is on: then nothing in the world would move (people and
   obstacles are kinematic, posed by resetting their bodies), so the step is skipped and
   time advances all the same. A person walking into a parked robot does not shove it;
   :meth:`people_touching` still sees the contact;
3. humanoid scripts are applied if a pose tick is due (``pose_hz``, 30 Hz by default:
   motion capture's rate, and the tracker's), with the time at the end of the step;
4. each tracker whose capture is due captures (every 1/30 s from its creation by
   default), so a capture sees the pose of the same instant.

Time is ``steps / physics_hz`` exactly (no accumulated rounding). All randomness comes
from one ``numpy.random.SeedSequence(seed)``: each component gets its own child
generator in the order it is created, so the same seed and the same calls give
bit-identical results.
"""

from __future__ import annotations

import contextlib
import math
import numbers
import os

import numpy as np

from ..interaction.base import DriveLimits
from .assets import asset_path, pybullet_data_path
from .camera import CameraSpec
from .humanoid import BodyProportions, Humanoid
from .tracker import SkeletonTracker, TrackerConfig
from .turtlebot import OdometryNoise, SimTurtleBot

__all__ = ["LOOP_PHYSICS_HZ", "World", "loop_physics_hz_ok"]

#: The physics rates a loop advancing in the tracker's frames (1/30 s: the scenarios'
#: sessions, GestureBot-v0) runs on, in words; :func:`loop_physics_hz_ok` checks them.
LOOP_PHYSICS_HZ = "a multiple of 30 (the tracker's rate) from 120 to 1980 Hz"


def loop_physics_hz_ok(hz: object) -> bool:
    """Whether ``hz`` is one of :data:`LOOP_PHYSICS_HZ`: whole physics steps per tracker
    frame, and not below 120 Hz, where the base's odometry drifts from its true pose by
    degrees a turn and a stopped base slides (docs/envs.md). The World itself runs at any
    rate in 30–2000 Hz."""
    return (isinstance(hz, numbers.Real) and not isinstance(hz, bool) and math.isfinite(hz)
            and 120 <= hz <= 1980 and float(hz / 30.0).is_integer())  # fmt: skip


def _import_pybullet():
    try:
        import pybullet
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ImportError(
            "gesturebot.sim needs PyBullet: pip install 'gesturebot[sim]' (or pybullet)"
        ) from exc
    return pybullet


class World:
    """A simulated room: ground plane, robots, people, obstacles, trackers.

    Parameters
    ----------
    seed : int
        Seed of every random generator in the world.
    physics_hz : float
        Physics steps per simulated second (default 240, PyBullet's own default).
    pose_hz : float
        How often humanoid scripts are applied (default 30).
    gui : bool
        Open PyBullet's GUI window instead of running headless.
    solver_iterations : int
        PyBullet's constraint-solver iterations per step (default 10).
    skip_at_rest : bool
        Skip the physics step while every robot is parked (default True; see the module
        docstring): in the paper's study the robot stands still two thirds of the time.
    """

    def __init__(self, seed: int = 0, physics_hz: float = 240.0, pose_hz: float = 30.0,
                 gui: bool = False, solver_iterations: int = 10,
                 skip_at_rest: bool = True) -> None:  # fmt: skip
        if not (isinstance(seed, int | np.integer) and seed >= 0):
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        if not (math.isfinite(physics_hz) and 30.0 <= physics_hz <= 2000.0):
            raise ValueError(f"physics_hz must be in 30–2000, got {physics_hz!r}")
        if not (math.isfinite(pose_hz) and 0 < pose_hz <= physics_hz):
            raise ValueError(f"pose_hz must be in (0, physics_hz], got {pose_hz!r}")
        if not (isinstance(solver_iterations, int) and 1 <= solver_iterations <= 1000):
            raise ValueError(f"solver_iterations must be 1–1000, got {solver_iterations!r}")
        self.p = _import_pybullet()
        p = self.p
        self.client = p.connect(p.GUI if gui else p.DIRECT)
        if self.client < 0:
            raise RuntimeError("could not start a PyBullet client")
        self.seed = int(seed)
        self.physics_hz = float(physics_hz)
        self.dt = 1.0 / self.physics_hz
        self.pose_hz = float(pose_hz)
        self.steps = 0
        self.skip_at_rest = bool(skip_at_rest)
        #: physics steps PyBullet actually took (``steps`` minus those skipped at rest)
        self.physics_steps = 0
        self._contacts_stale = False
        self._seeds = np.random.SeedSequence(self.seed)
        self.robots: list[SimTurtleBot] = []
        self.humanoids: list[Humanoid] = []
        self.trackers: list[SkeletonTracker] = []
        self.obstacles: list[int] = []
        self._pose_ticks = 0
        cid = self.client
        p.resetSimulation(physicsClientId=cid)
        p.setGravity(0, 0, -9.81, physicsClientId=cid)
        p.setTimeStep(self.dt, physicsClientId=cid)
        # 10 solver iterations, not PyBullet's 50: a wheeled base on flat ground tracks its
        # wheel speeds to 0.03 % either way, and a step costs 40 % less (measured)
        p.setPhysicsEngineParameter(deterministicOverlappingPairs=1,
                                    numSolverIterations=solver_iterations,
                                    physicsClientId=cid)  # fmt: skip
        if gui:
            p.configureDebugVisualizer(p.COV_ENABLE_GUI, 0, physicsClientId=cid)
        # the ground and people are rigid bodies (maximal coordinates), not fixed-base
        # multibodies that every physics step visits: a step costs a fifth less and the
        # robot rolling on the ground and bumping into people moves bit for bit as before
        # (docs/simulation.md)
        self.ground = p.loadURDF(os.path.join(pybullet_data_path(), "plane.urdf"),
                                 useMaximalCoordinates=True, physicsClientId=cid)  # fmt: skip
        self.gui = gui
        # Headless, the robot's cameras do not rasterise the ground: TinyRenderer spends
        # two thirds of a 160 × 120 frame on floor pixels (measured), and the floor's depth
        # is a ray-plane intersection that trackers fill in exactly (SkeletonTracker).
        # Pictures for people (render_view) show it.
        self._ground_hidden = not gui
        if self._ground_hidden:
            p.changeVisualShape(self.ground, -1, rgbaColor=(1, 1, 1, 0), physicsClientId=cid)

    # -- time ----------------------------------------------------------------------------
    @property
    def time(self) -> float:
        """Simulated time, seconds."""
        return self.steps / self.physics_hz

    def rng(self) -> np.random.Generator:
        """A new generator, the next child of the world's seed."""
        return np.random.default_rng(self._seeds.spawn(1)[0])

    def step(self) -> None:
        """Advance one physics step (see the module docstring for the order)."""
        for r in self.robots:
            r._before_step(self.dt)
        if self.skip_at_rest and all(r._at_rest() for r in self.robots):
            self._contacts_stale = True  # people may move: contacts need a fresh look
        else:
            self.p.stepSimulation(physicsClientId=self.client)
            self.physics_steps += 1
            self._contacts_stale = False
        self.steps += 1
        now = self.time
        if now >= self._pose_ticks / self.pose_hz - 1e-9:
            self._pose_ticks += 1
            for h in self.humanoids:
                if h.script is not None:
                    h.set_angles(h.script(now))
        for t in self.trackers:
            if t._due(now):
                t._capture()

    def run(self, seconds: float) -> None:
        """Advance ``seconds`` of simulated time (rounded to whole steps).

        The same as calling :meth:`step` that many times, bit for bit; but the steps in
        which nothing is due (no control tick, pose tick or capture) and whose physics
        is known beforehand (a robot moving, or every robot parked and settled) run in a
        tight loop — two steps in three at 240 Hz (tests/test_sim_base.py)."""
        if not (math.isfinite(seconds) and seconds >= 0):
            raise ValueError(f"seconds must be ≥ 0, got {seconds!r}")
        left = round(seconds * self.physics_hz)
        while left > 0:
            quiet, physics = self._quiet_steps(left)
            if quiet and physics:
                if self.skip_at_rest:
                    self.robots[0]._still = 0  # what step()'s _at_rest would set
                step, cid, taken = self.p.stepSimulation, self.client, 0
                try:
                    while taken < quiet:
                        step(physicsClientId=cid)
                        taken += 1
                finally:  # interrupted or not, the clock counts the steps taken
                    self.steps += taken
                    self.physics_steps += taken
                    self._contacts_stale = False
                left -= quiet
            elif quiet:
                self._contacts_stale = True
                self.steps += quiet
                left -= quiet
            else:
                self.step()
                left -= 1

    def _quiet_steps(self, limit: int) -> tuple[int, bool]:
        """How many of the next ``limit`` steps (≤) would do nothing in :meth:`step` but
        PyBullet's step or its skipping, and whether they step physics. 0 when a robot's
        state could change within them (a control tick due, a parked base settling)."""
        robots = self.robots
        if not self.skip_at_rest:
            physics = True
        elif robots and robots[0]._moving():
            physics = True  # step() asks robots[0] first, which answers "not at rest"
            # (and zeroes its _still, which run() does when it takes the steps)
        elif all(r._parked() for r in robots):
            physics = False
        else:
            return 0, False
        hz, s = self.physics_hz, self.steps
        control = min((r._next_control for r in robots), default=math.inf) - 1e-9
        pose = self._pose_ticks / self.pose_hz - 1e-9
        capture = min((t._next_time for t in self.trackers), default=math.inf) - 1e-9
        due = min(pose, capture)
        k = 0
        # the same comparisons as step(), on the same floats (time = steps / physics_hz):
        # the control tick on the time before the step, poses and captures on the time after
        while k < limit and (s + k) / hz < control and (s + k + 1) / hz < due:
            k += 1
        return k, physics

    # -- contents ------------------------------------------------------------------------
    def add_turtlebot(
        self,
        x: float = 0.0,
        y: float = 0.0,
        yaw: float = 0.0,
        limits: DriveLimits | None = None,
        odometry_noise: OdometryNoise | None = None,
        command_timeout: float | None = None,
    ) -> SimTurtleBot:
        """A TurtleBot 2 at (x, y) facing ``yaw`` (m, m, rad)."""
        _check_pose(x, y, yaw)
        p = self.p
        body = p.loadURDF(str(asset_path("turtlebot2")), (x, y, 0.0351),
                          p.getQuaternionFromEuler((0, 0, yaw)),
                          physicsClientId=self.client)  # fmt: skip
        robot = SimTurtleBot(
            self,
            body,
            limits or DriveLimits(),
            odometry_noise or OdometryNoise(),
            self.rng(),
            command_timeout,
        )
        self.robots.append(robot)
        return robot

    def add_humanoid(self, height: float = 1.75, x: float = 2.5, y: float = 0.0,
                     yaw: float = math.pi, shirt: tuple[float, ...] | None = None,
                     name: str | None = None) -> Humanoid:  # fmt: skip
        """A person ``height`` metres tall (1.0–2.1) standing at (x, y), facing ``yaw``
        (default: facing a robot at the origin). ``shirt`` is an RGBA colour (0–1)."""
        _check_pose(x, y, yaw)
        body_props = BodyProportions.from_height(height)
        shirts = ((0.2, 0.35, 0.7, 1.0), (0.7, 0.25, 0.2, 1.0), (0.2, 0.6, 0.3, 1.0),
                  (0.6, 0.5, 0.2, 1.0))  # fmt: skip
        shirt = tuple(shirt) if shirt is not None else shirts[len(self.humanoids) % len(shirts)]
        if len(shirt) != 4 or not all(0.0 <= c <= 1.0 for c in shirt):
            raise ValueError(f"shirt must be an RGBA colour with components in 0–1, got {shirt!r}")
        human = Humanoid(self, body_props, name or f"person {len(self.humanoids) + 1}", x, y,
                         yaw, shirt)  # fmt: skip
        self.humanoids.append(human)
        return human

    def people_touching(self, robot: SimTurtleBot) -> list[Humanoid]:
        """The people whose body the robot touches now (PyBullet's contact points of the
        last step: a collision, for the safety checks of every scenario)."""
        if self._contacts_stale:  # steps skipped at rest: contacts as the bodies are now
            self.p.performCollisionDetection(physicsClientId=self.client)
            self._contacts_stale = False
        touched = {c[2] for c in self.p.getContactPoints(bodyA=robot.body,
                                                         physicsClientId=self.client)}  # fmt: skip
        return [h for h in self.humanoids if touched & h._body_set]

    def remove_humanoid(self, human: Humanoid) -> None:
        """Take a person out of the world (trackers forget them)."""
        self.humanoids.remove(human)
        human._remove()

    def add_box(self, size: tuple[float, float, float], x: float, y: float, z: float | None = None,
                yaw: float = 0.0, rgba: tuple[float, float, float, float] = (0.6, 0.5, 0.4, 1.0)
                ) -> int:  # fmt: skip
        """A static box (m) standing on the ground at (x, y) (or centred at height z);
        returns its PyBullet body id."""
        _check_pose(x, y, yaw)
        if len(size) != 3 or not all(math.isfinite(s) and s > 0 for s in size):
            raise ValueError(f"box size must be three positive lengths, got {size!r}")
        p, cid = self.p, self.client
        half = [0.5 * s for s in size]
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=cid)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=rgba, physicsClientId=cid)
        centre = (x, y, half[2] if z is None else z)
        # a fixed-base multibody, unlike the ground and people: as a rigid body, a rotated
        # box the robot pushes against moved it differently in the 8th digit (the review
        # of 2026-12-22), and boxes are few
        body = p.createMultiBody(0.0, col, vis, centre, p.getQuaternionFromEuler((0, 0, yaw)),
                                 physicsClientId=cid)  # fmt: skip
        self.obstacles.append(body)
        return body

    def add_tracker(
        self,
        robot: SimTurtleBot,
        config: TrackerConfig | None = None,
        camera: CameraSpec | None = None,
        render: bool = True,
    ) -> SkeletonTracker:
        """A skeleton tracker on ``robot``'s depth camera. ``render=True`` also renders
        the depth and segmentation images at every capture (:attr:`SkeletonTracker.image`,
        for observations and pictures); they change nothing the tracker reports, since
        occlusion is decided by ray casts either way (``config.occlusion``)."""
        if robot not in self.robots:
            raise ValueError("the tracker's robot must belong to this world")
        tracker = SkeletonTracker(self, robot, config or TrackerConfig(), camera or CameraSpec(),
                                  render, self.rng())  # fmt: skip
        self.trackers.append(tracker)
        return tracker

    def render_view(self, eye, target, width: int = 480, height: int = 360,
                    fov_deg: float = 50.0) -> np.ndarray:  # fmt: skip
        """An RGB picture (height, width, 3) uint8 of the scene from a third-person camera."""
        p = self.p
        view = p.computeViewMatrix(list(eye), list(target), [0, 0, 1])
        proj = p.computeProjectionMatrixFOV(fov_deg, width / height, 0.05, 30.0)
        if self._ground_hidden:
            p.changeVisualShape(
                self.ground, -1, rgbaColor=(1, 1, 1, 1), physicsClientId=self.client
            )
        try:
            _, _, rgb, _, _ = p.getCameraImage(width, height, view, proj,
                                               renderer=p.ER_TINY_RENDERER,
                                               physicsClientId=self.client)  # fmt: skip
        finally:
            if self._ground_hidden:
                p.changeVisualShape(self.ground, -1, rgbaColor=(1, 1, 1, 0),
                                    physicsClientId=self.client)  # fmt: skip
        return np.reshape(np.asarray(rgb, dtype=np.uint8), (height, width, 4))[:, :, :3].copy()

    # -- lifetime --------------------------------------------------------------------------
    def close(self) -> None:
        """Disconnect the PyBullet client (idempotent)."""
        if getattr(self, "client", -1) >= 0:
            with contextlib.suppress(Exception):
                self.p.disconnect(physicsClientId=self.client)
            self.client = -1

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        with contextlib.suppress(Exception):
            self.close()


def _check_pose(x: float, y: float, yaw: float) -> None:
    for name, value in (("x", x), ("y", y), ("yaw", yaw)):
        if not (isinstance(value, int | float | np.floating) and math.isfinite(value)):
            raise ValueError(f"{name} must be a finite number, got {value!r}")
