"""``gesturebot sweep``: a grid of recogniser variants over a scenario's users, in parallel.

A sweep answers "which band R, feature set and acceptance rule should be the defaults?"
on the people of a scenario, and it measures what the robot would do. For each population
preset and seed of the grid, every user's session of the scenario is recorded once
through the simulated study — the world, the tracker, the protocol and the robot's loop,
exactly as ``gesturebot run`` runs it, as a dry run (the base does not move)
(:func:`~gesturebot.experiments.takesets.record_session`). Then every variant (R × feature
set × rule × learning guard) replays each session's frames, tick by tick, through a fresh
robot's loop with its own recogniser (:func:`~gesturebot.experiments.takesets.replay_session`):
the controller's pose detectors and recorder cut every demonstration, command and everyday
motion, a demonstration is taught when the loop takes it, a command is scored on the
behaviour that would run — as the study scores it. A command is a *true positive* when
its own behaviour would run, a *false positive* when another one would; an everyday motion
(or never-taught gesture) that would run anything is a false positive of the *negatives*.
At the scenario's own recogniser a sweep's cell is the study's result, act for act; at any
other it is what ``gesturebot run`` with that recogniser measures, within the few acts
whose timing depends on a decision (docs/sweep.md).

``--cut scripted`` adds, for every variant, the diagnostic the sweep used until
2026-12-17: each act cut at the segment the simulated person actually performed, no pose
detectors and no controller (:func:`~gesturebot.experiments.takesets.scripted_session`);
its rows are labelled ``scripted``. The difference between the two cuts is what the pose
detectors and the recorder cost.

Recording is one task per user and replaying one task per user (every variant in turn), on
a local process pool by default or on a Ray cluster (``--ray ADDRESS``; ``--ray local``
starts a local Ray instance). One table (Markdown and JSON) ranks the variants: the fewest
false positives — in one column, negatives included: every behaviour that would run that
nobody asked for — first, then the most true positives, then the fewest accepted negatives.
Sessions can be cached between sweeps (``--cache DIR``: numpy ``.npz`` files, no pickle).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from .pool import pool_map
from .raylocal import LOOPBACK, loopback_ray
from .takesets import (
    SessionTake,
    load_session,
    population_choice,
    population_scenario,
    record_session,
    replay_session,
    scripted_session,
)

__all__ = ["CUTS", "Variant", "evaluate", "main_sweep", "parse_rule", "run_sweep"]

#: How a variant's segments are cut: by the robot's pose detectors and recorder (the
#: default, what the robot does) or at the performed segment (a diagnostic).
CUTS = ("detectors", "scripted")


@dataclass(frozen=True)
class Variant:
    """One cell of the grid: how the recogniser is set up, and whose sessions it sees."""

    band: int | None  # Sakoe-Chiba R; None: no band
    features: str
    rule: str
    rule_params: tuple[tuple[str, float], ...]
    preset: str
    seed: int
    learn_below: float | None = None  # online learning's guard; None: the paper's
    cut: str = "detectors"
    #: further settings (a named configuration's: max_examples, count_correction, …)
    extra: tuple[tuple[str, Any], ...] = ()
    #: the configuration's name (``paper``, ``recommended``, ``jackknife``, or as given)
    label: str = ""

    @property
    def config(self) -> str:
        """The recogniser's part, as one label (``R=10 body margin:ratio=0.9``), or the
        configuration's name."""
        if self.label:
            return self.label + (" scripted" if self.cut == "scripted" else "")
        params = ",".join(f"{k}={v:g}" for k, v in self.rule_params)
        band = "none" if self.band is None else self.band
        text = f"R={band} {self.features} {self.rule}{':' + params if params else ''}"
        if self.learn_below is not None:
            text += f" learn<{self.learn_below:g}"
        return text + (" scripted" if self.cut == "scripted" else "")

    def settings(self) -> dict[str, Any]:
        """The recogniser settings of this variant (on top of the scenario's)."""
        return {"band": self.band, "features": self.features, "rule": self.rule,
                "rule_params": dict(self.rule_params), "learn_below": self.learn_below,
                **dict(self.extra)}  # fmt: skip


