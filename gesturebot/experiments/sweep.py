"""``gesturebot sweep``: a grid of recogniser variants over a scenario's users, in parallel.

A sweep answers "which band R, feature set and acceptance rule should be the defaults?"
on the people of a scenario. For each population preset and seed of the grid, the
scenario's users are recorded once through the simulated tracker (PyBullet, no rendering:
one user at the scenario's ``users.distance`` before the robot — the depth noise grows
with the square of it): per user, every taught
gesture ``commands_each + 1`` times (the first is the demonstration) and every motion of
``protocol.everyday`` ``everyday_each`` times (never-taught gestures and everyday motions,
all made after the attention pose: the harshest negatives). Then every variant (R × feature
set × rule) replays those takes through a fresh :class:`~gesturebot.recognition.Recognizer`
per user, as the robot would use it: teach each gesture from its demonstration, then the
commands and the negatives in a seeded random order, learning online (the paper's
``max_examples``). A command is a *true positive* when its own gesture is accepted, a
*false positive* when another gesture is; a negative accepted as anything is a false
positive of the *negatives*.

The cells (recordings first, then variants) run on a local process pool by default, or on
a Ray cluster (``--ray ADDRESS``; ``--ray local`` starts a local Ray instance). One table
(Markdown and JSON) ranks the variants: the fewest false positives first, then the most true
positives, then the fewest accepted negatives. Takes can be cached between sweeps
(``--cache DIR``: numpy ``.npz`` files, no pickle).

The full closed loop (controller, poses, behaviours) is ``gesturebot run`` on the scenario
with the chosen values; the sweep isolates what the recogniser decides.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from collections.abc import Iterable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..sim.takes import Take
from .outcomes import outcome
from .pool import pool_map
from .takesets import TakeSet, merge_takesets, record_takes

__all__ = ["Variant", "evaluate", "main_sweep", "parse_rule", "run_sweep"]


@dataclass(frozen=True)
class Variant:
    """One cell of the grid: how the recogniser is set up, and whose takes it sees."""

    band: int | None  # Sakoe-Chiba R; None: no band
    features: str
    rule: str
    rule_params: tuple[tuple[str, float], ...]
    preset: str
    seed: int

    @property
    def config(self) -> str:
        """The recogniser's part, as one label (``R=10 body margin:ratio=0.9``)."""
        params = ",".join(f"{k}={v:g}" for k, v in self.rule_params)
        band = "none" if self.band is None else self.band
        return f"R={band} {self.features} {self.rule}{':' + params if params else ''}"


def parse_rule(text: str) -> tuple[str, dict[str, float]]:
    """``"margin:ratio=0.9,bound=1"`` -> ``("margin", {"ratio": 0.9, "bound": 1.0})``."""
    name, _, rest = text.partition(":")
    params: dict[str, float] = {}
    for item in filter(None, rest.split(",")):
        key, eq, value = item.partition("=")
        if not eq:
            raise ValueError(f"rule parameter {item!r} in {text!r} is not key=value")
        try:
            params[key.strip()] = float(value)
        except ValueError:
            raise ValueError(f"rule parameter {key!r} in {text!r} is not a number") from None
    from ..recognition.rules import make_rule

    make_rule(name.strip(), **params)  # refuses unknown rules and bad parameters now
    return name.strip(), params


# -- evaluation -------------------------------------------------------------------------------
def _features(take: Take, name: str) -> np.ndarray:
    from ..sensing.features import features

    return features(take.frames, name, *take.segment)


def evaluate(ts: TakeSet, v: Variant, max_examples: int = 5) -> dict[str, Any]:
    """Replay ``ts`` through recognisers set up as ``v`` (see the module docstring)."""
    from ..recognition import Recognizer

    counts = dict.fromkeys(("commands", "tp", "fp", "fn", "negatives", "negatives_fp"), 0)
    confusions: dict[str, int] = {}
    start = time.perf_counter()
    for u in ts.users:
        rec = Recognizer(band=v.band, max_examples=max_examples,
                         rule=v.rule, rule_params=dict(v.rule_params), features=v.features,
                         clock=lambda: 0.0)  # fmt: skip
        stream: list[tuple[str, bool, Take]] = []
        for g in ts.teach:
            takes = ts.takes.get((u, g), [])
            if not takes:
                continue
            rec.teach(g, _features(takes[0], v.features))
            stream += [(g, True, t) for t in takes[1:]]
        for g in ts.negatives:
            stream += [(g, False, t) for t in ts.takes.get((u, g), [])]
        rng = np.random.default_rng(np.random.SeedSequence([v.seed, u, 13]))
        for i in rng.permutation(len(stream)):
            g, taught, take = stream[i]
            r = rec.recognize(_features(take, v.features))
            result = outcome(g if taught else None, r.label if r.accepted else None)
            if taught:
                counts["commands"] += 1
                counts[result] += 1
            else:
                counts["negatives"] += 1
                counts["negatives_fp"] += result == "fp"
            if result == "fp":
                key = f"{g}->{r.label}"
                confusions[key] = confusions.get(key, 0) + 1
    return {**asdict(v), "config": v.config, **counts, "confusions": confusions,
            "seconds": time.perf_counter() - start}  # fmt: skip


