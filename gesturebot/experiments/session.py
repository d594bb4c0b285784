"""One simulated user's session: a world, the robot's loop, and the person's protocol.

:class:`UserSession` builds a :class:`~gesturebot.sim.World` with the robot, the user (and
any bystanders) and the tracker, and an :class:`~gesturebot.interaction.loop.InteractionLoop`
— the robot's loop, with the simulated TurtleBot as its base — fed with the tracker's frames
at 30 Hz. :meth:`UserSession.act` is the person: hold a pose, perform a gesture, wait
until the robot is done. :func:`run_user` runs the scenario's protocol for one user
(teaching, then commands, then everyday motions) and scores each command
(:func:`~gesturebot.experiments.outcomes.outcome`).
"""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np

from ..interaction.controller import ControllerConfig, Event
from ..interaction.loop import InteractionLoop, LoopConfig
from ..recognition import Recognizer
from ..sim.camera import CameraSpec, DepthNoise
from ..sim.tracker import TRACKER_ERRORS, TrackerConfig
from ..sim.users import SimUser, sequence
from .outcomes import outcome
from .results import CommandResult
from .scenario import Scenario

__all__ = [
    "UserSession",
    "everyday_motions",
    "plan_actions",
    "run_user",
    "scenario_loop",
    "scenario_recognizer",
    "score_events",
]

_LONGEST_BEHAVIOUR = 120.0  # s: a person waits no longer for the robot to finish


def scenario_recognizer(sc: Scenario, clock, **changes) -> Recognizer:
    """The recogniser of a scenario's ``recognizer`` section (``changes`` on top, e.g. a
    sweep's variant), with every gesture's best cost kept (``exact_costs``) and the
    session's ``clock``."""
    r = sc["recognizer"]
    settings = {"band": r["band"], "max_examples": r["max_examples"], "rule": r["rule"],
                "rule_params": r["rule_params"], "features": r["features"],
                "count_correction": float(r["count_correction"]),
                "learn_margin": r["learn_margin"], **changes}  # fmt: skip
    return Recognizer(**settings, exact_costs=True, clock=clock)


def scenario_loop(sc: Scenario, recognizer, driver, ask, log=None) -> InteractionLoop:
    """The robot's loop as a scenario sets it up (``world.behaviours``, ``loop.*``),
    offering the behaviours its taught gestures mean."""
    p = sc["protocol"]
    behaviours = sorted({p["behaviour_of"].get(g, g) for g in p["teach"]})
    return InteractionLoop(
        recognizer,
        driver,
        ask=ask,
        behaviours=behaviours,
        config=LoopConfig(
            behaviours=sc["world"]["behaviours"],
            watch_turning=sc["loop"]["watch_turning"],
            recentre=sc["loop"]["recentre"],
            controller=ControllerConfig(features=recognizer.features),
        ),
        log=log,
    )