#: The named configurations every sweep shows beside its grid (unless told otherwise).
NAMED = ("paper", "recommended", "jackknife")
_GRID_KEYS = ("band", "features", "rule", "rule_params", "learn_below")


def named_variant(label: str, settings: dict[str, Any], preset: str, seed: int,
                  cut: str = "detectors") -> Variant:  # fmt: skip
    """A configuration's complete settings (:func:`~gesturebot.recognition.configuration`)
    as a sweep variant labelled ``label``: the grid's fields from them, every setting that
    differs from the recogniser's defaults in ``extra``."""
    from ..recognition import Recognizer

    defaults = Recognizer().settings()
    extra = tuple(sorted((k, v) for k, v in settings.items()
                         if k not in _GRID_KEYS and v != defaults.get(k)))  # fmt: skip
    return Variant(settings["band"], settings["features"], settings["rule"],
                   tuple(sorted(dict(settings["rule_params"]).items())), preset, int(seed),
                   settings["learn_below"], cut, extra, label)  # fmt: skip


def parse_rule(text: str) -> tuple[str, dict[str, float]]:
    """``"margin:ratio=0.9,bound=1"`` -> ``("margin", {"ratio": 0.9, "bound": 1.0})``."""
    from ..recognition.configs import parse_rule as parse  # the one parser (live uses it)

    return parse(text)


# -- evaluation -------------------------------------------------------------------------------
_COUNTS = ("commands", "tp", "fp", "fn", "negatives", "negatives_fp", "demonstrations",
           "untaught", "unrecorded")  # fmt: skip


def evaluate(scenario, take: SessionTake, v: Variant) -> dict[str, Any]:
    """Replay one user's session through a recogniser set up as ``v`` (see the module
    docstring); the counts, the confusions and every act's result."""
    start = time.perf_counter()
    replay = scripted_session if v.cut == "scripted" else replay_session
    acts = replay(scenario, take, **v.settings())
    counts = dict.fromkeys(_COUNTS, 0)
    confusions: dict[str, int] = {}
    for r in acts:
        if r["kind"] == "teach":
            counts["demonstrations"] += 1
            continue
        if r["kind"] == "command":
            counts["commands"] += 1
            counts[r["outcome"]] += 1
            counts["unrecorded"] += r["why"] not in (None, "rejected", "not run")
        else:
            counts["negatives"] += 1
            counts["negatives_fp"] += r["outcome"] == "fp"
        if r["outcome"] == "fp":
            key = f"{r['gesture']}->{r['label']}"
            confusions[key] = confusions.get(key, 0) + 1
    taught = {r["expected"] for r in acts if r["kind"] == "teach" and r["taught"]}
    counts["untaught"] = len({r["expected"] for r in acts if r["kind"] == "teach"} - taught)
    return {**asdict(v), "config": v.config, "user": take.user, **counts,
            "confusions": confusions, "acts": acts,
            "seconds": time.perf_counter() - start}  # fmt: skip


def _record_file(scenario, user: int, folder: str) -> str:
    """Record (or find in ``folder``) one user's session; its file's path."""
    from .takesets import cache_path

    record_session(scenario, user, folder)
    return str(cache_path(scenario, user, folder))


def _replay_file(scenario, path: str, variants: list[Variant]) -> list[dict]:
    return _replay_take(scenario, load_session(path), variants)


def _replay_take(scenario, take: SessionTake, variants: list[Variant]) -> list[dict]:
    return [evaluate(scenario, take, v) for v in variants]


def _sum_cells(parts: list[dict]) -> dict:
    """One variant's cells of a population's users, summed."""
    first = parts[0]
    out = {k: v for k, v in first.items() if k not in (*_COUNTS, "confusions", "acts", "user",
                                                       "seconds")}  # fmt: skip
    for k in _COUNTS:
        out[k] = sum(p[k] for p in parts)
    confusions: dict[str, int] = {}
    for p in parts:
        for key, n in p["confusions"].items():
            confusions[key] = confusions.get(key, 0) + n
    out["confusions"] = confusions
    out["seconds"] = sum(p["seconds"] for p in parts)
    out["users"] = [{"user": p["user"] + 1, "acts": p["acts"]} for p in parts]
    return out


