"""The simulated TurtleBot: commands, limits, odometry; the World's contract."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gesturebot.interaction import BaseDriver, DriveLimits, VelocityLimiter, wheel_speeds
from gesturebot.sim import OdometryNoise, World
from gesturebot.sim.assets import asset_path
from gesturebot.sim.turtlebot import CONTROL_HZ


@pytest.fixture
def world():
    with World(seed=3) as w:
        yield w


def drive(world, robot, v, omega, seconds):
    """Command (v, ω) every control period for ``seconds``; returns odometry samples."""
    samples = []
    for _ in range(round(seconds * world.physics_hz)):
        robot.command(v, omega)
        world.step()
        samples.append((world.time, robot.odometry(), robot.true_velocity()))
    return samples


# Documented tolerances (docs/simulation.md): once the ramps are done, odometry's velocity
# is within 1 % + 0.005 m/s and 1 % + 0.01 rad/s of the command with ideal odometry, and
# within 2.5 % (three σ of the default wheel-radius error) with the default noise.
@pytest.mark.parametrize("v, omega", [(0.3, 0.0), (0.2, 0.8), (0.0, -1.5), (-0.15, 0.4)])
def test_odometry_tracks_the_commanded_velocity(world, v, omega):
    robot = world.add_turtlebot(odometry_noise=OdometryNoise.ideal())
    samples = drive(world, robot, v, omega, 3.0)
    settled = [o for t, o, _ in samples if t > 2.0]
    assert all(abs(o.v - v) <= 0.01 * abs(v) + 0.005 for o in settled)
    assert all(abs(o.omega - omega) <= 0.01 * abs(omega) + 0.01 for o in settled)


def test_odometry_with_default_noise_stays_within_its_error_model(world):
    robot = world.add_turtlebot()
    samples = drive(world, robot, 0.4, 0.5, 3.0)
    settled = [o for t, o, _ in samples if t > 2.0]
    assert all(abs(o.v - 0.4) <= 0.025 * 0.4 + 0.005 for o in settled)
    assert all(abs(o.omega - 0.5) <= 0.025 * 0.5 + 0.02 for o in settled)


def test_odometry_pose_follows_the_true_pose_on_an_arc(world):
    robot = world.add_turtlebot(x=1.0, y=-0.5, yaw=0.3, odometry_noise=OdometryNoise.ideal())
    drive(world, robot, 0.3, 0.4, 4.0)
    x0, y0, yaw0 = 1.0, -0.5, 0.3
    x, y, yaw = robot.true_pose()
    # the true pose in the odometry frame (which starts at the robot's initial pose)
    c, s = math.cos(-yaw0), math.sin(-yaw0)
    tx, ty = c * (x - x0) - s * (y - y0), s * (x - x0) + c * (y - y0)
    odo = robot.odometry()
    travelled = 0.3 * 4.0
    assert math.hypot(odo.x - tx, odo.y - ty) < 0.01 * travelled + 0.01
    assert abs(math.remainder(odo.theta - (yaw - yaw0), math.tau)) < 0.02


def test_speed_limits_are_respected(world):
    robot = world.add_turtlebot(odometry_noise=OdometryNoise.ideal())
    samples = drive(world, robot, 3.0, 0.0, 2.0)
    assert robot.ramped_command() == pytest.approx((0.7, 0.0))
    assert max(tv[0] for _, _, tv in samples) <= 0.7 * 1.02
    assert samples[-1][1].v == pytest.approx(0.7, abs=0.01)
    samples = drive(world, robot, 0.0, -20.0, 2.5)
    assert robot.ramped_command()[1] == pytest.approx(-math.pi)
    assert min(tv[1] for _, _, tv in samples) >= -math.pi * 1.03


def test_acceleration_limits_are_respected(world):
    limits = DriveLimits()
    robot = world.add_turtlebot(odometry_noise=OdometryNoise.ideal())
    samples = drive(world, robot, 0.7, 0.0, 1.0)
    # from rest, v can rise no faster than max_accel (one control period of slack)
    for t, _, (v_true, _) in samples:
        assert v_true <= limits.max_accel * (t + 1.0 / CONTROL_HZ) + 0.01
    samples = drive(world, robot, 0.0, 0.0, 1.0)  # braking too
    for t, _, (v_true, _) in samples:
        assert v_true >= 0.7 - limits.max_accel * (t - 1.0 + 1.0 / CONTROL_HZ) - 0.02


def test_turn_acceleration_is_limited():
    limiter = VelocityLimiter(DriveLimits())
    _v, w = limiter.step(*limiter.target(0.0, 3.0), dt=0.5)
    assert w == pytest.approx(1.0)  # 2 rad/s² × 0.5 s
    assert limiter.target(5.0, -9.0) == (0.7, -math.pi)


def test_command_timeout_stops_the_base(world):
    robot = world.add_turtlebot(command_timeout=0.5)
    robot.command(0.3, 0.0)
    world.run(3.0)
    assert robot.ramped_command() == (0.0, 0.0)
    assert abs(robot.true_velocity()[0]) < 0.01


def test_stop_brakes_to_a_halt(world):
    robot = world.add_turtlebot()
    robot.command(0.5, 0.5)
    world.run(1.5)
    robot.stop()
    world.run(1.5)
    assert robot.ramped_command() == (0.0, 0.0)
    assert abs(robot.odometry().v) < 0.005 and abs(robot.odometry().omega) < 0.01


def test_bad_commands_are_refused_and_change_nothing(world):
    robot = world.add_turtlebot()
    robot.command(0.2, 0.0)
    for bad in [(math.nan, 0.0), (0.0, math.inf)]:
        with pytest.raises(ValueError, match="finite"):
            robot.command(*bad)
    world.run(1.0)
    assert robot.ramped_command()[0] == pytest.approx(0.2)


def test_the_sim_base_is_a_base_driver(world):
    robot = world.add_turtlebot()
    assert isinstance(robot, BaseDriver)
    with pytest.raises(TypeError):
        BaseDriver()  # abstract: a real robot's adapter must implement it


def test_wheel_speeds_of_a_pure_turn():
    left, right = wheel_speeds(0.0, 1.0, 0.035, 0.23)
    assert left == pytest.approx(-right) and right == pytest.approx(0.115 / 0.035)


@pytest.mark.parametrize("bad", [dict(max_speed=0.0), dict(max_turn_rate=-1.0),
                                 dict(max_accel=math.nan)])  # fmt: skip
def test_drive_limits_refuse_nonsense(bad):
    with pytest.raises(ValueError):
        DriveLimits(**bad)


def test_world_time_is_exact_and_worlds_are_independent():
    with World(seed=1) as a, World(seed=1) as b:
        ra, rb = a.add_turtlebot(), b.add_turtlebot()
        ra.command(0.3, 0.0)
        a.run(1.0)
        b.run(0.5)
        assert a.time == 1.0 and a.steps == 240 and b.time == 0.5
        assert ra.true_pose()[0] > 0.1
        assert abs(rb.true_pose()[0]) < 1e-3  # b's robot was never commanded


def test_same_seed_same_odometry_bit_for_bit():
    def run(seed):
        with World(seed=seed) as w:
            r = w.add_turtlebot()
            drive(w, r, 0.3, 0.6, 1.5)
            o = r.odometry()
            return (o.x, o.y, o.theta, o.v, o.omega, *r.true_pose())

    assert run(5) == run(5)
    assert run(5) != run(6)  # the wheel-radius errors differ


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(seed=-1), "seed"),
        (dict(physics_hz=5.0), "physics_hz"),
        (dict(pose_hz=1000.0), "pose_hz"),
    ],
)
def test_world_refuses_bad_parameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        World(**kwargs)


def test_bad_placements_and_assets_get_clear_errors(world):
    with pytest.raises(ValueError, match="x must be"):
        world.add_turtlebot(x=math.nan)
    with pytest.raises(KeyError, match="turtlebot2"):
        asset_path("turtlebot3")
    with pytest.raises(ValueError, match="box size"):
        world.add_box((0.1, -1.0, 0.2), x=1.0, y=0.0)
    with pytest.raises(ValueError, match="command_timeout"):
        world.add_turtlebot(command_timeout=0.0)
    with pytest.raises(ValueError):
        OdometryNoise(scale_sigma=-0.1)


def test_the_turtlebot_model_has_the_kobuki_dimensions(world):
    robot = world.add_turtlebot()
    p, cid = world.p, world.client
    lo, hi = p.getAABB(robot.body, -1, physicsClientId=cid)  # the Kobuki body
    assert hi[0] - lo[0] == pytest.approx(0.351, abs=0.01)
    cam, rot = robot.camera_pose()
    assert cam[2] == pytest.approx(0.50, abs=0.01)  # the sensor, about 0.5 m up
    np.testing.assert_allclose(rot[:, 0], [1, 0, 0], atol=1e-6)  # looking forward
    mass = sum(p.getDynamicsInfo(robot.body, link, physicsClientId=cid)[0]
               for link in range(-1, p.getNumJoints(robot.body, physicsClientId=cid)))  # fmt: skip
    assert 4.0 < mass < 8.0


def test_contact_with_a_person_is_detected():
    """The collision check every scenario runs: a robot driven into a person touches them."""
    from gesturebot.sim.world import World

    with World(seed=0) as world:
        robot = world.add_turtlebot()
        human = world.add_humanoid(1.75, x=0.9, y=0.0)
        world.run(0.2)
        assert world.people_touching(robot) == []  # 0.9 m apart
        for _ in range(40):  # 0.3 m/s for 4 s: into the person
            robot.command(0.3, 0.0)
            world.run(0.1)
            if world.people_touching(robot):
                break
        assert world.people_touching(robot) == [human]


def test_a_parked_robot_skips_physics_and_a_command_wakes_it():
    """With every robot parked (no command, still), the World skips PyBullet's step: the
    base stays exactly where it is (PyBullet's resting contacts would let it creep), time
    goes on, and the next command moves it as before."""
    from gesturebot.sim.world import World

    with World(seed=0) as world:
        robot = world.add_turtlebot()
        world.run(1.0)  # settles, then parks
        before, pose = world.physics_steps, robot.true_pose()
        world.run(2.0)
        assert world.physics_steps == before and world.steps == 720
        assert robot.true_pose() == pose
        robot.command(0.2, 0.0)
        world.run(1.0)
        assert world.physics_steps >= before + 230
        assert robot.odometry().x > 0.1
    with World(seed=0, skip_at_rest=False) as world:
        world.add_turtlebot()
        world.run(1.0)
        assert world.physics_steps == world.steps == 240


@pytest.mark.parametrize("physics_hz", [120.0, 240.0])
@pytest.mark.parametrize("command", [(0.0, 1.0), (0.5, 0.0), (0.3, 0.8)])
def test_a_base_stopped_after_moving_parks_instead_of_creeping(physics_hz, command):
    """PyBullet's solver does not hold the wheels' zero-velocity motors exactly, so a base
    stopped after a turn crept (about 0.4 mm/s at 240 Hz, 0.9 at 120) and never parked;
    it must park within the braking ramp and a settle, and then not move at all."""
    from gesturebot.sim.world import World

    with World(seed=1, physics_hz=physics_hz) as world:
        robot = world.add_turtlebot()
        robot.command(*command)
        world.run(2.0)
        robot.command(0.0, 0.0)
        world.run(1.5)  # measured: parked 0.65–1.1 s after the stop (the ramp, then a settle)
        before, pose = world.physics_steps, robot.true_pose()
        world.run(30.0)
        assert world.physics_steps == before and robot.true_pose() == pose


def test_a_base_that_never_moved_parks_as_the_recorded_sessions_were_made(monkeypatch):
    """The dry runs' recorded sessions (sweeps, evaluate, GestureRecognition-v0's takes;
    caches on users' disks) were made when one set of thresholds, the settling ones, held
    for every base: the looser ones for a base that has moved must not change how a base
    that never moves settles and parks, or every recording moves."""
    from gesturebot.sim import turtlebot
    from gesturebot.sim.world import World

    def settle():
        with World(seed=1) as world:
            robot = world.add_turtlebot()
            world.run(2.0)
            return world.physics_steps, robot.true_pose()

    now = settle()
    monkeypatch.setattr(turtlebot, "_STILL_SPEED", turtlebot._SETTLING_SPEED)
    monkeypatch.setattr(turtlebot, "_STILL_WHEEL", turtlebot._SETTLING_WHEEL)
    assert settle() == now  # bit for bit
    assert now[0] < 2.0 * 240  # and it did park


def test_a_person_walking_into_a_parked_robot_is_still_a_contact():
    from gesturebot.sim.world import World

    with World(seed=0) as world:
        robot = world.add_turtlebot()
        human = world.add_humanoid(1.75, x=1.5, y=0.0)
        world.run(1.0)
        parked = world.physics_steps
        assert world.people_touching(robot) == []
        human.place(0.15, 0.0, math.pi)  # into the base
        world.run(0.1)
        assert world.physics_steps == parked  # still parked: the step was skipped
        assert world.people_touching(robot) == [human]


def _scene(world_kwargs, advance):
    """A scripted scene — two robots (one with a command timeout), a person performing,
    a tracker — driven through ``advance(world, seconds)``; returns everything it can
    observe, bit for bit."""
    from gesturebot.sim.users import SimUser
    from gesturebot.sim.world import World

    out = []
    with World(seed=3, **world_kwargs) as world:
        robot = world.add_turtlebot()
        other = world.add_turtlebot(x=-1.0, y=1.0, command_timeout=0.25)
        human = world.add_humanoid(1.7, x=1.8)
        tracker = world.add_tracker(robot)
        world.run(0.0125)  # a second tracker whose captures fall off the pose ticks
        trackers = [tracker, world.add_tracker(other)]
        perf = SimUser().perform("wave", np.random.default_rng(0))
        human.script = perf.script(world.time)
        # the first robot settling while the other moves, both settling and parked,
        # moving, stopping, odd lengths, a command that times out
        plan = [
            (None, (0.3, 0.0), 0.2), (None, (0.3, 0.0), 0.2), (None, None, 0.61),
            (None, None, 0.5), ((0.3, 0.4), None, 0.55),
            ((0.0, 0.0), None, 0.7), (None, None, 1.0), ((0.0, -1.0), (0.2, 0.0), 0.37),
            (None, None, 0.9), ((0.1, 0.0), None, 0.013), ((0.0, 0.0), (0.0, 0.0), 1.3),
        ]  # fmt: skip
        for cmd, cmd_other, seconds in plan:
            if cmd is not None:
                robot.command(*cmd)
            if cmd_other is not None:
                other.command(*cmd_other)
            advance(world, seconds)
            out.append((world.steps, world.physics_steps, robot.true_pose(), other.true_pose(),
                        robot.odometry(), other.odometry(), human.joint_positions().tobytes(),
                        [(f.stamp, f.user_id, f.positions.tobytes(), f.confidence.tobytes())
                         for t in trackers for f in t.poll()],
                        [h.name for h in world.people_touching(robot)]))  # fmt: skip
    return out


@pytest.mark.parametrize("world_kwargs", [{}, {"skip_at_rest": False}, {"physics_hz": 150.0}])
def test_running_the_world_is_bit_for_bit_stepping_it(world_kwargs):
    """World.run takes the steps in which nothing is due in a tight loop; what it gives
    must be exactly what as many World.step calls give: poses, odometry, the person, the
    tracker's frames, the physics steps taken and skipped."""

    def by_steps(world, seconds):
        for _ in range(round(seconds * world.physics_hz)):
            world.step()

    def by_run(world, seconds):
        world.run(seconds)

    stepped = _scene(world_kwargs, by_steps)
    ran = _scene(world_kwargs, by_run)
    assert ran == stepped
    if not world_kwargs:  # the plan parks the robots: some steps were skipped
        assert stepped[-1][1] < stepped[-1][0]