class UserSession:
    """One user's world and loop."""

    def __init__(self, scenario: Scenario, user: SimUser, index: int, events_log) -> None:
        from ..sim.world import World

        sc = scenario
        self.sc, self.user, self.index = sc, user, index
        seed = sc.seed * 100_003 + index
        self.rng = np.random.default_rng(np.random.SeedSequence([sc.seed, index, 6]))
        w = sc["world"]
        self.world = World(seed=seed, physics_hz=w["physics_hz"])
        self.robot = self.world.add_turtlebot()
        u = sc["users"]
        yaw = math.pi + math.radians(u["heading_deg"])
        self.human = self.world.add_humanoid(user.height, x=u["distance"], y=u["lateral"], yaw=yaw)
        self.home = (u["distance"], u["lateral"], yaw)
        self.bystanders: list[dict] = []
        self._own_ids: set[int] = set()  # the tracker ids the user has had
        for b in range(sc["bystanders"]["count"]):
            self._bystander(b)
        t = sc["tracker"]
        config = TrackerConfig(
            calibration_delay=t["calibration_delay"],
            noise=DepthNoise(enabled=t["noise"]),
            rotation_loss=t["rotation_loss"],
            occlusion=w["render"],
            errors=TRACKER_ERRORS[t["errors"]](),
        )
        if not t["noise"]:  # ideal joints: no tracker noise, no smoothing
            config = replace(config, joint_noise=None, smoothing=0.0)
        camera = CameraSpec(width=w["camera_width"], height=w["camera_height"])
        # occlusion (world.render) is ray casts: no image is drawn unless a log asks for one
        self.tracker = self.world.add_tracker(self.robot, config, camera, render=False)
        self.recognizer = scenario_recognizer(sc, clock=lambda: self.world.time)
        p = sc["protocol"]
        self.behaviour_of = {g: p["behaviour_of"].get(g, g) for g in p["teach"]}
        self.answer: str | None = None
        # the robot's loop, as on the robot: the tracker is its source, the simulated base
        # its driver; it notices a lost user from frames stopping, runs behaviours under
        # the watchdog and the path guard, and re-centres its user after each one
        self.loop = scenario_loop(sc, self.recognizer, self.robot, lambda options: self.answer,
                                  events_log)  # fmt: skip
        self.controller = self.loop.controller
        self.events: list[Event] = []
        self._glitch = None
        self.lost = 0  # times the loop noticed this user's frames stop
        self.reacquired = 0  # times their frames came back after that
        self.collisions = 0
        self._lost_pending = False
        self.record: list | None = None  # a list: every frame handed to the loop is added
        self.viz = None  # a RerunLog: the session is logged for rerun's viewer
        # what a sweep needs to replay the session exactly (filled while ``record`` is set):
        # per loop tick its time and how many frames it was handed, per frame whether it
        # was the user's (not a bystander's), and per act its ticks and scripted segment
        self.ticks: list[float] = []
        self.tick_frames: list[int] = []
        self.mine: list[bool] = []
        self.acts: list[dict] = []

    @property
    def path_stops(self) -> int:
        """Behaviours the path guard stopped."""
        return self.loop.path_stops

    def _bystander(self, b: int) -> None:
        """A person walking back and forth across the view ``bystanders.distance`` m away;
        :meth:`bystander_act` stops them for a command of their own."""
        from ..sim.users import Population

        sc = self.sc["bystanders"]
        rng = np.random.default_rng(np.random.SeedSequence([self.sc.seed, self.index, 7, b]))
        h = float(rng.uniform(1.5, 1.9))
        person = self.world.add_humanoid(h, x=sc["distance"], y=-1.0 + 2.0 * b, yaw=math.pi / 2)
        speed, span, phase = float(rng.uniform(0.3, 0.6)), 1.6, float(rng.uniform(0, 6.28))
        x0 = sc["distance"]
        # the bystander's own way of gesturing: one person of the scenario's population
        # (drawn from their own seed, so the user's draws are not disturbed)
        preset = self.sc["users"]["preset"]
        who = Population(preset, seed=self.sc.seed * 1000 + self.index * 10 + b + 1).draw(1)[0]
        by = {"human": person, "rng": rng, "paused": 0.0, "user": replace(who, height=h)}

        def walk(t: float) -> dict:
            t = t - by["paused"]  # the walk goes on from where an act stopped it
            s = math.sin(speed * t / span * 2 + phase)
            y = span * s
            heading = math.pi / 2 if math.cos(speed * t / span * 2 + phase) > 0 else -math.pi / 2
            swing = 0.4 * math.sin(4.0 * t)
            return {
                "base": (x0, y, heading),
                "left_hip_flexion": max(swing, -0.5),
                "right_hip_flexion": max(-swing, -0.5),
                "left_shoulder_flexion": -0.5 * swing,
                "right_shoulder_flexion": 0.5 * swing,
            }

        by["walk"] = walk
        person.script = walk
        self.bystanders.append(by)

    def bystander_act(self, gesture: str, user_act: tuple | None = None) -> tuple[list, list]:
        """The first bystander stops where they are, turns to the robot, holds the attention
        pose and performs ``gesture``, then walks on. ``user_act``: (pose, gesture,
        training, expected) of the user's :meth:`act` made at the same time (a second
        person gesturing); otherwise the user stands at rest meanwhile. Returns (the
        user's events, the bystander's events): the loop's events split by whose
        interaction they belong to (events of no one go with the user's)."""
        by = self.bystanders[0]
        person, who = by["human"], by["user"]
        t0 = self.world.time
        first = len(self.ticks)
        x, y, _ = by["walk"](t0)["base"]
        facing = math.atan2(-y, -x)  # toward the robot's start
        perf = sequence(who, [("pose", "attention", who.hold("attention", by["rng"])),
                              ("gesture", gesture, False)], by["rng"])  # fmt: skip
        play = perf.script(t0, (x, y, facing))

        def acting(t: float) -> dict:
            angles = play(t)
            angles.setdefault("base", (x, y, facing))
            return angles

        person.script = acting
        events = self.act(*user_act) if user_act is not None else self._step(perf.duration)
        rest = t0 + perf.duration - self.world.time
        if rest > 0:
            events += self._step(rest)
        waited = 0.0  # the robot decides, and runs any behaviour it was given
        while not self.loop.idle and waited < _LONGEST_BEHAVIOUR:
            events += self._step(0.2)
            waited += 0.2
        by["paused"] += self.world.time - t0
        person.script = by["walk"]

        if self.record is not None:
            self.acts.append({"pose": "attention", "gesture": gesture, "training": False,
                              "expected": None, "answer": None, "ticks": [first, len(self.ticks)],
                              "segment": [t0 + perf.segment[0], t0 + perf.segment[1]],
                              "bystander": True})  # fmt: skip
        return self.own(events), person_events(events, self._own_ids, bystander=True)

    def own(self, events: list[Event]) -> list[Event]:
        """The events of ``events`` that are the user's (or nobody's in particular): what
        the user's act is scored on (a sweep's replay splits events the same way)."""
        return person_events(events, self._own_ids, bystander=False)

    # -- the loop -------------------------------------------------------------------------
    def _step(self, seconds: float) -> list[Event]:
        """Advance the world at the tracker's 30 Hz, handing the robot's loop every frame
        the tracker reported (bystanders' too) at each tick."""
        out: list[Event] = []
        end = self.world.time + seconds
        while self.world.time < end - 1e-9:
            if not self.loop.busy:
                self._sway()
            self.world.run(1.0 / 30.0)
            self.collisions += bool(self.world.people_touching(self.robot))
            frames = []
            for f in self.tracker.poll():
                if self.tracker.owner(f.user_id) is self.human:
                    self._own_ids.add(f.user_id)
                    if self._lost_pending:
                        self.reacquired += 1
                        self._lost_pending = False
                    f = self._glitched(f)
                frames.append(f)
            if self.record is not None:
                self.record += frames
                self.ticks.append(self.world.time)
                self.tick_frames.append(len(frames))
                self.mine += [self.tracker.owner(f.user_id) is self.human for f in frames]
            step = self.loop.step(self.world.time, frames)
            if self.viz is not None:
                self._log(frames, step)
            out += step
            for uid in self.loop.lost_in_step:  # measured against the simulator's truth
                if self.tracker.owner(uid) is self.human:
                    self.lost += 1
                    self._lost_pending = True
        self.events += out
        return out

    def _log(self, frames: list, events: list[Event]) -> None:
        """One tick into the rerun log: skeletons (world frame), pose, depth, events."""
        v, t = self.viz, self.world.time
        v.set_time(t)
        v.skeletons(frames, self.robot.camera_pose())
        v.robot(t, *self.robot.true_pose())
        if v.depth_due(t):
            v.depth(t, self.tracker.render_image().depth)
        v.events(events)

    def _sway(self) -> None:
        """While users act, the robot sways (scenario keys ``world.sway_*``): its heading
        ± ``sway_deg`` and a drive back and forth at up to ``sway_speed``, one cycle per
        ``sway_period`` s — so recognition happens while the robot turns and drives."""
        w = self.sc["world"]
        if w["sway_deg"] <= 0 and w["sway_speed"] <= 0:
            return
        phase = 2.0 * math.pi * self.world.time / w["sway_period"]
        rate = 2.0 * math.pi / w["sway_period"]
        omega = math.radians(w["sway_deg"]) * rate * math.cos(phase)
        self.robot.command(w["sway_speed"] * math.sin(phase), omega)

    def _glitched(self, f):
        """The frame with the current take's tracking glitch applied, if it falls in it."""
        if self._glitch is None:
            return f
        start, g = self._glitch
        from ..sim.takes import apply_glitch

        return apply_glitch([f], g, start)[0]

    def wait_tracked(self, limit: float = 20.0) -> bool:
        """The person waits (up to ``limit`` s) until the robot has them in view — what a
        person sees by the robot facing them; the simulator reads it from the tracker."""
        waited = 0.0
        while self.tracker.state_of(self.human).state != "tracked" and waited < limit:
            self._step(0.2)
            waited += 0.2
        return self.tracker.state_of(self.human).state == "tracked"

    def act(self, pose: str | None, gesture: str, training: bool,
            expected: str | None = None) -> list[Event]:  # fmt: skip
        """Hold ``pose`` (T-pose or attention; None: just stand at rest), then perform
        ``gesture``; returns the events until the loop is idle again (the controller
        waiting, any behaviour and the re-centring after it over). ``expected``: the
        behaviour the act means (kept with the act while the session is recorded)."""
        self._glitch = None
        first_tick = len(self.ticks)
        self.wait_tracked()
        hold = self.user.hold(pose or "idle", self.rng)
        steps = [("pose", pose, hold)] if pose else [("pose", "idle", hold)]
        perf = sequence(self.user, [*steps, ("gesture", gesture, training)], self.rng)
        start = self.world.time
        self._glitch = None if perf.glitch is None else (start, perf.glitch)
        self.human.script = perf.script(start, self.human.pose())
        events = self._step(perf.duration)
        self.human.script = None
        extra = waited = 0.0
        # the person waits up to 4 s for the robot to decide, and for any behaviour
        while not self.loop.idle and extra < 4.0 and waited < _LONGEST_BEHAVIOUR:
            events += self._step(0.2)
            waited += 0.2
            extra += 0.0 if self.loop.busy else 0.2
        self._glitch = None
        if self.record is not None:
            segment = [start + perf.segment[0], start + perf.segment[1]]
            self.acts.append({"pose": pose, "gesture": gesture, "training": training,
                              "expected": expected, "answer": self.answer,
                              "ticks": [first_tick, len(self.ticks)],
                              "segment": segment})  # fmt: skip
        return events


