"""``gesturebot soak``: a simulated day (or more) of the robot's loop, faster than real time.

A lab robot is used all day by a small team. Its owner teaches the paper's four gestures
once, at the start (T-pose, gesture, idle, the behaviour named); then, for ``hours``
simulated hours, people of a ``preset`` population walk up one at a time, at random
(exponential idle gaps of mean ``gap`` s), and either

* command a taught gesture (attention pose, gesture, idle; then they stay while the robot
  carries out the behaviour) — a *true positive* when that behaviour runs, a *false
  positive* when another one does, a *false negative* when none does;
* command a never-taught look-alike of one (``small_circle``, ``swipe_left``,
  ``high_move_right``: :data:`~gesturebot.sim.gestures.CONFUSABLE`) — a false positive
  when any behaviour runs;
* or do an everyday motion without the attention pose (scratch their head, check the
  watch, …) — a false positive when any behaviour runs.

Everything goes through :class:`~gesturebot.interaction.loop.InteractionLoop` — the loop the
ROS node runs, re-centring included — with a
:class:`~gesturebot.interaction.base.CommandedBase` (dead-reckoned) and a recogniser bound
to a :class:`~gesturebot.recognition.GestureLibrary` on disk, learning online as in the
paper. The people's tracker frames come from a pool of takes recorded
through the simulated tracker (:func:`~gesturebot.sim.takes.protocol_take`, PyBullet, no
rendering), each reused with a random tempo (×0.85–1.15) and 5 mm of fresh joint noise; the
frames are played through a :class:`~gesturebot.sensing.source.ReplaySource`, in the sensor
frame as if the robot still faced the user (the PyBullet studies cover the geometry of a
moving robot; this run is about the loop lasting).

Per simulated hour it prints the commands, outcomes, the loop's events, the library (active
examples, history, file size) and the process's memory (resident set); at the end the
totals: hours simulated, commands, false positives, peak memory, final library size, and
every event that was not an expected refusal (``error`` events, or the base moving with no
behaviour running) — there should be none.
"""

from __future__ import annotations

import math
import os
import resource
import sys
import tempfile
import time
import zlib
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ..interaction.controller import EVENT_KINDS
from ..paper import PAPER_GESTURES
from ..sensing.skeleton import SkeletonFrame
from ..sensing.source import ReplaySource
from ..sim.gestures import CONFUSABLE, EVERYDAY
from .outcomes import outcome

__all__ = ["SoakConfig", "main_soak", "run_soak"]

#: Never-taught look-alikes of the paper's gestures (commanded with the attention pose).
LOOKALIKES = tuple(b for a, b in CONFUSABLE if a in PAPER_GESTURES)
#: Everyday motions done in front of the robot without the attention pose.
MOTIONS = tuple(EVERYDAY)
#: Events a healthy loop produces when people do unexpected things (all but ``error``).
EXPECTED = frozenset(EVENT_KINDS) - {"error"}
_FRAME_HZ = 30.0
_IDLE_TICK = 0.1  # s between loop ticks while nobody is in view (the ROS node's idle timer)


@dataclass(frozen=True)
class SoakConfig:
    """What a soak run simulates (times in seconds unless named otherwise)."""

    hours: float = 24.0
    users: int = 6
    preset: str = "novice"
    seed: int = 0
    gap: float = 20.0  # mean idle time between two visits
    takes: int = 3  # recorded takes per person and taught gesture (fewer for the others)
    lookalike_share: float = 0.15
    everyday_share: float = 0.15
    max_history: int | None = 100
    learn_below: float | None = None
    tail: float = 16.0  # how long a person stays after the gesture (the behaviour runs)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.hours) and self.hours > 0):
            raise ValueError(f"hours must be a positive number, got {self.hours!r}")
        if self.users < 1 or self.takes < 1:
            raise ValueError("users and takes must be at least 1")
        if not (self.gap > 0 and math.isfinite(self.gap)):
            raise ValueError(f"gap must be a positive number of seconds, got {self.gap!r}")
        shares = (self.lookalike_share, self.everyday_share)
        if not (min(shares) >= 0 and sum(shares) <= 1):
            raise ValueError("lookalike_share and everyday_share must be shares summing to ≤ 1")


