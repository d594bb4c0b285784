"""The sessions a sweep replays: each user of a population recorded once through the
simulated study, then replayed through the robot's loop under any recogniser.

:func:`record_session` runs one user's whole session of a scenario exactly as
``gesturebot run`` does (:func:`~gesturebot.experiments.session.run_user`: the world, the
tracker, the protocol, the robot's :class:`~gesturebot.interaction.loop.InteractionLoop`
with the scenario's recogniser) but as a *dry run* (``world.behaviours: false``: the base
never moves, so what the camera sees does not depend on what the recogniser decides), and
keeps what the loop was handed: every frame (bystanders' too), the time of every loop tick
and which frames it got, and per act (a demonstration, a command, an everyday motion) its
ticks, the behaviour it means, what the person answers if asked, and the segment the
simulated person actually performed (:class:`Act`).

:func:`replay_session` hands those frames, tick by tick, to a fresh loop with another
recogniser — the controller's pose detectors and recorder cut every segment, as on the
robot — and scores each act as the study does. Replayed with the recogniser it was recorded
with, a session gives the study's outcomes act for act (``tests/test_sweep.py``).
:func:`scripted_session` is the diagnostic the sweep used until 2026-12-17: each act cut at
its scripted, performed segment instead (no pose detectors, no controller).

Sessions are kept between sweeps in a cache of numpy ``.npz`` files (no pickle), one per
user, keyed by everything that shapes the recording.
"""

from __future__ import annotations

import copy
import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..sensing.skeleton import SkeletonFrame
from ..sim.takes import Take
from .outcomes import outcome

__all__ = ["Act", "SessionTake", "population_choice", "population_scenario", "record_session",
           "replay_session", "scripted_session"]  # fmt: skip

_CACHE_VERSION = 6  # 6: the tracker fitted to real sensors (2026-12-25); 5: whole sessions through
# the one loop (takes cut by the detectors)


@dataclass(frozen=True)
class Act:
    """One thing a simulated user did before the robot.

    ``pose``: held first (``"t_pose"``, ``"attention"``, or None: at rest); ``gesture``:
    the gesture or everyday motion made; ``training``: a demonstration; ``expected``: the
    behaviour it means (a demonstration: the one it teaches), None for an everyday motion;
    ``answer``: what the person answers if the robot asks for a behaviour; ``ticks``: the
    loop ticks of the act, [first, end); ``segment``: (start, end) s of the motion the
    person actually performed, on the session's clock; ``bystander``: the act is a
    bystander's command (a negative; it may overlap one of the user's acts).
    """

    pose: str | None
    gesture: str
    training: bool
    expected: str | None
    answer: str | None
    ticks: tuple[int, int]
    segment: tuple[float, float]
    bystander: bool = False

    @property
    def kind(self) -> str:
        """``"teach"``, ``"command"``, ``"everyday"`` or ``"bystander"``."""
        if self.bystander:
            return "bystander"
        return "teach" if self.training else ("command" if self.expected else "everyday")