# -- running ----------------------------------------------------------------------------------
def run_sweep(scenario, bands: Iterable[int | None], feature_sets: Iterable[str],
              rules: Iterable[str], presets: Iterable[str], seeds: Iterable[int],
              workers: int | None = None, ray: str | None = None,
              cache: str | os.PathLike[str] | None = None, users: int | None = None,
              out=None, learn_below: Iterable[float | None] = (None,),
              cuts: Iterable[str] = ("detectors",),
              named: Iterable[tuple[str, dict[str, Any]]] = ()) -> dict[str, Any]:  # fmt: skip
    """Run the grid (see the module docstring) for a loaded scenario; returns the report:
    ``cells`` (one per variant, summed over a population's users, with every act's
    result per user) and ``table`` (rows summed over seeds, best first)."""
    from ..sensing.features import feature_set

    say = (lambda text: print(text, file=out, flush=True)) if out is not None else (lambda t: None)
    n_users = users or scenario["users"]["count"]
    feature_sets = list(feature_sets)
    for fs in feature_sets:
        feature_set(fs)
    cuts = list(cuts)
    for c in cuts:
        if c not in CUTS:
            raise ValueError(f"unknown cut {c!r}; known: {', '.join(CUTS)}")
    parsed = [parse_rule(text) for text in rules]
    grid = [Variant(None if b is None else int(b), fs, name, tuple(sorted(params.items())),
                    preset, int(seed), None if lb is None else float(lb), cut)
            for preset in presets for seed in seeds for b in bands for fs in feature_sets
            for name, params in parsed for lb in learn_below for cut in cuts]  # fmt: skip
    grid = _with_named(grid, list(named), presets, seeds, cuts)
    populations = sorted({(v.preset, v.seed) for v in grid})
    from ..sim.users import PRESETS

    for preset, _seed in populations:
        if preset not in PRESETS:
            raise ValueError(f"unknown preset {preset!r}; known: {', '.join(PRESETS)}")
    scenarios = {pop: population_scenario(scenario, pop[0], pop[1], n_users)
                 for pop in populations}  # fmt: skip
    workers = workers or os.cpu_count() or 1
    start = time.perf_counter()
    jobs = [(pop, u) for pop in populations for u in range(n_users)]
    by_pop = {pop: [v for v in grid if (v.preset, v.seed) == pop] for pop in populations}
    say(f"gesturebot sweep {scenario.name}: {len(grid)} variants "
        f"({len(populations)} populations × {len(grid) // max(len(populations), 1)} "
        f"recogniser set-ups), {n_users} users each, "
        f"{'Ray ' + ray if ray else f'{workers} local processes'}")  # fmt: skip
    if scenario["world"]["behaviours"]:
        say("  (the sessions are recorded as a dry run: the base does not move, whatever "
            "the scenario's world.behaviours)")  # fmt: skip

    from ..progress import bar

    phases: dict[str, float] = {}
    if ray:
        parts = _run_ray(ray, scenarios, jobs, by_pop, say)
        phases["record_and_replay"] = time.perf_counter() - start
    else:
        folder = str(cache) if cache is not None else tempfile.mkdtemp(prefix="gb-sweep-")
        try:
            say("recording every user's session through the simulated study (a dry run)")
            t0 = time.perf_counter()
            with bar(len(jobs), "sessions recorded", unit="user") as tick:
                paths = pool_map([(_record_file, (scenarios[pop], u, folder))
                                  for pop, u in jobs], workers, tick)  # fmt: skip
            phases["record"] = time.perf_counter() - t0
            say("replaying them through the robot's loop, once per variant")
            t0 = time.perf_counter()
            with bar(len(jobs), "sessions replayed", unit="user") as tick:
                parts = pool_map([(_replay_file, (scenarios[pop], path, by_pop[pop]))
                                  for (pop, _), path in zip(jobs, paths, strict=True)],
                                 workers, tick)  # fmt: skip
            phases["replay"] = time.perf_counter() - t0
        finally:
            if cache is None:
                shutil.rmtree(folder, ignore_errors=True)
    # parts[j][i]: job j's user, variant i of its population
    results = []
    for pop in populations:
        mine = [part for (p_, _), part in zip(jobs, parts, strict=True) if p_ == pop]
        for i, _v in enumerate(by_pop[pop]):
            results.append(_sum_cells([m[i] for m in mine]))
    table = _table(results)
    throughput = _throughput(results, by_pop, populations, phases,
                             "Ray" if ray else workers)  # fmt: skip
    for line in throughput["lines"]:
        say(line)
    return {"scenario": scenario.name, "users": n_users,
            "seconds": time.perf_counter() - start, "cells": results, "table": table,
            "throughput": {k: v for k, v in throughput.items() if k != "lines"}}  # fmt: skip