@dataclass
class HourRow:
    hour: int
    commands: int = 0
    tp: int = 0
    fp: int = 0
    fn: int = 0
    negatives: int = 0  # look-alike commands and everyday motions
    examples: int = 0  # active examples at the end of the hour
    history: int = 0  # set-aside examples kept
    file_kb: float = 0.0
    rss_mb: float = 0.0
    events: dict[str, int] = field(default_factory=dict)


def _rss_mb() -> float:
    """Resident set of this process now, MB (Linux; 0 where /proc is missing)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        return 0.0


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # kB on Linux


def _steps(kind: str, gesture: str, tail: float) -> list[tuple]:
    if kind == "teach":
        return [("pose", "idle", 1.0), ("pose", "t_pose", 1.6), ("gesture", gesture, True),
                ("pose", "idle", 3.0)]  # fmt: skip
    if kind == "everyday":
        return [("pose", "idle", 1.0), ("gesture", gesture, False), ("pose", "idle", 3.0)]
    return [("pose", "idle", 1.0), ("pose", "attention", 1.6), ("gesture", gesture, False),
            ("pose", "idle", tail)]  # fmt: skip


def build_pool(cfg: SoakConfig, say=lambda text: None) -> tuple[dict, dict]:
    """Takes through the simulated tracker: the owner's teaching takes per gesture, and per
    (person, kind, gesture) a list of command takes (each a list of SkeletonFrame)."""
    from ..sim.takes import protocol_take
    from ..sim.users import Population

    people = Population(cfg.preset, seed=cfg.seed).draw(cfg.users)
    teach = {g: [protocol_take(_steps("teach", g, 0.0), seed=cfg.seed * 1000 + 17 * k + i,
                               user=people[0]).frames for k in range(2)]
             for i, g in enumerate(PAPER_GESTURES)}  # fmt: skip
    pool: dict[tuple[int, str, str], list[list[SkeletonFrame]]] = {}
    items = ([("command", g, cfg.takes) for g in PAPER_GESTURES]
             + [("lookalike", g, max(1, cfg.takes - 1)) for g in LOOKALIKES]
             + [("everyday", g, 1) for g in MOTIONS])  # fmt: skip
    total = cfg.users * sum(n for *_, n in items)
    from ..progress import bar

    done = 0
    start = time.perf_counter()
    with bar(total, "takes recorded", unit="take") as progress:
        for u, person in enumerate(people):
            for kind, g, n in items:
                takes = []
                for k in range(n):
                    key = [cfg.seed, u, k, zlib.crc32(f"{kind}/{g}".encode())]
                    seed = int(np.random.SeedSequence(key).generate_state(1)[0] % 2**31)
                    take = protocol_take(_steps(kind, g, cfg.tail), seed=seed, user=person)
                    takes.append(take.frames)
                    done += 1
                    progress.update(1, note=f"person {u + 1}/{cfg.users}")
                pool[(u, "lookalike" if kind == "lookalike" else kind, g)] = takes
            say(f"  takes of person {u + 1}/{cfg.users} recorded ({done}/{total}, "
                f"{time.perf_counter() - start:.0f} s)")  # fmt: skip
    return teach, pool


def variant(take: list[SkeletonFrame], rng: np.random.Generator, start: float, user_id: int,
            noise: float = 0.005) -> list[SkeletonFrame]:  # fmt: skip
    """``take`` performed at a random tempo (×0.85–1.15, resampled to 30 Hz) with fresh
    joint noise (``noise`` m), stamped from ``start`` s, under tracker id ``user_id``."""
    stamps = np.array([f.stamp for f in take])
    positions = np.stack([f.positions for f in take])  # (T, J, 3)
    stretch = float(rng.uniform(0.85, 1.15))
    duration = (stamps[-1] - stamps[0]) * stretch
    times = np.arange(0.0, duration + 1e-9, 1.0 / _FRAME_HZ)
    src = stamps[0] + times / stretch
    flat = positions.reshape(len(take), -1)
    out = np.empty((len(times), flat.shape[1]))
    for c in range(flat.shape[1]):
        out[:, c] = np.interp(src, stamps, flat[:, c])
    out += rng.normal(0.0, noise, out.shape)
    confidence = take[0].confidence
    shape = positions.shape[1:]
    return [SkeletonFrame(start + float(t), user_id, out[k].reshape(shape), confidence)
            for k, t in enumerate(times)]  # fmt: skip


class _Day:
    """The loop, the base and the library, driven through simulated time."""

    def __init__(self, cfg: SoakConfig, library: Path) -> None:
        from ..interaction import CommandedBase, InteractionLoop
        from ..recognition import Recognizer

        self.now = 0.0
        self.answer: str | None = None
        self.base = CommandedBase(lambda v, w: None, lambda: self.now)
        self.rec = Recognizer.open(library, max_history=cfg.max_history,
                                   learn_below=cfg.learn_below, clock=lambda: self.now)  # fmt: skip
        self.loop = InteractionLoop(self.rec, self.base, ask=lambda options: self.answer,
                             behaviours=list(PAPER_GESTURES))  # fmt: skip
        self.events: Counter[str] = Counter()
        self.reasons: Counter[str] = Counter()
        self.unexpected: list[str] = []
        self.last_behaviour = -math.inf
        self.steps = 0

    def _step(self, t: float, frames: list[SkeletonFrame]) -> list:
        self.now = t
        try:
            events = self.loop.step(t, frames)
        except Exception as exc:  # the loop promises never to raise: a soak failure
            self.unexpected.append(f"t={t:.1f} s: InteractionLoop.step raised {exc!r}")
            return []
        self.steps += 1
        for e in events:
            self.events[e.kind] += 1
            if e.reason:
                self.reasons[f"{e.kind}: {e.reason}"] += 1
            if e.kind not in EXPECTED and len(self.unexpected) < 50:
                self.unexpected.append(f"t={t:.1f} s: {e.kind} ({e.reason})")
        if self.loop.busy:  # a behaviour, or the turn back to the user after it
            self.last_behaviour = t
        if self.base.moving and t - self.last_behaviour > 1.0 and len(self.unexpected) < 50:
            self.unexpected.append(f"t={t:.1f} s: the base moves with no behaviour running")
        return events

    def visit(self, frames: list[SkeletonFrame]) -> list:
        """Play the frames through a :class:`~gesturebot.sensing.source.ReplaySource`, the
        loop ticking at the tracker's 30 Hz from the first stamp until all are delivered;
        returns the visit's events."""
        out = []
        if not frames:
            return out
        source = ReplaySource(frames, lambda: self.now)
        t0, k = frames[0].stamp, 0
        while not source.done:
            self.now = t0 + k / _FRAME_HZ
            out += self._step(self.now, source.poll())
            k += 1
        return out

    def idle(self, until: float) -> list:
        """Nobody in view until ``until``: ticks at the idle rate."""
        out = []
        t = self.now
        while t + _IDLE_TICK <= until:
            t += _IDLE_TICK
            out += self._step(t, [])
        self.now = max(self.now, until)
        return out


