"""The takes a sweep replays: a population's people recorded once through the simulated
tracker (:func:`record_takes`), kept as :class:`TakeSet` values and, between sweeps, in a
cache of numpy ``.npz`` files (no pickle; :meth:`~gesturebot.sim.takes.Take.arrays`).

Per user (standing :data:`~gesturebot.sim.users.STANDING_DISTANCE_M`, or the scenario's
``users.distance``), every taught gesture ``commands_each + 1`` times (the first is the
demonstration) and every negative ``negatives_each`` times, each cut to its segment
± 0.2 s. Deterministic for its arguments.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..sim.takes import Take
from ..sim.users import STANDING_DISTANCE_M

__all__ = ["TakeSet", "merge_takesets", "record_takes"]

_CACHE_VERSION = 4  # 2: arms no longer flip at joint limits; 3: users.distance; 4: Take


@dataclass
class TakeSet:
    """The recorded takes of one population and seed: per user, per motion, a list."""

    preset: str
    seed: int
    teach: list[str]
    negatives: list[str]
    takes: dict[tuple[int, str], list[Take]] = field(default_factory=dict)
    lost: int = 0  # takes the tracker lost (left out)

    @property
    def users(self) -> list[int]:
        return sorted({u for u, _ in self.takes})


def _cache_key(spec: dict) -> str:
    text = json.dumps({**spec, "version": _CACHE_VERSION}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def record_takes(preset: str, seed: int, users: int, teach: Sequence[str],
                 commands_each: int, negatives: Sequence[str], negatives_each: int,
                 cache: str | os.PathLike[str] | None = None,
                 user: int | None = None,
                 distance: float = STANDING_DISTANCE_M) -> TakeSet:  # fmt: skip
    """Record a population's takes through the simulated tracker (see the module docstring):
    all ``users``, or only user index ``user`` of them (each user's takes are the same
    either way, so a population can be recorded in parallel and merged), each standing
    ``distance`` m before the robot.

    Deterministic for its arguments; with ``cache`` (a folder) an earlier recording with
    the same arguments is read back instead.
    """
    spec = {"preset": preset, "seed": seed, "users": users, "teach": list(teach),
            "commands_each": commands_each, "negatives": list(negatives),
            "negatives_each": negatives_each, "user": user,
            "distance": float(distance)}  # fmt: skip
    path = None
    if cache is not None:
        who = "all" if user is None else f"u{user}"
        path = Path(cache) / f"takes-{preset}-{seed}-{who}-{_cache_key(spec)}.npz"
        if path.exists():
            try:
                return _load(path, spec)
            except (OSError, ValueError, KeyError):
                pass  # a damaged cache file is recorded again (and replaced)
    from ..sim.takes import watch
    from .users_table import user_stages

    out = TakeSet(preset, seed, list(teach), list(negatives))
    plan = [(g, commands_each + 1) for g in teach] + [(g, negatives_each) for g in negatives]
    only = None if user is None else {user}
    stages = user_stages(preset, users, seed, False, 12, only, distance)
    for u, person, rng, (world, human, tracker) in stages:
        with world:
            for g, count in plan:
                for k in range(count):
                    training = g in teach and k == 0
                    act = person.perform(g, rng, training=training)
                    take = watch(world, human, tracker, act)
                    if take.features is None:
                        out.lost += 1
                        continue
                    out.takes.setdefault((u, g), []).append(take.trimmed(0.2))
    if path is not None:
        _save(path, spec, out)
    return out


def _save(path: Path, spec: dict, ts: TakeSet) -> None:
    arrays: dict[str, np.ndarray] = {"spec": np.array(json.dumps(spec)),
                                     "lost": np.array(ts.lost)}  # fmt: skip
    for (u, g), takes in ts.takes.items():
        for k, take in enumerate(takes):
            for name, values in take.arrays().items():
                arrays[f"{u}/{g}/{k}/{name}"] = values
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, **arrays)
    os.replace(tmp, path)


def merge_takesets(*parts: TakeSet) -> TakeSet:
    """One population's TakeSet from its users' parts."""
    first = parts[0]
    out = TakeSet(first.preset, first.seed, first.teach, first.negatives)
    for part in parts:
        out.takes.update(part.takes)
        out.lost += part.lost
    return out


def _load(path: Path, spec: dict) -> TakeSet:
    with np.load(path, allow_pickle=False) as z:
        if json.loads(str(z["spec"])) != spec:
            raise ValueError("a cache file for other takes")
        ts = TakeSet(spec["preset"], spec["seed"], spec["teach"], spec["negatives"],
                     lost=int(z["lost"]))  # fmt: skip
        parts = {tuple(k.split("/")[:3]) for k in z.files if k.count("/") == 3}
        for u, g, k in sorted(parts, key=lambda p: (int(p[0]), p[1], int(p[2]))):
            key = f"{u}/{g}/{k}/"
            arrays = {n[len(key) :]: z[n] for n in z.files if n.startswith(key)}
            ts.takes.setdefault((int(u), g), []).append(Take.from_arrays(g, arrays))
    return ts