def person_events(events: list[Event], users: set[int], bystander: bool) -> list[Event]:
    """The events of ``events`` that belong to the user (tracker ids ``users``; events of
    nobody in particular too) or, with ``bystander``, to anyone else: how the study and a
    sweep's replay both split a scene with several people."""
    if bystander:
        return [e for e in events if e.user is not None and e.user not in users]
    return [e for e in events if e.user is None or e.user in users]


def score_events(
    events: list[Event], expected: str | None
) -> tuple[str, str | None, float | None, dict[str, float], str | None]:
    """(outcome, label recognised, its cost, all costs, why nothing ran) of one command:
    scored on the behaviour that ran (:func:`~gesturebot.experiments.outcomes.outcome`)."""
    ran = next((e.label for e in events if e.kind == "behaviour_started"), None)
    rec = [e for e in events if e.kind in ("recognised", "rejected")]
    if rec:
        e = rec[-1]
        costs = e.costs or {}
        label = e.label if e.kind == "recognised" else None
        why = None if ran is not None else ("rejected" if label is None else "not run")
        return outcome(expected, ran), label, e.cost, costs, why
    why = next(
        (
            e.reason or e.kind
            for e in reversed(events)
            if e.kind in ("refused", "timeout", "user_lost")
        ),
        "no recording",
    )
    return outcome(expected, ran), None, None, {}, why