# -- running ----------------------------------------------------------------------------------
def run_sweep(scenario, bands: Iterable[int | None], feature_sets: Iterable[str],
              rules: Iterable[str], presets: Iterable[str], seeds: Iterable[int],
              workers: int | None = None, ray: str | None = None,
              cache: str | os.PathLike[str] | None = None, users: int | None = None,
              out=None) -> dict[str, Any]:  # fmt: skip
    """Run the grid (see the module docstring) for a loaded scenario; returns the table."""
    from ..sensing.features import feature_set

    say = (lambda text: print(text, file=out, flush=True)) if out is not None else (lambda t: None)
    p, r = scenario["protocol"], scenario["recognizer"]
    n_users = users or scenario["users"]["count"]
    feature_sets = list(feature_sets)
    for fs in feature_sets:
        feature_set(fs)
    parsed = [parse_rule(text) for text in rules]
    grid = [Variant(None if b is None else int(b), fs, name, tuple(sorted(params.items())),
                    preset, int(seed))
            for preset in presets for seed in seeds for b in bands for fs in feature_sets
            for name, params in parsed]  # fmt: skip
    populations = sorted({(v.preset, v.seed) for v in grid})
    workers = workers or os.cpu_count() or 1
    start = time.perf_counter()
    negatives = list(p["everyday"]) if p["everyday_each"] else []
    where = None if cache is None else str(cache)
    record_args = [(preset, seed, n_users, list(p["teach"]), p["commands_each"], negatives,
                    p["everyday_each"], where, u, scenario["users"]["distance"])
                   for preset, seed in populations for u in range(n_users)]  # fmt: skip
    say(f"gesturebot sweep {scenario.name}: {len(grid)} variants "
        f"({len(populations)} populations × {len(grid) // max(len(populations), 1)} "
        f"recogniser set-ups), {n_users} users each, "
        f"{'Ray ' + ray if ray else f'{workers} local processes'}")  # fmt: skip

    def tick(done: int, total: int) -> None:
        say(f"  [{done}/{total}]")

    if ray:
        results, takesets = _run_ray(ray, record_args, grid, populations, n_users,
                                     r["max_examples"], say)  # fmt: skip
    else:
        say("recording the takes through the simulated tracker")
        parts = pool_map([(record_takes, a) for a in record_args], workers, tick)
        takesets = {pop: merge_takesets(*parts[k * n_users : (k + 1) * n_users])
                    for k, pop in enumerate(populations)}  # fmt: skip
        say("replaying them through every variant")
        results = pool_map([(evaluate, (takesets[(v.preset, v.seed)], v, r["max_examples"]))
                            for v in grid], workers, tick)  # fmt: skip
    table = _table(results)
    report = {"scenario": scenario.name, "users": n_users,
              "lost_takes": {f"{k[0]}/{k[1]}": ts.lost for k, ts in takesets.items()},
              "seconds": time.perf_counter() - start, "cells": results, "table": table}  # fmt: skip
    return report


def _run_ray(address: str, record_args, grid, populations, n_users, max_examples, say):
    try:
        import ray
    except ImportError:
        raise RuntimeError("--ray needs the ray package: pip install -e '.[sweep]'") from None
    started = False
    if not ray.is_initialized():
        if address == "local":
            ray.init(num_cpus=os.cpu_count(), include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, log_to_driver=False)
        started = True
    try:
        say(f"  Ray: {ray.cluster_resources().get('CPU', 0):g} CPUs")
        rec, merge, ev = ray.remote(record_takes), ray.remote(merge_takesets), ray.remote(evaluate)
        part_refs = [rec.remote(*args) for args in record_args]
        # each part a top-level argument: Ray resolves those (not refs inside a list)
        refs = {pop: merge.remote(*part_refs[k * n_users : (k + 1) * n_users])
                for k, pop in enumerate(populations)}  # fmt: skip
        pending = [ev.remote(refs[(v.preset, v.seed)], v, max_examples) for v in grid]
        left = list(pending)
        while left:
            _, left = ray.wait(left, num_returns=1)
            say(f"  [{len(pending) - len(left)}/{len(pending)}]")
        results = ray.get(pending)
        takesets = dict(zip(populations, ray.get(list(refs.values())), strict=True))
        return results, takesets
    finally:
        if started:
            ray.shutdown()