def _throughput(results: list[dict], by_pop: dict, populations, phases: dict[str, float],
                workers) -> dict[str, Any]:  # fmt: skip
    """Acts recorded and commands scored per second of each phase (wall time, ``workers``
    processes or "Ray"): the figures a sweep's scaling is judged by."""
    acts = scored = 0
    k = 0
    for pop in populations:
        cells = results[k : k + len(by_pop[pop])]
        k += len(by_pop[pop])
        if cells:  # every variant replays the same recorded acts
            c = cells[0]
            acts += c["commands"] + c["negatives"] + c["demonstrations"]
        scored += sum(c["commands"] + c["negatives"] for c in cells)
    out: dict[str, Any] = {"workers": workers, "acts_recorded": acts, "commands_scored": scored}
    out.update({f"{name}_s": seconds for name, seconds in phases.items()})
    lines = []
    if "record" in phases:
        rate = acts / phases["record"] if phases["record"] > 0 else math.inf
        out["acts_recorded_per_s"] = rate
        lines.append(f"  recording: {acts} acts in {phases['record']:.1f} s ({rate:.2f} acts/s, "
                     f"{workers} workers; 0 s when every session came from the cache)")  # fmt: skip
    if "replay" in phases:
        rate = scored / phases["replay"] if phases["replay"] > 0 else math.inf
        out["commands_scored_per_s"] = rate
        lines.append(f"  replay: {scored} commands and negatives scored in "
                     f"{phases['replay']:.1f} s ({rate:.1f} per s, {workers} workers)")  # fmt: skip
    if "record_and_replay" in phases:
        lines.append(f"  Ray: {acts} acts recorded and {scored} scored in "
                     f"{phases['record_and_replay']:.1f} s")  # fmt: skip
    out["lines"] = lines
    return out


def _run_ray(address: str, scenarios, jobs, by_pop, say):
    """The jobs on Ray: a local instance on loopback (``local``; :mod:`.raylocal`), a
    cluster at ``address``, or the instance this process has already joined."""
    try:
        import ray
    except ImportError:
        raise RuntimeError("--ray needs the ray package: pip install -e '.[sweep]'") from None
    if address == "local":
        with loopback_ray() as ray:
            return _on_ray(ray, address, scenarios, jobs, by_pop, say)
    return _on_ray(ray, address, scenarios, jobs, by_pop, say)


def _on_ray(ray, address: str, scenarios, jobs, by_pop, say):
    started = False
    if not ray.is_initialized():
        if address == "local":
            ray.init(
                num_cpus=os.cpu_count(),
                include_dashboard=False,
                log_to_driver=False,
                _node_ip_address=LOOPBACK,
            )
        else:
            ray.init(address=address, log_to_driver=False)
        started = True
    try:
        say(f"  Ray: {ray.cluster_resources().get('CPU', 0):g} CPUs")
        rec, ev = ray.remote(record_session), ray.remote(_replay_take)
        # the session itself goes through the object store: no shared disk is needed
        pending = [ev.remote(scenarios[pop], rec.remote(scenarios[pop], u), by_pop[pop])
                   for pop, u in jobs]  # fmt: skip
        left = list(pending)
        while left:
            _, left = ray.wait(left, num_returns=1)
            say(f"  [{len(pending) - len(left)}/{len(pending)}]")
        return ray.get(pending)
    finally:
        if started:
            ray.shutdown()