def everyday_motions(protocol: dict, rng: np.random.Generator) -> list[str]:
    """The ``protocol.everyday_each`` everyday motions one user makes, in order: drawn from
    ``protocol.everyday`` as evenly as possible (each motion ⌊k/n⌋ or ⌈k/n⌉ times for k
    motions from a list of n), in a random order."""
    k, motions = protocol["everyday_each"], list(protocol["everyday"])
    if k == 0 or not motions:
        return []
    rounds, rest = divmod(k, len(motions))
    out = motions * rounds + [motions[i] for i in rng.permutation(len(motions))[:rest]]
    return [out[i] for i in rng.permutation(len(out))]


def plan_actions(protocol: dict, behaviour_of: dict[str, str],
                 rng: np.random.Generator) -> list[tuple[str, str | None]]:  # fmt: skip
    """A user's acts after teaching: (gesture or motion, the behaviour it means, None for
    an everyday motion). The commands (``commands_each`` of every taught gesture, shuffled
    or blocked by ``order``), then the everyday motions (:func:`everyday_motions`) — or
    with ``everyday_mixed``, all of them shuffled together."""
    p = protocol
    order = [g for g in p["teach"] for _ in range(p["commands_each"])]
    if p["order"] == "shuffled":
        rng.shuffle(order)
    actions = [(g, behaviour_of[g]) for g in order] + [(g, None) for g in everyday_motions(p, rng)]
    if p["everyday_mixed"]:
        actions = [actions[i] for i in rng.permutation(len(actions))]
    return actions