def run_soak(cfg: SoakConfig, library: str | os.PathLike[str] | None = None,
             out=None, pool=None) -> dict:  # fmt: skip
    """Run the soak (see the module docstring); print per-hour rows to ``out``; return the
    figures. ``library``: the file to use (a new temporary one by default; it must not
    hold gestures yet). ``pool``: reuse takes from :func:`build_pool`."""
    say = (lambda text: print(text, file=out, flush=True)) if out is not None else (lambda t: None)
    wall = time.perf_counter()
    tmp = None
    if library is None:
        tmp = tempfile.TemporaryDirectory(prefix="gesturebot-soak-")
        library = Path(tmp.name) / "soak.gbl"
    library = Path(library)
    try:
        if pool is None:
            say(f"recording takes through the simulated tracker ({cfg.users} {cfg.preset} "
                "people)")  # fmt: skip
        teach, takes = pool if pool is not None else build_pool(cfg, say)
        pool_s = time.perf_counter() - wall
        rng = np.random.default_rng(np.random.SeedSequence([cfg.seed, 2024]))
        day = _Day(cfg, library)
        if len(day.rec):
            day.rec.close()
            raise ValueError(f"{library} already holds gestures; a soak starts from an empty one")
        next_id = 1
        # the owner teaches each gesture (a second take if the first is refused)
        for g in PAPER_GESTURES:
            for take in teach[g]:
                day.answer = g
                events = day.visit(variant(take, rng, day.now + 0.5, next_id))
                next_id += 1
                events += day.idle(day.now + 2.0)
                if any(e.kind == "labelled" for e in events):
                    break
            if g not in day.rec:
                day.rec.close()
                raise RuntimeError(f"the owner could not teach {g!r}: "
                                   f"{[(e.kind, e.reason) for e in events]}")  # fmt: skip
        day.answer = None
        taught_at = day.now
        say(f"taught {', '.join(day.rec.gestures)} by t = {taught_at:.0f} s; "
            f"simulating {cfg.hours:g} h")  # fmt: skip
        end = cfg.hours * 3600.0
        rows = [HourRow(0)]
        totals = Counter()
        mem_start = None
        kinds = ("command", "lookalike", "everyday")
        shares = (1 - cfg.lookalike_share - cfg.everyday_share, cfg.lookalike_share,
                  cfg.everyday_share)  # fmt: skip
        say(
            f"  {'hour':>4} {'visits':>6} {'TP':>5} {'FP':>3} {'FN':>4} {'neg':>4} "
            f"{'active':>6} {'history':>7} {'file KB':>8} {'RSS MB':>7} {'steps/s':>8}"
        )
        hour_wall = time.perf_counter()
        steps_before = day.steps
        while True:
            arrive = day.now + float(rng.exponential(cfg.gap))
            # close the hours that end before this visit (all of them at the end)
            while arrive >= min((rows[-1].hour + 1) * 3600.0, end):
                row = rows[-1]
                row.examples = sum(len(day.rec.examples(g)) for g in day.rec.gestures)
                row.history = sum(day.rec.history.values())
                row.file_kb = library.stat().st_size / 1024.0
                row.rss_mb = _rss_mb()
                if mem_start is None and row.hour >= 1:
                    mem_start = row.rss_mb
                rate = (day.steps - steps_before) / max(time.perf_counter() - hour_wall, 1e-9)
                say(f"  {row.hour:>4} {row.commands:>6} {row.tp:>5} {row.fp:>3} {row.fn:>4} "
                    f"{row.negatives:>4} {row.examples:>6} {row.history:>7} "
                    f"{row.file_kb:>8.0f} {row.rss_mb:>7.1f} {rate:>8.0f}")  # fmt: skip
                hour_wall, steps_before = time.perf_counter(), day.steps
                if (row.hour + 1) * 3600.0 >= end:
                    break
                rows.append(HourRow(row.hour + 1))
            if arrive >= end:
                break
            day.idle(arrive)
            person = int(rng.integers(cfg.users))
            kind = kinds[int(rng.choice(3, p=shares))]
            names = {"command": PAPER_GESTURES, "lookalike": LOOKALIKES,
                     "everyday": MOTIONS}[kind]  # fmt: skip
            g = names[int(rng.integers(len(names)))]
            options = takes[(person, kind, g)]
            take = options[int(rng.integers(len(options)))]
            events = day.visit(variant(take, rng, day.now, next_id))
            next_id += 1
            events += day.idle(day.now + 1.0)  # they walk off; the tracker notices
            ran = [e.label for e in events if e.kind == "behaviour_started"]
            row = rows[-1]
            row.commands += 1
            result = outcome(g if kind == "command" else None, ran[0] if ran else None)
            if kind != "command":
                row.negatives += 1
            if result != "tn":
                setattr(row, result, getattr(row, result) + 1)
            totals[(kind, result)] += 1
            for e in events:
                row.events[e.kind] = row.events.get(e.kind, 0) + 1
        day.loop.shutdown(day.now)
        examples = sum(len(day.rec.examples(g)) for g in day.rec.gestures)
        history = sum(day.rec.history.values())
        problems = day.rec.library.check()
        day.rec.close()
        commands = sum(r.commands for r in rows)
        taught = sum(v for (k, _), v in totals.items() if k == "command")
        result = {
            "config": asdict(cfg),
            "hours_simulated": end / 3600.0,
            "wall_s": time.perf_counter() - wall,
            "pool_s": pool_s,
            "loop_steps": day.steps,
            "frames": day.loop.frames,
            "visits": commands,
            "taught_commands": taught,
            "true_positives": totals[("command", "tp")],
            "false_positives": sum(v for (_, o), v in totals.items() if o == "fp"),
            "false_positives_by_kind": {k: totals[(k, "fp")] for k in kinds},
            "negatives": {
                k: sum(v for (kk, _), v in totals.items() if kk == k)
                for k in ("lookalike", "everyday")
            },
            "false_negatives": totals[("command", "fn")],
            "events": dict(day.events),
            "reasons": dict(day.reasons.most_common()),
            "unexpected": day.unexpected,
            "peak_rss_mb": _peak_rss_mb(),
            "rss_mb_first_hour_end": mem_start,
            "rss_mb_end": rows[-1].rss_mb,
            "library_examples": examples,
            "library_history": history,
            "library_file_kb": library.stat().st_size / 1024.0,
            "library_check": problems,
            "hours": [asdict(r) for r in rows],
        }
        _summary(result, say)
        return result
    finally:
        if tmp is not None:
            tmp.cleanup()