@dataclass
class SessionTake:
    """One user's recorded session: what the robot's loop was handed, and the acts.

    ``frames``: every frame handed to the loop, in order; ``mine``: (F,) bool, which were
    the user's (not a bystander's); ``ticks``: (T,) s, the time of each loop tick;
    ``tick_frames``: (T,) int, how many of the frames each tick was handed.
    """

    preset: str
    seed: int
    user: int
    frames: list[SkeletonFrame]
    mine: np.ndarray
    ticks: np.ndarray
    tick_frames: np.ndarray
    acts: list[Act] = field(default_factory=list)

    def steps(self):
        """(time, frames) of every loop tick, in order."""
        k = 0
        for t, n in zip(self.ticks.tolist(), self.tick_frames.tolist(), strict=True):
            yield t, self.frames[k : k + n]
            k += n

    def arrays(self) -> dict[str, np.ndarray]:
        """The session as arrays (see :meth:`from_arrays`)."""
        frames = Take("session", self.frames).arrays() if self.frames else {}
        acts = [{"pose": a.pose, "gesture": a.gesture, "training": a.training,
                 "expected": a.expected, "answer": a.answer, "ticks": list(a.ticks),
                 "segment": list(a.segment), "bystander": a.bystander}
                for a in self.acts]  # fmt: skip
        head = {"preset": self.preset, "seed": self.seed, "user": self.user, "acts": acts}
        return {**{f"frame_{k}": v for k, v in frames.items()}, "mine": self.mine,
                "ticks": self.ticks, "tick_frames": self.tick_frames,
                "head": np.array(json.dumps(head))}  # fmt: skip

    @classmethod
    def from_arrays(cls, arrays) -> SessionTake:
        head = json.loads(str(arrays["head"]))
        names = ("stamps", "users", "positions", "confidence", "segment")
        if f"frame_{names[0]}" in arrays:
            frames = Take.from_arrays("session", {n: arrays[f"frame_{n}"] for n in names}).frames
        else:
            frames = []
        acts = [Act(a["pose"], a["gesture"], bool(a["training"]), a["expected"], a["answer"],
                    (int(a["ticks"][0]), int(a["ticks"][1])),
                    (float(a["segment"][0]), float(a["segment"][1])),
                    bool(a.get("bystander", False)))
                for a in head["acts"]]  # fmt: skip
        take = cls(head["preset"], int(head["seed"]), int(head["user"]), frames,
                   np.asarray(arrays["mine"], dtype=bool),
                   np.asarray(arrays["ticks"], dtype=np.float64),
                   np.asarray(arrays["tick_frames"], dtype=np.int64), acts)  # fmt: skip
        if len(take.mine) != len(frames) or int(take.tick_frames.sum()) != len(frames):
            raise ValueError("a session whose frames and ticks do not add up")
        return take


def population_choice(scenario, presets: str | None, seeds: str | None
                      ) -> tuple[list[str], list[int]]:  # fmt: skip
    """The populations a command line names: ``presets`` and ``seeds`` comma-separated
    (``--preset``, ``--seeds``; None: the scenario's own), checked — known presets, integer
    seeds ≥ 0, none named twice (the same people twice would be merged into one).
    ValueError naming the flag otherwise."""
    from ..sim.users import PRESETS

    names = presets.split(",") if presets else [scenario["users"]["preset"]]
    unknown = [p for p in names if p not in PRESETS]
    if unknown:
        raise ValueError(f"--preset: unknown preset {unknown[0]!r}; known: {', '.join(PRESETS)}")
    try:
        numbers = [int(s) for s in seeds.split(",")] if seeds else [scenario.seed]
        if any(s < 0 for s in numbers):
            raise ValueError
    except ValueError:
        raise ValueError(f"--seeds: integers ≥ 0 such as 0,1, got {seeds!r}") from None
    for flag, values in (("--seeds", numbers), ("--preset", names)):
        if len(set(values)) != len(values):
            raise ValueError(f"{flag}: {', '.join(map(str, values))} names one twice")
    return names, numbers


def population_scenario(scenario, preset: str, seed: int, users: int | None = None):
    """``scenario`` for one population: its users drawn from ``preset`` with ``seed``
    (``users`` of them, default the scenario's count), as a dry run (the base does not
    move; see the module docstring)."""
    from .scenario import Scenario

    values = copy.deepcopy(scenario.values)
    values[""]["seed"] = int(seed)
    values["users"]["preset"] = preset
    if users is not None:
        values["users"]["count"] = int(users)
    values["world"]["behaviours"] = False
    return Scenario(scenario.path, values)