def _with_named(grid: list[Variant], named, presets, seeds, cuts) -> list[Variant]:
    """The grid with each named configuration added per population and cut; a grid cell
    with exactly a named configuration's settings takes its name instead of a twin."""
    if not named:
        return grid
    out = list(grid)
    for label, settings in named:
        for preset in presets:
            for seed in seeds:
                for cut in cuts:
                    v = named_variant(label, settings, preset, seed, cut)
                    twin = next((k for k, g in enumerate(out) if not g.label
                                 and (g.preset, g.seed, g.cut) == (v.preset, v.seed, v.cut)
                                 and _full(g) == _full(v)), None)  # fmt: skip
                    if twin is None:
                        out.append(v)
                    else:
                        out[twin] = v
    return out


def _full(v: Variant) -> dict[str, Any]:
    """A variant's complete recogniser settings (over the recogniser's defaults)."""
    from ..recognition import Recognizer

    return Recognizer(**v.settings()).settings()


def _table(results: list[dict]) -> list[dict]:
    """One row per recogniser set-up and preset, summed over seeds, best first (the
    detectors' rows, then the scripted diagnostic's)."""
    rows: dict[tuple, dict] = {}
    for c in results:
        key = (c["config"], c["preset"])
        row = rows.setdefault(key, {"config": c["config"], "preset": c["preset"], "band": c["band"],
                                    "features": c["features"], "rule": c["rule"],
                                    "rule_params": dict(c["rule_params"]),
                                    "learn_below": c["learn_below"], "cut": c["cut"],
                                    "label": c.get("label", ""),
                                    "extra": dict(c.get("extra") or ()),
                                    "seeds": [], **dict.fromkeys(_COUNTS, 0)})  # fmt: skip
        row["seeds"].append(c["seed"])
        for k in _COUNTS:
            row[k] += c[k]
    for row in rows.values():
        row["fp_all"] = row["fp"] + row["negatives_fp"]  # the one false-positive column
        # every act the robot got wrong: a command missed or answered with another
        # behaviour, a behaviour run that nobody asked for (the ranking's first column)
        row["wrong"] = row["commands"] - row["tp"] + row["negatives_fp"]
        row["tp_rate"] = row["tp"] / row["commands"] if row["commands"] else math.nan
        row["negatives_fp_rate"] = (row["negatives_fp"] / row["negatives"]
                                    if row["negatives"] else math.nan)  # fmt: skip
    # the robot's cut first; the scripted diagnostic's rows after them, ranked alike
    return sorted(rows.values(), key=lambda r: (r["cut"] != "detectors", r["wrong"], r["fp_all"],
                                                -r["tp_rate"], r["config"]))  # fmt: skip


def format_table(report: dict) -> str:
    """The table as Markdown."""
    lines = ["| rank | configuration | R | features | rule | cut | preset | seeds | commands | "
             "true positives | acts wrong | false positives, negatives included | "
             "of which commands | negatives accepted |",
             "|" + " --- |" * 14]  # fmt: skip
    for k, row in enumerate(report["table"], start=1):
        params = ",".join(f"{a}={b:g}" for a, b in row["rule_params"].items())
        rule = row["rule"] + (f" ({params})" if params else "")
        if row["learn_below"] is not None:
            rule += f", learning J < {row['learn_below']:g}"
        extra = row.get("extra") or {}
        if extra:
            rule += ", " + ", ".join(f"{a} {b}" for a, b in extra.items())
        neg = (f"{row['negatives_fp']}/{row['negatives']} ({100 * row['negatives_fp_rate']:.1f} %)"
               if row["negatives"] else "—")  # fmt: skip
        lines.append(f"| {k} | {row.get('label') or '—'} | {row['band']} | {row['features']} | "
                     f"{rule} | {row['cut']} | {row['preset']} | "
                     f"{','.join(map(str, row['seeds']))} | {row['commands']} | "
                     f"{100 * row['tp_rate']:.1f} % | **{row['wrong']}** | {row['fp_all']} | "
                     f"{row['fp']} | {neg} |")  # fmt: skip
    return "\n".join(lines)