def _table(results: list[dict]) -> list[dict]:
    """One row per recogniser set-up and preset, summed over seeds, best first."""
    rows: dict[tuple, dict] = {}
    for c in results:
        key = (c["config"], c["preset"])
        row = rows.setdefault(key, {"config": c["config"], "preset": c["preset"], "band": c["band"],
                                    "features": c["features"], "rule": c["rule"],
                                    "rule_params": dict(c["rule_params"]), "seeds": [],
                                    "commands": 0, "tp": 0, "fp": 0, "fn": 0, "negatives": 0,
                                    "negatives_fp": 0})  # fmt: skip
        row["seeds"].append(c["seed"])
        for k in ("commands", "tp", "fp", "fn", "negatives", "negatives_fp"):
            row[k] += c[k]
    for row in rows.values():
        row["tp_rate"] = row["tp"] / row["commands"] if row["commands"] else math.nan
        row["negatives_fp_rate"] = (row["negatives_fp"] / row["negatives"]
                                    if row["negatives"] else math.nan)  # fmt: skip
    return sorted(rows.values(), key=lambda r: (r["fp"], -r["tp_rate"], r["negatives_fp_rate"],
                                                r["config"]))  # fmt: skip


def format_table(report: dict) -> str:
    """The table as Markdown."""
    lines = ["| rank | R | features | rule | preset | seeds | commands | true positives | "
             "false positives | negatives accepted |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]  # fmt: skip
    for k, row in enumerate(report["table"], start=1):
        params = ",".join(f"{a}={b:g}" for a, b in row["rule_params"].items())
        rule = row["rule"] + (f" ({params})" if params else "")
        neg = (f"{row['negatives_fp']}/{row['negatives']} ({100 * row['negatives_fp_rate']:.1f} %)"
               if row["negatives"] else "—")  # fmt: skip
        lines.append(f"| {k} | {row['band']} | {row['features']} | {rule} | {row['preset']} | "
                     f"{','.join(map(str, row['seeds']))} | {row['commands']} | "
                     f"{100 * row['tp_rate']:.1f} % | {row['fp']} | {neg} |")  # fmt: skip
    return "\n".join(lines)


def _is_papers_method(row: dict) -> bool:
    """The paper's band, features and rule, with the rule's own parameters."""
    from ..recognition.recognizer import DEFAULT_BAND
    from ..sensing.features import DEFAULT_FEATURES

    return (row["band"] == DEFAULT_BAND and row["features"] == DEFAULT_FEATURES
            and row["rule"] == "paper" and not row["rule_params"])  # fmt: skip


def _summary(what: str, row: dict) -> str:
    return (f"{what}: {row['config']} ({row['preset']}): {100 * row['tp_rate']:.1f} % true "
            f"positives, {row['fp']} false positives over {row['commands']} commands")  # fmt: skip


def main_sweep(args) -> int:
    """CLI glue: ``gesturebot sweep``."""
    from .scenario import load_scenario, parse_band

    scenario = load_scenario(args.scenario)
    report = run_sweep(
        scenario,
        bands=[parse_band(b) for b in args.band.split(",")],
        feature_sets=args.features.split(","),
        rules=args.rule,
        presets=args.preset.split(",") if args.preset else [scenario["users"]["preset"]],
        seeds=[int(s) for s in args.seeds.split(",")],
        workers=args.workers,
        ray=args.ray,
        cache=args.cache,
        users=args.users,
        out=sys.stdout,
    )
    text = format_table(report)
    print("\n" + text)
    summary = [_summary("best", report["table"][0])]
    paper = [r for r in report["table"] if _is_papers_method(r)]
    if paper:
        summary.append(_summary("the paper's method", paper[0]))
    text += "\n\n" + "\n".join(summary)
    print("\n" + "\n".join(summary) + f"\n({report['seconds']:.0f} s)")
    folder = Path(args.out or f"runs/sweep-{scenario.name}")
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "sweep.json").write_text(json.dumps(report, indent=1, default=str))
    (folder / "sweep.md").write_text(text + "\n")
    print(f"wrote {folder / 'sweep.md'} and {folder / 'sweep.json'}")
    return 0