def _cache_key(scenario, user: int) -> str:
    values = {s: v for s, v in scenario.values.items()}
    values[""] = {k: v for k, v in values[""].items() if k == "seed"}
    # a setting added later keys as before at its default (the sessions are the same)
    values["recognizer"] = {k: v for k, v in values["recognizer"].items()
                            if not (k == "count_correction" and v == 0)
                            and not (k == "learn_margin" and v is None)}  # fmt: skip
    text = json.dumps({"values": values, "user": user, "version": _CACHE_VERSION},
                      sort_keys=True, default=str)  # fmt: skip
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def cache_path(scenario, user: int, cache: str | os.PathLike[str]) -> Path:
    """Where :func:`record_session` keeps user ``user`` of a population scenario."""
    u = scenario["users"]
    return Path(cache) / (f"session-{u['preset']}-{scenario.seed}-u{user}-"
                          f"{_cache_key(scenario, user)}.npz")  # fmt: skip


def record_session(scenario, user: int, cache: str | os.PathLike[str] | None = None
                   ) -> SessionTake:  # fmt: skip
    """Record user index ``user`` of a population scenario (:func:`population_scenario`)
    through the simulated study (see the module docstring). Deterministic for its
    arguments; with ``cache`` (a folder) an earlier recording of the same session is read
    back instead (a damaged file is recorded again and replaced)."""
    from ..sim.users import Population
    from .session import run_user

    path = None if cache is None else cache_path(scenario, user, cache)
    if path is not None and path.exists():
        try:
            return load_session(path)
        except (OSError, ValueError, KeyError):
            pass
    u = scenario["users"]
    person = Population(u["preset"], scenario.seed, dict(u["overrides"])).draw(user + 1)[user]
    frames: list[SkeletonFrame] = []
    out = run_user(scenario, person, user, record=frames)
    acts = [Act(a["pose"], a["gesture"], a["training"], a["expected"], a["answer"],
                tuple(a["ticks"]), tuple(a["segment"]), bool(a.get("bystander", False)))
            for a in out["acts"]]  # fmt: skip
    take = SessionTake(u["preset"], scenario.seed, user, frames,
                       np.array(out["mine"], dtype=bool), np.array(out["ticks"], dtype=np.float64),
                       np.array(out["tick_frames"], dtype=np.int64), acts)  # fmt: skip
    if path is not None:
        save_session(path, take)
    return take


def save_session(path: str | os.PathLike[str], take: SessionTake) -> None:
    """Write ``take`` to ``path`` (``.npz``) atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, **take.arrays())
    os.replace(tmp, path)


def load_session(path: str | os.PathLike[str]) -> SessionTake:
    """The session :func:`save_session` wrote. A missing file raises
    ``FileNotFoundError``; a damaged one (or any other file) ``ValueError``."""
    import zipfile

    try:
        with np.load(path, allow_pickle=False) as z:
            return SessionTake.from_arrays({k: z[k] for k in z.files})
    except FileNotFoundError:
        raise
    except (OSError, ValueError, EOFError, KeyError, TypeError, zipfile.BadZipFile) as exc:
        raise ValueError(f"{path}: not a recorded session ({exc})") from None


# -- replaying --------------------------------------------------------------------------------
def _result(act: Act, events, index: int) -> dict:
    """One act's outcome, scored as the study scores it."""
    from .session import score_events

    if act.training:
        labelled = [e for e in events if e.kind == "labelled"]
        return {"act": index, "kind": "teach", "gesture": act.gesture,
                "expected": act.expected, "taught": bool(labelled)}  # fmt: skip
    result, label, cost, _costs, why = score_events(events, act.expected)
    learned = next((bool(e.learned) for e in events if e.kind == "recognised"
                    and e.learned is not None), False)  # fmt: skip
    return {"act": index, "kind": act.kind, "gesture": act.gesture, "expected": act.expected,
            "outcome": result, "label": label, "cost": cost, "learned": learned,
            "why": why}  # fmt: skip