def verdicts(
    report: dict, chosen: str = "recommended", against: Sequence[str] = ("paper", "jackknife")
) -> list[str]:
    """Per preset, whether ``chosen`` loses to each of ``against`` (docs/sweep.md): it does
    not lose when it gets no more acts wrong, and — against the paper's method — runs no
    more behaviours that nobody asked for. One line each."""
    rows = {(r.get("label"), r["preset"]): r for r in report["table"] if r["cut"] == "detectors"}
    out = []
    for preset in sorted({p for _, p in rows}):
        mine = rows.get((chosen, preset))
        if mine is None:
            continue
        for other in against:
            theirs = rows.get((other, preset))
            if theirs is None:
                continue
            holds = mine["wrong"] <= theirs["wrong"] and (
                other != "paper" or mine["fp_all"] <= theirs["fp_all"]
            )
            out.append(f"{chosen} vs {other} ({preset}): {mine['wrong']} vs {theirs['wrong']} "
                       f"acts wrong, {mine['fp_all']} vs {theirs['fp_all']} behaviours nobody "
                       f"asked for — {'does not lose' if holds else 'LOSES'}")  # fmt: skip
    return out


def _is_papers_method(row: dict) -> bool:
    """The paper's band, features and rule, with the rule's own parameters."""
    from ..recognition.recognizer import DEFAULT_BAND
    from ..sensing.features import DEFAULT_FEATURES

    return (row["band"] == DEFAULT_BAND and row["features"] == DEFAULT_FEATURES
            and row["rule"] == "paper" and not row["rule_params"]
            and row["learn_below"] is None and row["cut"] == "detectors")  # fmt: skip


def _summary(what: str, row: dict) -> str:
    return (f"{what}: {row['config']} ({row['preset']}): {100 * row['tp_rate']:.1f} % true "
            f"positives over {row['commands']} commands, {row['wrong']} acts wrong, "
            f"{row.get('fp_all', row['fp'])} false positives (negatives included; "
            f"{row['fp']} of them commands)")  # fmt: skip


def main_sweep(args) -> int:
    """CLI glue: ``gesturebot sweep``."""
    from ..recognition.configs import config_from_text, parse_setting
    from .scenario import load_scenario, parse_band

    scenario = load_scenario(args.scenario)
    presets, seeds = population_choice(scenario, args.preset, args.seeds)
    report = run_sweep(
        scenario,
        bands=[parse_band(b) for b in args.band.split(",")],
        feature_sets=args.features.split(","),
        rules=args.rule,
        presets=presets,
        seeds=seeds,
        learn_below=[
            parse_setting("learn_below", x, "--learn-below")["learn_below"]
            for x in args.learn_below.split(",")
        ],
        cuts=[c.strip() for c in args.cut.split(",")],
        workers=args.workers,
        ray=args.ray,
        cache=args.cache,
        users=args.users,
        out=sys.stdout,
        named=[
            config_from_text(t)
            for t in ((() if args.no_named else NAMED) + tuple(args.config or []))
        ],
    )
    text = format_table(report)
    print("\n" + text)
    summary = [_summary("best", report["table"][0])]
    paper = [r for r in report["table"] if _is_papers_method(r)]
    if paper:
        summary.append(_summary("the paper's method", paper[0]))
    summary += verdicts(report)
    text += "\n\n" + "\n".join(summary)
    print("\n" + "\n".join(summary) + f"\n({report['seconds']:.0f} s)")
    folder = Path(args.out or f"runs/sweep-{scenario.name}")
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "sweep.json").write_text(json.dumps(report, indent=1, default=str))
    (folder / "sweep.md").write_text(text + "\n")
    figs = write_sweep_figures(report, folder)
    print(f"wrote {folder / 'sweep.md'}, {folder / 'sweep.json'}"
          + "".join(f", {f}" for f in figs))  # fmt: skip
    return 0


def _point_label(row: dict) -> str:
    if row.get("label"):
        return row["label"]
    params = ",".join(f"{a}={b:g}" for a, b in row["rule_params"].items())
    return f"R{row['band']} {row['features']} {row['rule']}" + (f"({params})" if params else "")