def run_user(scenario: Scenario, user: SimUser, u: int, record: list | None = None,
             rerun: tuple[str, str, float] | None = None) -> dict:  # fmt: skip
    """One user's whole session (runs in a worker process); returns plain values.
    ``record``: a list that receives every frame handed to the robot's loop; the result
    then also holds what replaying the session needs (``ticks``, ``tick_frames``,
    ``mine``, ``acts``: see :mod:`gesturebot.experiments.takesets`). ``rerun``: (an
    ``.rrd`` path, the study's recording id, depth images per second): the session is
    logged there for rerun's viewer (:mod:`gesturebot.rerunlog`), under ``user_<u+1>``."""
    import io

    log = io.StringIO()
    sc = scenario
    p = sc["protocol"]
    s = UserSession(sc, user, u, log)
    s.record = record
    if rerun is not None:
        from ..rerunlog import RerunLog

        s.viz = RerunLog(rerun[0], prefix=f"user_{u + 1:02d}", recording_id=rerun[1],
                         depth_hz=rerun[2])  # fmt: skip
    log.write(json.dumps({"kind": "user", "user": u + 1, "height": user.height}) + "\n")
    taught = []
    for g in p["teach"]:
        s.answer = s.behaviour_of[g]
        # a person sees whether the robot asked for the behaviour; if it did not (the
        # demonstration was refused or never recorded), they demonstrate again
        for _ in range(p["teach_attempts"]):
            ev = s.own(s.act("t_pose", g, training=True, expected=s.behaviour_of[g]))
            if any(e.kind == "labelled" for e in ev):
                taught.append(g)
                break
    actions = plan_actions(p, s.behaviour_of, s.rng)
    by = sc["bystanders"]
    # the bystanders' acts: where among the user's acts (their own generator, so the
    # user's draws are those of the same scenario without them) and what they perform
    brng = np.random.default_rng(np.random.SeedSequence([sc.seed, u, 8]))
    slots = [k for k, (_, e) in enumerate(actions) if e is not None] if by["with_user"] else []
    if not by["acts"]:
        where = np.zeros(0, dtype=int)
    elif by["with_user"]:  # each alongside a different command
        where = brng.choice(slots, min(by["acts"], len(slots)), replace=False)
    else:  # before the k-th act (len(actions): after the last)
        where = brng.integers(0, len(actions) + 1, by["acts"])
    pool = list(by["gestures"] or p["teach"])
    plan = {int(k): [] for k in where}
    for k in sorted(int(k) for k in where):
        plan[k].append(pool[int(brng.integers(len(pool)))])
    commands, everyday_s = [], 0.0

    def bystander(k: int, g: str, events: list[Event]) -> None:
        outcome_, label, cost, costs, why = score_events(events, None)
        commands.append(CommandResult(u + 1, k, g, None, outcome_, label, cost, costs, 0,
                                      s.world.time, why, bystander=True))  # fmt: skip

    for k, (g, expected) in enumerate(actions, start=1):
        alongside = plan.get(k - 1, []) if by["with_user"] else []
        for bg in [] if by["with_user"] else plan.get(k - 1, []):
            bystander(k, bg, s.bystander_act(bg)[1])
        before = len(s.recognizer.examples(expected)) if expected in s.recognizer else 0
        t0 = s.world.time
        armed = expected is not None or p["everyday_armed"]
        act = ("attention" if armed else None, g, False, expected)
        theirs = None
        if alongside:  # a second person gestures at the same time as this command
            ev, theirs = s.bystander_act(alongside[0], act)
        else:
            ev = s.own(s.act(*act))
        if expected is None:
            everyday_s += s.world.time - t0
        outcome, label, cost, costs, why = score_events(ev, expected)
        commands.append(
            CommandResult(
                u + 1, k, g, expected, outcome, label, cost, costs, before, s.world.time, why
            )
        )
        if theirs is not None:  # (after the user's: the order their acts are recorded in)
            bystander(k, alongside[0], theirs)
    for bg in [] if by["with_user"] else plan.get(len(actions), []):
        bystander(len(actions) + 1, bg, s.bystander_act(bg)[1])
    out = {
        "commands": commands,
        "taught": taught,
        "lost": s.lost,
        "reacquired": s.reacquired,
        "collisions": s.collisions,
        "path_stops": s.path_stops,
        "everyday_seconds": everyday_s,
        "simulated": s.world.time,
        "log": log.getvalue(),
    }
    if record is not None:
        out.update(ticks=s.ticks, tick_frames=s.tick_frames, mine=s.mine, acts=s.acts)
    if s.viz is not None:
        s.viz.close()
    s.world.close()
    return out