def _summary(r: dict, say) -> None:
    t = r["taught_commands"]
    fp = r["false_positives_by_kind"]
    neg = r["negatives"]
    say(f"\n{r['hours_simulated']:g} simulated hours in {r['wall_s']:.0f} s of wall time "
        f"({r['hours_simulated'] * 3600 / max(r['wall_s'] - r['pool_s'], 1e-9):.0f}x real time "
        f"for the loop; {r['pool_s']:.0f} s recording takes); {r['loop_steps']:,} loop ticks, "
        f"{r['frames']:,} frames")  # fmt: skip
    say(f"visits: {r['visits']} — {t} commands of taught gestures: "
        f"{r['true_positives']} true positives ({100 * r['true_positives'] / max(t, 1):.1f} %), "
        f"{fp['command']} false positives, {r['false_negatives']} false negatives")  # fmt: skip
    say(
        f"  {neg['lookalike']} never-taught look-alikes commanded: {fp['lookalike']} ran a "
        f"behaviour; {neg['everyday']} everyday motions: {fp['everyday']} ran a behaviour"
    )
    say(f"  false positives in all: {r['false_positives']} "
        f"({r['false_positives'] / r['hours_simulated']:.2f} per hour)")  # fmt: skip
    say(
        f"memory: peak resident {r['peak_rss_mb']:.0f} MB; at the end of hour 1 "
        f"{r['rss_mb_first_hour_end'] or 0:.0f} MB, at the end {r['rss_mb_end']:.0f} MB"
    )
    say(
        f"library: {r['library_examples']} active examples, {r['library_history']} set aside "
        f"as history (cap {r['config']['max_history']} per gesture), "
        f"{r['library_file_kb']:.0f} KB; integrity check: "
        f"{'clean' if not r['library_check'] else '; '.join(r['library_check'][:3])}"
    )
    ev = r["events"]
    say("events: " + ", ".join(f"{k} {v}" for k, v in sorted(ev.items())))
    if r["reasons"]:
        say("refusals and cancellations: " + ", ".join(
            f"{k} ×{v}" for k, v in list(r["reasons"].items())[:8]))  # fmt: skip
    if r["unexpected"]:
        say(f"UNEXPECTED ({len(r['unexpected'])}): " + "; ".join(r["unexpected"][:10]))
    else:
        say(
            "no unexpected events: no error, the loop never raised, the base never moved "
            "without a behaviour"
        )


def main_soak(args) -> int:
    """CLI glue: ``gesturebot soak``."""
    import json

    cfg = SoakConfig(hours=args.hours, users=args.users, preset=args.preset, seed=args.seed,
                     gap=args.gap, takes=args.takes,
                     max_history=None if args.max_history < 0 else args.max_history,
                     learn_below=args.learn_below)  # fmt: skip
    result = run_soak(cfg, library=args.library, out=sys.stdout)
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1, default=str))
    bad = result["unexpected"] or result["library_check"]
    return 1 if bad else 0