def write_sweep_figures(report: dict, folder: Path) -> list[str]:
    """``sweep_<preset>.png`` per preset: every configuration of the robot's cut as a point
    (negatives accepted against true positives), the paper's method marked; the names
    written (none without negatives in the protocol or without matplotlib)."""
    try:
        from ..figures import save, sweep_figure
    except ImportError:
        return []
    written = []
    rows = [r for r in report["table"] if r["cut"] == "detectors" and r["negatives"]]
    for preset in sorted({r["preset"] for r in rows}):
        pts = [{"label": _point_label(r), "tp": 100 * r["tp_rate"],
                "negatives": 100 * r["negatives_fp_rate"], "paper": _is_papers_method(r)}
               for r in rows if r["preset"] == preset]  # fmt: skip
        name = f"sweep_{preset}.png"
        fig = sweep_figure(pts, f"{report['scenario']}, {preset} users: true positives "
                           "against negatives accepted, one point per configuration")  # fmt: skip
        save(fig, folder / name)
        written.append(name)
    return written


def ray_node_scaling(scenario, users: int = 10, nodes: Sequence[int] = (1, 2),
                     out=None) -> dict[str, Any]:  # fmt: skip
    """A sweep's throughput on a Ray cluster of 1, then 2, … nodes of one CPU each, on this
    machine (``ray.cluster_utils.Cluster``: every node its own raylet and object store, as
    on separate machines, only nearer): the paper's recogniser over ``users`` simulated
    novices of ``scenario``, every session recorded and replayed on the cluster. Returns
    ``{"nodes": [...], "alive": [...], "acts": [...], "seconds": [...], "acts_per_s": [...],
    "speedup": [...]}`` (``alive``: the nodes Ray counted alive in each run; speedup
    against the first size)."""
    try:
        from ray.cluster_utils import Cluster
    except ImportError:
        raise RuntimeError("bench-ray needs the ray package: pip install -e '.[sweep]'") from None
    with loopback_ray() as ray:
        return _node_scaling(ray, Cluster, scenario, users, nodes, out)


def _node_scaling(ray, Cluster, scenario, users, nodes, out) -> dict[str, Any]:
    say = (lambda text: print(text, file=out, flush=True)) if out is not None else (lambda t: None)
    if ray.is_initialized():
        raise RuntimeError("bench-ray starts its own cluster: Ray is already initialised here")
    sizes = sorted(set(int(n) for n in nodes))
    if not sizes or sizes[0] < 1:
        raise ValueError(f"nodes must be ≥ 1, got {list(nodes)!r}")
    # every node on loopback (loopback_ray's mode: Ray gives each node 127.0.0.1)
    cluster = Cluster(initialize_head=True,
                      head_node_args={"num_cpus": 1, "include_dashboard": False})  # fmt: skip
    report: dict[str, Any] = {"users": users, "nodes": [], "seconds": [], "acts_per_s": [],
                              "speedup": []}  # fmt: skip
    try:
        for size in sizes:
            while len(cluster.list_all_nodes()) < size:
                cluster.add_node(num_cpus=1)
            cluster.wait_for_nodes()
            ray.init(address=cluster.address, log_to_driver=False)
            try:
                alive = sum(1 for n in ray.nodes() if n.get("Alive"))
                t0 = time.perf_counter()
                rep = run_sweep(scenario, [10], ["paper"], ["paper"], ["novice"], [0],
                                ray=cluster.address, users=users)  # fmt: skip
                seconds = time.perf_counter() - t0
            finally:
                ray.shutdown()
            acts = rep["throughput"]["acts_recorded"]
            report["nodes"].append(size)
            report.setdefault("alive", []).append(alive)
            report.setdefault("acts", []).append(acts)
            report["seconds"].append(seconds)
            report["acts_per_s"].append(acts / seconds)
            report["speedup"].append(report["seconds"][0] / seconds)
            say(f"  {size} node(s) of 1 CPU: {acts} acts of {users} users recorded and replayed "
                f"in {seconds:.1f} s ({acts / seconds:.2f} acts/s, "
                f"{report['speedup'][-1]:.2f}x {sizes[0]} node(s))")  # fmt: skip
    finally:
        cluster.shutdown()
    return report