def replay_session(scenario, take: SessionTake, **settings) -> list[dict]:
    """Replay ``take`` through a fresh robot's loop set up as ``scenario`` says, its
    recogniser with ``settings`` on top of the scenario's (band, features, rule,
    rule_params, learn_below, …). One dict per act, in order: a demonstration
    ``{"kind": "teach", "taught": bool, …}``; a command or everyday motion ``{"kind",
    "gesture", "expected", "outcome" ("tp", "fp", "fn" or "tn"), "label", "cost",
    "learned", "why"}``."""
    from ..interaction.base import CommandedBase
    from .session import person_events, scenario_loop, scenario_recognizer

    now = [0.0]
    recognizer = scenario_recognizer(scenario, clock=lambda: now[0], **settings)
    answer: list[str | None] = [None]
    base = CommandedBase(lambda v, w: None, lambda: now[0])
    loop = scenario_loop(scenario, recognizer, base, lambda options: answer[0])
    # whose interaction each event belongs to: the tracker ids of the user's own frames
    users = {f.user_id for f, m in zip(take.frames, take.mine.tolist(), strict=True) if m}
    events: list[list] = [[] for _ in take.acts]
    starts: dict[int, list[int]] = {}
    for k, a in enumerate(take.acts):
        starts.setdefault(a.ticks[0], []).append(k)
    live: list[int] = []
    for tick, (t, frames) in enumerate(take.steps()):
        for k in starts.get(tick, []):
            live.append(k)
            if not take.acts[k].bystander:
                answer[0] = take.acts[k].answer
        now[0] = t
        out = loop.step(t, frames)
        live = [k for k in live if tick < take.acts[k].ticks[1]]
        for k in live:
            events[k] += person_events(out, users, take.acts[k].bystander)
    return [_result(a, events[k], k) for k, a in enumerate(take.acts)]


def scripted_session(scenario, take: SessionTake, **settings) -> list[dict]:
    """The diagnostic cut: every act cut at the segment the person actually performed (no
    pose detectors, no controller). Each gesture is taught from its first demonstration,
    then the commands and everyday motions are classified in the session's order, learning
    online; results as :func:`replay_session`'s (``why`` is ``"not tracked"`` for a segment
    the tracker did not follow)."""
    from .session import scenario_recognizer

    recognizer = scenario_recognizer(scenario, clock=lambda: 0.0, **settings)
    name = recognizer.features
    mine = [f for f, m in zip(take.frames, take.mine.tolist(), strict=True) if m]
    stamps = np.array([f.stamp for f in mine])
    p = scenario["protocol"]
    meaning = {g: p["behaviour_of"].get(g, g) for g in p["teach"]}
    gesture_of = {b: g for g, b in meaning.items()}
    results = []
    for k, act in enumerate(take.acts):
        if act.bystander:  # the diagnostic follows the user's own motion only
            continue
        a, b = act.segment
        window = np.flatnonzero((stamps >= a - 0.2) & (stamps <= b + 0.2))
        try:
            x = Take(act.gesture, [mine[i] for i in window], act.segment).segment_features(name)
        except ValueError:  # too few frames to resample
            x = None
        if act.training:
            g = gesture_of.get(act.expected, act.gesture)
            taught = x is not None and act.expected not in recognizer
            if taught:
                recognizer.teach(act.expected, x)
            results.append({"act": k, "kind": "teach", "gesture": g, "expected": act.expected,
                            "taught": taught})  # fmt: skip
            continue
        label = cost = None
        learned = False
        why = "not tracked" if x is None else None
        if x is not None and len(recognizer.gestures):
            r = recognizer.recognize(x)
            cost = r.cost
            if r.accepted:
                label, learned = r.label, r.learned is not None
            else:
                why = "rejected"
        results.append({"act": k, "kind": act.kind, "gesture": act.gesture,
                        "expected": act.expected, "outcome": outcome(act.expected, label),
                        "label": label, "cost": cost, "learned": learned, "why": why})  # fmt: skip
    return results
