"""``gesturebot evaluate``: recognisers judged on recorded takes of people.

Given takes labelled with the person and the gesture (a folder,
:func:`gesturebot.sensing.takefolder.load_takes`; or the simulated people of a scenario,
:func:`simulated_takes`), each configuration of the recogniser is run through three
protocols (a fourth, ``ceiling``, when asked for), per person, each person with a fresh recogniser:

* **one-shot** — teach the first take of each gesture; classify its second take (one
  command per gesture and person) and every negative, learning nothing;
* **stream** — teach the first take of each gesture; then present all the person's other
  takes, of every gesture and the negatives, in a random order (seeded by ``seed`` and the
  person) through ``recognize(learn=True)``; and the same order with ``learn=False``, the
  control (``stream, no learning``); and, for a configuration that can learn
  (``max_examples`` above 1), the same order with an oracle for a teacher (``stream, right
  answers learned``): nothing is learned by the recogniser's own policy (its guards are not
  asked), but every command it accepts with its true label is learned
  (``Recognizer.learn``, the configuration's cap and replacement policy applying), and
  nothing else — no negative, no wrong answer, no rejected command. A reference for
  policies that choose which accepted inputs to learn: what learning every right answer
  and nothing else gives with this matcher and acceptance. Not an upper bound: learning is
  not monotone (a learned example can draw other gestures' inputs and negatives), so a
  policy that skips some right answers could do better;
* **paper** — the paper's §V: teach the first take of each gesture, then up to four more of
  each, round by round (every gesture's next take in teaching order), learning online; no
  negatives;
* **ceiling** (only when asked for) — what online learning could give at most: the k-th
  command of every gesture is classified with the person's demonstration *and every other
  command* of every gesture already stored (one library per k, each take learned through
  ``learn``, ``max_examples`` raised to hold them all), learning nothing; the negatives
  once, against the library of k = 1. No learning policy can store more of the person's
  own takes than this, so its "another cut-off of J" table bounds what any policy on that
  matcher reaches at few accepted negatives.

A command is a **true positive** when its own gesture is accepted, a **false positive**
when another gesture is, a **false negative** when nothing is; a negative is **accepted**
when any gesture is. A take the features cannot be computed from (the tracker lost the
person, fewer than two samples, too long) counts as a false negative (a command) or a
rejection (a negative) and is counted in ``unusable``.

Outputs (``--out``, default ``runs/evaluate``): ``report.md`` (the tables, among them
:func:`operating_point`'s: what another cut-off of J would reach in the runs that learn
nothing, :func:`~.cueoracle.cue_oracle`'s: what a rejection that sees many cues could reach
in them, and "What learning adds": the stream's runs side by side, gains over the
control), ``report.json`` (every trial: person, truth, answer, the candidate and its J, J
of the true gesture, examples stored, the k-th showing; each run's ``operating_point`` and
``cue_oracle``; the takes' :func:`length_spread`), and figures when matplotlib is
installed: ``fig4.png`` (J of the true gesture against its number of stored examples, the
paper's Fig. 4), ``kth.png`` (true positives of the k-th showing) and ``learning.png``
(true positives along the stream: one colour per configuration, with learning solid,
without dashed, with the oracle teacher dotted);
``rejection_<protocol>.png`` (true positives against negatives accepted, J's cut-off and
the cue oracle's) for the runs that learn nothing.
"""

from __future__ import annotations

import contextlib
import json
import math
import re
import time
import zlib
from collections import defaultdict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..recognition import Recognizer, configuration
from ..sensing.features import feature_set
from ..sensing.features import features as compute_features
from ..sensing.takefolder import LabelledTake, is_negative, load_takes
from .cueoracle import NEGATIVES_RATE, cue_oracle, j_scores, score_point, trial_cues
from .sensorstats import take_statistics

__all__ = [
    "DEFAULT_PROTOCOLS",
    "NEGATIVES_RATE",
    "ORDERS",
    "PROTOCOLS",
    "RIGHT_ONLY",
    "STREAM_RUNS",
    "Config",
    "default_configs",
    "evaluate_takes",
    "length_spread",
    "main_evaluate",
    "operating_point",
    "report_markdown",
    "sensor_lines",
    "simulated_takes",
    "summarise",
]  # fmt: skip

#: Every protocol; :data:`DEFAULT_PROTOCOLS` are run unless others are asked for.
PROTOCOLS = ("one-shot", "stream", "paper", "ceiling")
#: ``run_protocol``'s ``learn`` for the stream's oracle teacher: right answers learned only.
RIGHT_ONLY = "right answers learned"
#: The stream's runs: how each learns and the name its results go by.
STREAM_RUNS = ((True, "stream"), (False, "stream, no learning"),
               (RIGHT_ONLY, f"stream, {RIGHT_ONLY}"))  # fmt: skip
DEFAULT_PROTOCOLS = ("one-shot", "stream", "paper")
#: The stream's orders (:func:`run_protocol`): ``first`` (the default) and ``drawn``.
ORDERS = ("first", "drawn")
#: Commands per gesture the paper's protocol presents after the demonstration (§V).
PAPER_COMMANDS = 4


@dataclass(frozen=True)
class Config:
    """A named recogniser configuration: ``Recognizer(**settings)``."""

    name: str
    settings: Mapping[str, Any]

    @property
    def features(self) -> str:
        return str(self.settings.get("features", "paper"))

    def recognizer(self, max_examples: int | None = None) -> Recognizer:
        """A fresh recogniser of these settings (``max_examples`` at least this if given)."""
        kw = dict(self.settings)
        if max_examples is not None:
            kw["max_examples"] = max(int(kw.get("max_examples", max_examples)), max_examples)
        kw["exact_costs"] = True  # J of the true gesture, for Fig. 4
        kw["clock"] = _Clock()
        return Recognizer(**kw)


class _Clock:
    """A counter for the recogniser's time stamps: runs replay exactly."""

    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        self.t += 1.0
        return self.t


def default_configs() -> list[Config]:
    """The paper's method, the project's recommended configuration and the peer
    (Jackknife as implemented here), always shown side by side."""
    return [Config(n, configuration(n)) for n in ("paper", "recommended", "jackknife")]


def _features(take: LabelledTake, name: str, cache: dict) -> np.ndarray | None:
    key = (id(take), name)
    if key not in cache:
        try:
            cache[key] = compute_features(list(take.frames), name)
        except ValueError:
            cache[key] = None
    return cache[key]


def _person_rng(seed: int, person: str) -> np.random.Generator:
    return np.random.default_rng(zlib.crc32(f"{seed}:{person}".encode()))


def _by_person(takes: Sequence[LabelledTake]) -> dict[str, dict[str, list[LabelledTake]]]:
    out: dict[str, dict[str, list[LabelledTake]]] = {}
    for t in takes:
        out.setdefault(t.person, {}).setdefault(t.label, []).append(t)
    return out


def _trial(rec: Recognizer, take: LabelledTake, seq: np.ndarray | None, learn: bool | str,
           kth: int, position: int, cues: bool = True) -> dict[str, Any]:  # fmt: skip
    """One decision. ``learn``: True, the recogniser's own policy (``recognize(learn=True)``);
    False, nothing learned; :data:`RIGHT_ONLY`, the oracle teacher (module docstring): the
    input is learned iff it was accepted with its true label (the recogniser's guards,
    ``learn_margin`` and ``learn_below``, are not asked). ``cues``: describe a decision
    that learned nothing for the cue oracle."""
    if learn == RIGHT_ONLY:
        # no cues: learning follows, so the library will not stay as the decision saw it
        out = _trial(rec, take, seq, False, kth, position, cues=False)
        if out["answer"] is not None and out["answer"] == out["truth"]:
            cost = math.nan if out["cost"] is None else out["cost"]
            with contextlib.suppress(ValueError):
                out["learned"] = rec.learn(take.label, seq, cost) is not None
        return out
    truth = None if take.negative else take.label
    stored = len(rec.examples(truth)) if truth in rec else 0
    row = {"person": take.person, "truth": take.label, "negative": take.negative,
           "source": take.source, "kth": kth, "position": position, "stored": stored}  # fmt: skip
    unusable = {**row, "answer": None, "candidate": None, "cost": None, "true_cost": None,
                "learned": False, "unusable": True}  # fmt: skip
    if seq is None:
        return unusable
    try:
        r = rec.recognize(seq, learn=learn)
    except ValueError:  # too long or too short for the recogniser
        return unusable
    tc = r.costs.get(truth) if truth is not None else None
    out = {**row, "answer": r.label, "candidate": r.candidate, "cost": _num(r.cost),
           "true_cost": _num(tc), "learned": r.learned is not None,
           "unusable": False}  # fmt: skip
    if cues and not learn and r.nearest is not None:  # the library is as it was: describe it
        example = rec.examples(r.nearest.label)[r.nearest.index].sequence
        exact = {g: v for g, v in r.costs.items() if g in r.exact}  # not lower bounds
        out["cues"] = trial_cues(seq, example, r.candidate, r.cost, exact)
    return out


def _num(v) -> float | None:
    return None if v is None or not math.isfinite(float(v)) else float(v)


def _teach(rec: Recognizer, gestures: Mapping[str, list[LabelledTake]], name: str, cache):
    """Each gesture's first take taught (negatives left out); the labels taught."""
    chosen = [(label, ts[0]) for label, ts in gestures.items() if not is_negative(label)]
    return _teach_takes(rec, chosen, name, cache)


def _drawn(
    seed: int, index: int, gestures: Mapping[str, list[LabelledTake]]
) -> tuple[list[tuple[str, LabelledTake]], list[LabelledTake]]:
    """The ``drawn`` stream order of the person at ``index`` (people sorted): with
    ``rng = numpy.random.default_rng([seed, index])``, each gesture (sorted) draws
    ``rng.permutation`` of its takes (in file order); the first drawn is taught, the rest,
    then the negatives (sorted, file order), are presented in ``rng.permutation`` order.
    Returns (the takes to teach, as (label, take), the takes to present)."""
    rng = np.random.default_rng([seed, index])
    teach, rest = [], []
    for label in sorted(g for g in gestures if not is_negative(g)):
        ts = gestures[label]
        perm = rng.permutation(len(ts)).tolist()
        teach.append((label, ts[perm[0]]))
        rest += [ts[k] for k in perm[1:]]
    rest += [t for label in sorted(g for g in gestures if is_negative(g)) for t in gestures[label]]
    return teach, [rest[k] for k in rng.permutation(len(rest)).tolist()]


def _teach_takes(
    rec: Recognizer, chosen: Sequence[tuple[str, LabelledTake]], name: str, cache
) -> list[str]:
    """Each (label, take) of ``chosen`` taught, unless its features cannot be computed or
    the recogniser refuses them; the labels taught."""
    taught = []
    for label, take in chosen:
        seq = _features(take, name, cache)
        if seq is None:
            continue
        try:
            rec.teach(label, seq)
        except ValueError:
            continue
        taught.append(label)
    return taught


def run_protocol(protocol: str, config: Config, takes: Sequence[LabelledTake], seed: int = 0,
                 learn: bool | str = True, cache: dict | None = None, order: str = "first"
                 ) -> list[dict[str, Any]]:  # fmt: skip
    """Every trial of ``protocol`` for ``config`` over ``takes`` (module docstring).
    ``learn`` (the stream only): True, the recogniser's policy; False, the control;
    :data:`RIGHT_ONLY`, the oracle teacher (right answers learned, nothing else). A
    trial decided without learning (one-shot, ceiling, the stream with ``learn=False``)
    also carries ``cues``, :func:`~.cueoracle.trial_cues` of its decision (when it has a
    nearest example; None when its J is not finite), which :func:`evaluate_takes` gives
    to the cue oracle and leaves out of the report. ``order`` (the stream only, one of
    :data:`ORDERS`): ``first``, the first take of each gesture taught and the rest in a
    random order; ``drawn``, the teaching take drawn too (:func:`_drawn`)."""
    if order not in ORDERS:
        raise ValueError(f"unknown order {order!r}; known: {', '.join(ORDERS)}")
    cache = {} if cache is None else cache
    trials = []
    people = _by_person(takes)
    index = {p: k for k, p in enumerate(sorted(people))}
    for person, gestures in people.items():
        if protocol == "ceiling":
            trials += _ceiling(config, person, gestures, cache)
            continue
        rec = config.recognizer()
        if protocol == "stream" and order == "drawn":
            chosen, drawn_order = _drawn(seed, index[person], gestures)
            taught = _teach_takes(rec, chosen, config.features, cache)
        else:
            taught = _teach(rec, gestures, config.features, cache)
        negatives = [t for label, ts in gestures.items() if is_negative(label) for t in ts]
        if protocol == "stream" and order == "drawn":
            presented = [t for t in drawn_order if t.negative or t.label in taught]
            learn_now = learn
        elif protocol == "one-shot":
            presented = [ts[1] for label, ts in gestures.items() if label in taught and len(ts) > 1]
            presented += negatives
            learn_now = False
        elif protocol == "stream":
            presented = [t for label, ts in gestures.items() if label in taught for t in ts[1:]]
            presented += negatives
            perm = _person_rng(seed, person).permutation(len(presented))
            presented = [presented[i] for i in perm]
            learn_now = learn
        elif protocol == "paper":
            presented = [gestures[label][k] for k in range(1, PAPER_COMMANDS + 1)
                     for label in taught if len(gestures[label]) > k]  # fmt: skip
            learn_now = True
        else:
            raise ValueError(f"unknown protocol {protocol!r}; known: {', '.join(PROTOCOLS)}")
        shown: dict[str, int] = defaultdict(int)
        for position, take in enumerate(presented):
            shown[take.label] += 1
            seq = _features(take, config.features, cache)
            trials.append(_trial(rec, take, seq, learn_now, shown[take.label], position))
        for t in trials[len(trials) - len(presented) :]:
            t["length"] = len(presented)
    return trials


def _ceiling(config: Config, person: str, gestures: Mapping[str, list[LabelledTake]],
             cache: dict) -> list[dict[str, Any]]:  # fmt: skip
    """The ceiling protocol's trials of one person (module docstring)."""
    commands = {label: ts for label, ts in gestures.items() if not is_negative(label)}
    negatives = [t for label, ts in gestures.items() if is_negative(label) for t in ts]
    showings = max((len(ts) - 1 for ts in commands.values()), default=0)
    trials: list[dict[str, Any]] = []
    for k in range(1, showings + 1):
        rec = config.recognizer(max_examples=max(len(ts) for ts in commands.values()))
        taught = set(_teach(rec, commands, config.features, cache))
        for label in taught:
            for j, take in enumerate(commands[label][1:], start=1):
                seq = _features(take, config.features, cache)
                if j != k and seq is not None:
                    with contextlib.suppress(ValueError):  # too long or too short
                        rec.learn(label, seq)
        queries = [ts[k] for label, ts in commands.items() if label in taught and len(ts) > k]
        queries += negatives if k == 1 else []
        for take in queries:
            seq = _features(take, config.features, cache)
            trials.append(_trial(rec, take, seq, False, k, len(trials)))
    for t in trials:
        t["length"] = len(trials)
    return trials


def summarise(trials: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Counts and rates of a list of trials: commands, TP, FP, FN, negatives accepted,
    false positives in the first and second half of each person's sequence, the
    confusion matrix, TP by k-th showing, mean J of the true gesture by examples stored."""
    cmds = [t for t in trials if not t["negative"]]
    negs = [t for t in trials if t["negative"]]
    tp = sum(t["answer"] == t["truth"] for t in cmds)
    fp = sum(t["answer"] is not None and t["answer"] != t["truth"] for t in cmds)
    na = sum(t["answer"] is not None for t in negs)
    half = [0, 0]
    for t in trials:
        wrong = t["answer"] is not None and t["answer"] != t["truth"]
        if wrong:
            half[int(t["position"] >= t.get("length", 0) / 2)] += 1
    confusion: dict[str, dict[str, int]] = {}
    for t in trials:
        row = confusion.setdefault("negative" if t["negative"] else t["truth"], {})
        key = t["answer"] if t["answer"] is not None else "(none)"
        row[key] = row.get(key, 0) + 1
    kth: dict[int, list[int]] = defaultdict(lambda: [0, 0])
    for t in cmds:
        kth[t["kth"]][0] += t["answer"] == t["truth"]
        kth[t["kth"]][1] += 1
    fig4: dict[int, list[float]] = defaultdict(list)
    for t in cmds:
        if t["true_cost"] is not None:
            fig4[t["stored"]].append(t["true_cost"])
    n = max(len(cmds), 1)
    return {
        "commands": len(cmds), "tp": tp, "fp": fp, "fn": len(cmds) - tp - fp,
        "tp_rate": tp / n, "fp_rate": fp / n, "fn_rate": (len(cmds) - tp - fp) / n,
        "negatives": len(negs), "negatives_accepted": na,
        "negatives_rate": na / max(len(negs), 1),
        "false_positives_first_half": half[0], "false_positives_second_half": half[1],
        "unusable": sum(t["unusable"] for t in trials),
        "confusion": confusion,
        "kth": {k: {"tp": v[0], "of": v[1]} for k, v in sorted(kth.items())},
        "fig4": {k: {"mean_j": float(np.mean(v)), "n": len(v)} for k, v in sorted(fig4.items())},
        "persons": len({t["person"] for t in trials}),
    }  # fmt: skip


def operating_point(trials: Sequence[Mapping[str, Any]],
                    negatives_rate: float = NEGATIVES_RATE) -> dict[str, Any]:  # fmt: skip
    """What the same recogniser would reach with its cut-off of J moved: a take is accepted
    iff its candidate's J is below ``c`` (1 for the paper's rule; every template's
    threshold × c). For a run that learned nothing (one-shot, stream without learning),
    where the cut-off changes no later decision. Two cut-offs: the highest that accepts at
    most ``negatives_rate`` of the negatives (its true and false positives among
    commands), and the highest that also takes no command for another gesture (its true
    positives); and ``nearest``, the commands whose candidate is their own gesture (no
    rejection at all: the 1-NN's accuracy). Cut-offs of None: no limit (nothing to stay
    below)."""
    point = score_point(trials, *j_scores(trials), negatives_rate)
    cmds = [t for t in trials if not t["negative"]]
    nearest = sum(t.get("candidate") is not None and t["candidate"] == t["truth"] for t in cmds)
    n = max(len(cmds), 1)
    return {"negatives_rate": negatives_rate, "negatives_allowed": point["negatives_allowed"],
            "cutoff": _num(-point["cut"]), "tp": point["tp"], "fp": point["fp"],
            "tp_rate": point["tp_rate"], "cutoff_zero_fp": _num(-point["cut_zero_fp"]),
            "tp_zero_fp": point["tp_zero_fp"], "tp_zero_fp_rate": point["tp_zero_fp_rate"],
            "nearest": nearest, "nearest_rate": nearest / n}  # fmt: skip


def evaluate_takes(takes: Sequence[LabelledTake], configs: Sequence[Config],
                   protocols: Sequence[str] = DEFAULT_PROTOCOLS, seed: int = 0,
                   progress: Callable[[str], None] | None = None,
                   timing: dict[str, float] | None = None,
                   order: str = "first") -> dict[str, Any]:  # fmt: skip
    """Run every protocol for every configuration; the report as a dict (report.json: the
    same takes, configurations, seed and ``order`` give the same dict). ``timing``, if
    given, receives each run's wall time, s (kept out of the report, so that it is
    byte-identical). ``order``: the stream's (:func:`run_protocol`)."""
    if order not in ORDERS:
        raise ValueError(f"unknown order {order!r}; known: {', '.join(ORDERS)}")
    for p in protocols:
        if p not in PROTOCOLS:
            raise ValueError(f"unknown protocol {p!r}; known: {', '.join(PROTOCOLS)}")
    cache: dict = {}
    results = []
    runs = []
    for c in configs:
        learns = c.recognizer().max_examples > 1  # else the oracle teacher learns nothing
        for p in protocols:
            if p != "stream":
                runs.append((c, p, True, p))
                continue
            runs += [(c, p, learn, name) for learn, name in STREAM_RUNS
                     if learn != RIGHT_ONLY or learns]  # fmt: skip
    for k, (c, p, learn, name) in enumerate(runs, start=1):
        t0 = time.perf_counter()
        trials = run_protocol(p, c, takes, seed, learn, cache, order)
        summary = summarise(trials)
        # nothing learned: another cut-off changes nothing else
        if p in ("one-shot", "ceiling") or learn is False:
            summary["operating_point"] = operating_point(trials)
            summary["cue_oracle"] = cue_oracle(trials)
        for t in trials:  # the cues are the oracle's; report.json keeps the decisions
            t.pop("cues", None)
        results.append({"config": c.name, "settings": dict(c.settings), "protocol": name,
                        "summary": summary, "trials": trials})  # fmt: skip
        if timing is not None:
            timing[f"{c.name}, {name}"] = round(time.perf_counter() - t0, 3)
        if progress:
            s = results[-1]["summary"]
            progress(
                f"[{k}/{len(runs)}] {c.name:<12} {name:<29} TP {100 * s['tp_rate']:5.1f} % "
                f"FP {s['fp']} negatives {s['negatives_accepted']}/{s['negatives']}"
            )
    labels = sorted({t.label for t in takes})
    return {
        "persons": len({t.person for t in takes}),
        "takes": len(takes),
        "labels": labels,
        "seed": seed,
        "order": order,
        "length_spread": length_spread(takes),
        "sensor": take_statistics(takes),
        "results": results,
    }


def length_spread(takes: Sequence[LabelledTake]) -> dict[str, Any] | None:
    """How much one person's takes of one gesture differ in length: over every pair of
    them (negatives left out), the longer's duration over the shorter's, minus 1 —
    ``median``, ``p95`` and ``max`` (0.21: the longer lasts 21 % more), and ``pairs``. A
    duration is the take's last frame's stamp minus its first's (s); takes of one frame,
    or whose duration is not a positive number, are left out (they make no pair). None
    without a pair. Comparable across folders and simulated people: issue 23's held-back
    real people gave a median of 21 %, at most 79 % (read as this ratio)."""
    durations: dict[tuple[str, str], list[float]] = defaultdict(list)
    for t in takes:
        if not t.negative and len(t.frames) > 1:
            d = float(t.frames[-1].stamp - t.frames[0].stamp)
            if d > 0 and math.isfinite(d):
                durations[(t.person, t.label)].append(d)
    ratios = [max(a, b) / min(a, b) - 1.0 for ds in durations.values()
              for i, a in enumerate(ds) for b in ds[i + 1 :]]  # fmt: skip
    if not ratios:
        return None
    r = np.asarray(ratios)
    return {"pairs": len(ratios), "median": float(np.median(r)),
            "p95": float(np.percentile(r, 95)), "max": float(r.max())}  # fmt: skip


def _spread_line(spread: Mapping[str, Any] | None) -> list[str]:
    if not spread:
        return []
    return [f"One person's takes of one gesture differ in length by a median of "
            f"{_pct(spread['median'])} (95th percentile {_pct(spread['p95'])}, at most "
            f"{_pct(spread['max'])}; the longer's duration over the shorter's, "
            f"{spread['pairs']} pairs).", ""]  # fmt: skip


def _pct(v: float) -> str:
    return f"{100 * v:.1f} %"


def _cut(v: float | None) -> str:
    return "none" if v is None else f"{v:.3f}"


def report_markdown(rep: Mapping[str, Any], title: str = "Evaluation on recorded takes") -> str:
    """The tables of a report (see the module docstring)."""
    source = f" from {rep['source']}" if rep.get("source") else ""
    out = [f"# {title}", "",
           f"{rep['takes']} takes of {rep['persons']} people{source}, {len(rep['labels'])} "
           f"labels (negatives: labels `negative…`); stream order seed {rep['seed']} "
           f"({rep.get('order', 'first')}).", "",
           *_spread_line(rep.get("length_spread")),
           "| configuration | protocol | commands | true positives | false positives | "
           "false negatives | negatives accepted | FP first half → second | unusable |",
           "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]  # fmt: skip
    for r in rep["results"]:
        s = r["summary"]
        # one-shot shows the commands, then the negatives: its halves would compare the two
        first, second = s["false_positives_first_half"], s["false_positives_second_half"]
        halves = "—" if r["protocol"] in ("one-shot", "ceiling") else f"{first} → {second}"
        out.append(f"| {r['config']} | {r['protocol']} | {s['commands']} | {_pct(s['tp_rate'])} "
                   f"({s['tp']}) | {_pct(s['fp_rate'])} ({s['fp']}) | {_pct(s['fn_rate'])} | "
                   f"{s['negatives_accepted']}/{s['negatives']} ({_pct(s['negatives_rate'])}) | "
                   f"{halves} | {s['unusable']} |")  # fmt: skip
    points = [r for r in rep["results"] if "operating_point" in r["summary"]]
    if points:
        rate = points[0]["summary"]["operating_point"]["negatives_rate"]
        out += ["", "## Another cut-off of J (runs that learn nothing)", "",
                f"The same recogniser with every threshold × c (accepted iff J < c): the "
                f"highest c accepting at most {_pct(rate)} of the negatives, and the highest "
                "that also takes no command for another gesture; and, rejecting nothing, the "
                "commands whose nearest gesture is their own.", "",
                f"| configuration | protocol | c (≤ {_pct(rate)} negatives) | true positives | "
                "false positives | c (and 0 false positives) | true positives | "
                "nearest is right |",
                "| --- | --- | --- | --- | --- | --- | --- | --- |"]  # fmt: skip
        for r in points:
            o = r["summary"]["operating_point"]
            out.append(f"| {r['config']} | {r['protocol']} | {_cut(o['cutoff'])} | "
                       f"{_pct(o['tp_rate'])} ({o['tp']}) | {o['fp']} | "
                       f"{_cut(o['cutoff_zero_fp'])} | {_pct(o['tp_zero_fp_rate'])} "
                       f"({o['tp_zero_fp']}) | {_pct(o['nearest_rate'])} |")  # fmt: skip
    oracles = [r for r in rep["results"] if r["summary"].get("cue_oracle")]
    if oracles:
        b0 = oracles[0]["summary"]["cue_oracle"]
        out += ["", "## A rejection that sees many cues (runs that learn nothing; an oracle)",
                "",
                "How the input differs from the example it is nearest to (the cues: J, the "
                "margin, the length ratio and per joint of the features the path, extent, "
                "centroid, first and last frames and the example's own path) into a logistic "
                f"regression trained on the other people's trials ({b0['folds']} folds by "
                "person; it learns from labelled negatives, which the robot does not have: "
                "an oracle, not a rule), with the "
                "best of its penalties λ chosen on these trials (optimistic). Beside it, J's "
                "own cut-off (the table above).", "",
                f"| configuration | protocol | cues (λ) | true positives, ≤ "
                f"{_pct(b0['negatives_rate'])} negatives (J's cut-off) | false positives | "
                "true positives, and 0 false positives (J's) |",
                "| --- | --- | --- | --- | --- | --- |"]  # fmt: skip
        for r in oracles:
            b, o = r["summary"]["cue_oracle"], r["summary"]["operating_point"]
            zero = f"{_pct(b['tp_zero_fp_rate'])} ({_pct(o['tp_zero_fp_rate'])})"
            out.append(f"| {r['config']} | {r['protocol']} | {b['cues']} ({b['l2']:g}) | "
                       f"{_pct(b['tp_rate'])} ({b['tp']}; {_pct(o['tp_rate'])}) | "
                       f"{b['fp']} ({o['fp']}) | {zero} |")  # fmt: skip
        labels = sorted(
            {k for r in oracles for k in r["summary"]["cue_oracle"]["negatives_at_keep"]}
        )
        out += ["", f"Negatives the same model still accepts where it keeps "
                f"{_pct(b0['keep'])} of the commands whose nearest gesture is right "
                "(accepted / shown; the labels without `negative_`):", "",
                "| configuration | protocol | "
                + " | ".join(k.removeprefix("negative_") for k in labels) + " |",
                "| --- | --- |" + " --- |" * len(labels)]  # fmt: skip
        for r in oracles:
            at = r["summary"]["cue_oracle"]["negatives_at_keep"]
            cells = [f"{at[k][0]}/{at[k][1]}" if k in at else "–" for k in labels]
            out.append(f"| {r['config']} | {r['protocol']} | " + " | ".join(cells) + " |")
    out += _learning_lines(rep["results"])
    stream = [r for r in rep["results"] if r["protocol"] == "stream"]
    paper = [r for r in rep["results"] if r["protocol"] == "paper"]
    out += _by_count("True positives of the k-th showing (stream, with learning)", stream,
                     "kth", "k = {}",
                     lambda v: _pct(v["tp"] / v["of"]) if v["of"] else "–")  # fmt: skip
    out += _by_count("Fig. 4: mean J of the true gesture by examples stored (paper protocol)",
                     paper, "fig4", "{} stored", lambda v: f"{v['mean_j']:.3f}")  # fmt: skip
    for r in stream:
        conf = r["summary"]["confusion"]
        cols = [*sorted({c for row in conf.values() for c in row} - {"(none)"}), "(none)"]
        out += [
            "",
            f"## Confusion matrix: {r['config']}, stream (rows: truth)",
            "",
            "| truth | " + " | ".join(cols) + " |",
            "| --- |" + " --- |" * len(cols),
        ]
        for truth in sorted(conf):
            out.append(f"| {truth} | " + " | ".join(str(conf[truth].get(c, "")) for c in cols)
                       + " |")  # fmt: skip
    out += sensor_lines(rep.get("sensor"))
    return "\n".join(out) + "\n"


def sensor_lines(stats: Mapping[str, Any] | None) -> list[str]:
    """The tracker's joints, as :func:`~.sensorstats.take_statistics` measures them: the
    residual from a centred 5-frame moving average, in still frames and over all frames,
    its lag-1 autocorrelation; the takes' durations and distance."""
    if not stats:
        return []
    out = [
        "",
        "## The tracker's joints (gesturebot.experiments.sensorstats)",
        "",
        "| joints | residual RMS, still frames | over all frames (90th percentile) | "
        "lag-1 autocorrelation | still frames |",
        "| --- | --- | --- | --- | --- |",
    ]

    def mm(v: float | None) -> str:
        return "—" if v is None else f"{v:.2f} mm"

    for name, g in stats["joints"].items():
        lag = "—" if g["lag1"] is None else f"{g['lag1']:+.2f}"
        out.append(
            f"| {name} | {mm(g['still_rms_mm'])} | {mm(g['all_rms_mm'])} "
            f"({mm(g['all_p90_mm'])}) | {lag} | {g['still_frames']} of {g['frames']} |"
        )
    d, t = stats.get("durations"), stats.get("torso_distance_m")
    if d:
        out += [
            "",
            f"One person's longest take of a gesture over their shortest: median "
            f"{d['median']:.2f}, at most {d['max']:.2f} ({d['groups']} person × gesture).",
        ]
    if t:
        out += [
            "",
            f"The torso's distance from the sensor: median {t['median']:.2f} m "
            f"(10th–90th percentile {t['p10']:.2f}–{t['p90']:.2f} m).",
        ]
    return out


def _learning_lines(results) -> list[str]:
    """The table of what learning adds on the stream, per configuration that ran it: true
    positives without learning, with the recogniser's policy and with the oracle teacher
    (right answers learned only), each gain in points over the control."""
    runs = {(r["config"], r["protocol"]): r["summary"] for r in results}
    names = dict.fromkeys(c for c, p in runs if p == "stream")
    if not names:
        return []
    out = ["", "## What learning adds (stream)", "",
           "True positives of the stream without learning (the control), with the "
           "recogniser's own policy, and with an oracle for a teacher: every command accepted "
           "with its true label learned, nothing else, the guards not asked (a reference "
           "for a policy that chooses which accepted inputs to learn, not an upper bound: "
           "an example can draw other gestures' inputs); gains in points over the control; "
           "false positives (negatives included) in the first half of the stream → the "
           "second.", "",
           "| configuration | no learning | policy | gain | FP halves | right answers "
           "learned | gain | FP halves |",
           "| --- | --- | --- | --- | --- | --- | --- | --- |"]  # fmt: skip

    def cells(s, control) -> list[str]:
        gain = "–" if control is None else f"{100 * (s['tp_rate'] - control['tp_rate']):+.1f}"
        halves = f"{s['false_positives_first_half']} → {s['false_positives_second_half']}"
        return [f"{_pct(s['tp_rate'])} ({s['tp']})", gain, halves]

    for name in names:
        control = runs.get((name, "stream, no learning"))
        head = "–" if control is None else f"{_pct(control['tp_rate'])} ({control['tp']})"
        oracle = runs.get((name, f"stream, {RIGHT_ONLY}"))
        if oracle is None:  # evaluate_takes runs it for every configuration that can learn
            row = [head, "– (keeps one example: learns nothing)", "–", "–", "–", "–", "–"]
        else:
            row = [head, *cells(runs[(name, "stream")], control), *cells(oracle, control)]
        out.append(f"| {name} | " + " | ".join(row) + " |")
    return out


def _by_count(title: str, results, key: str, head: str, cell) -> list[str]:
    """A table of one row per configuration and one column per count (the k-th showing,
    the examples stored) of ``summary[key]``, each cell ``cell(value)``; "–" where a
    configuration has no value."""
    counts = sorted({int(k) for r in results for k in r["summary"][key]})
    out = ["", f"## {title}", ""]
    if not (results and counts):
        return out
    out.append("| configuration | " + " | ".join(head.format(k) for k in counts) + " |")
    out.append("| --- |" + " --- |" * len(counts))
    for r in results:
        values = {int(k): v for k, v in r["summary"][key].items()}
        cells = [cell(values[k]) if k in values else "–" for k in counts]
        out.append(f"| {r['config']} | " + " | ".join(cells) + " |")
    return out


def write_figures(rep: Mapping[str, Any], out: Path) -> list[str]:
    """fig4.png, kth.png, learning.png, one trade-off of rejection per protocol that learns
    nothing (``rejection_<protocol>.png``: true positives against negatives accepted as
    J's cut-off moves, dashed, and as the cue oracle's does, solid) and one confusion
    matrix per configuration and protocol (``confusion_<config>_<protocol>.png``), drawn
    by :mod:`gesturebot.figures`
    (matplotlib; nothing is drawn without it); the names written."""
    try:
        from ..figures import (
            confusion_figure,
            learning_figure,
            lines_figure,
            save,
            tradeoff_figure,
        )
    except ImportError:
        return []
    written = []
    n = f"{rep['persons']} persons, {rep['takes']} takes"
    paper = [r for r in rep["results"] if r["protocol"] == "paper"]
    if paper:
        series = {r["config"]: sorted((int(k), v["mean_j"])
                                      for k, v in r["summary"]["fig4"].items())
                  for r in paper}  # fmt: skip
        fig = lines_figure(series, f"Fig. 4 on these takes (paper protocol; {n})",
                           "examples of the gesture stored (count)",
                           "mean J of the true gesture (dimensionless)")  # fmt: skip
        save(fig, out / "fig4.png")
        written.append("fig4.png")
    stream = [r for r in rep["results"] if r["protocol"].startswith("stream")]
    if stream:
        series = {r["config"]: sorted((int(k), 100 * v["tp"] / max(v["of"], 1))
                                      for k, v in r["summary"]["kth"].items())
                  for r in stream if r["protocol"] == "stream"}  # fmt: skip
        save(lines_figure(series, f"True positives of the k-th showing (stream; {n})",
                          "k-th showing of the gesture in the stream (count)",
                          "true positives (%)"), out / "kth.png")  # fmt: skip
        curves = [(r["config"], _learning_curve(r["trials"]), r["protocol"]) for r in stream]
        save(
            learning_figure(curves, f"Learning curve against no learning ({n})"),
            out / "learning.png",
        )
        written += ["kth.png", "learning.png"]
    oracled: dict[str, list] = {}
    for r in rep["results"]:
        b = r["summary"].get("cue_oracle")
        if b and "curve" in b:
            oracled.setdefault(r["protocol"], []).append((r["config"], b))
    for protocol, runs in oracled.items():
        curves = []
        for config, b in runs:
            curves += [(f"{config}: J", b["curve_j"], True),
                       (f"{config}: cues (oracle)", b["curve"], False)]  # fmt: skip
        slug = re.sub(r"[^A-Za-z0-9]+", "_", protocol).strip("_")
        fig = tradeoff_figure(curves, f"Rejection: J's cut-off and the cue oracle ({protocol}; "
                              f"{n})", mark=runs[0][1]["negatives_rate"])  # fmt: skip
        save(fig, out / f"rejection_{slug}.png")
        written.append(f"rejection_{slug}.png")
    for r in rep["results"]:
        if not r["trials"]:  # e.g. the paper's protocol on people with one take a gesture
            continue
        slug = re.sub(r"[^A-Za-z0-9]+", "_", f"{r['config']}_{r['protocol']}").strip("_")
        name = f"confusion_{slug}.png"
        save(
            confusion_figure(r["summary"], f"{r['config']}, {r['protocol']}: answers ({n})"),
            out / name,
        )
        written.append(name)
    return written


def _learning_curve(trials, bins: int = 5) -> list[tuple[float, float]]:
    cmds = [t for t in trials if not t["negative"] and t.get("length")]
    out = []
    for b in range(bins):
        inside = [t for t in cmds if b <= bins * t["position"] / t["length"] < b + 1]
        if inside:
            tp = sum(t["answer"] == t["truth"] for t in inside) / len(inside)
            out.append(((b + 0.5) / bins, 100 * tp))
    return out


def simulated_takes(scenario, presets: Sequence[str], seeds: Sequence[int],
                    cache: str | None = None, workers: int = 1,
                    progress: Callable[[int, int], None] | None = None
                    ) -> list[LabelledTake]:  # fmt: skip
    """The takes of a scenario's simulated people, recorded through the simulated study
    (:func:`~gesturebot.experiments.takesets.record_session`, kept in ``cache``): each act
    cut at the segment the person performed; demonstrations and commands labelled with
    their gesture, everyday motions ``negative_<motion>``; bystanders' acts left out. A
    person is ``<preset>-s<seed>-u<user>``."""
    from .pool import pool_map
    from .takesets import population_scenario, record_session

    jobs = [(population_scenario(scenario, p, s), p, s, u) for p in presets for s in seeds
            for u in range(int(scenario["users"]["count"]))]  # fmt: skip
    sessions = pool_map([(record_session, (sc, u, cache)) for sc, _, _, u in jobs], workers,
                        progress)  # fmt: skip
    takes = []
    for (_, p, s, u), sess in zip(jobs, sessions, strict=True):
        takes += session_takes(sess, f"{p}-s{s}-u{u}")
    return takes


def session_takes(sess, person: str) -> list[LabelledTake]:
    """A recorded session's acts as labelled takes (see :func:`simulated_takes`)."""
    mine = [f for f, m in zip(sess.frames, sess.mine.tolist(), strict=True) if m]
    out = []
    for act in sess.acts:
        if act.bystander:
            continue
        a, b = act.segment
        frames = tuple(f for f in mine if a <= f.stamp <= b)
        label = act.gesture if act.expected else f"negative_{act.gesture}"
        out.append(LabelledTake(person, label, frames, f"{person}@{a:.2f}–{b:.2f}"))
    return out


def main_evaluate(args) -> int:
    """``gesturebot evaluate``: see the module docstring and ``--help``."""
    from ..recognition.configs import config_from_text

    say = print
    t0 = time.perf_counter()
    overrides = list(getattr(args, "set", None) or [])
    if overrides and not args.scenario:
        raise SystemExit("gesturebot evaluate: --set changes a scenario: give --scenario")
    configs = default_configs()
    try:
        for text in args.config or []:
            label, settings = config_from_text(text)
            feature_set(settings["features"])  # the recogniser only keeps the name
            configs.append(Config(label, settings))
    except ValueError as exc:
        raise SystemExit(f"gesturebot evaluate: --config: {exc}") from None
    protocols = args.protocol.split(",") if args.protocol else list(DEFAULT_PROTOCOLS)
    unknown = [p for p in protocols if p not in PROTOCOLS]
    if unknown:
        raise SystemExit(f"gesturebot evaluate: unknown protocol {unknown[0]!r}; known: "
                         f"{', '.join(PROTOCOLS)}")  # fmt: skip
    if args.scenario:
        from .scenario import ScenarioError, load_scenario
        from .takesets import population_choice

        try:
            scenario = load_scenario(args.scenario, overrides=overrides)
        except ScenarioError as exc:  # a YAML parser's message spans lines: one line here
            raise SystemExit(f"gesturebot evaluate: {' '.join(str(exc).split())}") from None
        try:
            presets, seeds = population_choice(scenario, args.preset, args.seeds)
        except ValueError as exc:
            raise SystemExit(f"gesturebot evaluate: {exc}") from None
    elif not Path(args.folder).is_dir():
        raise SystemExit(f"gesturebot evaluate: {args.folder}: not a folder of takes")
    elif args.preset or args.seeds or args.cache:
        raise SystemExit("gesturebot evaluate: --preset, --seeds and --cache choose simulated "
                         "people: give --scenario")  # fmt: skip
    out = Path(args.out)
    try:  # before the recording: a folder that cannot be written fails now, not at the end
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SystemExit(f"gesturebot evaluate: --out {out}: {exc.strerror or exc}") from None
    if args.scenario:
        say(
            f"recording the simulated people of {scenario.name} ({', '.join(presets)}; seeds "
            f"{', '.join(map(str, seeds))}) through the simulated study"
        )
        from ..progress import bar

        with bar(None, "sessions recorded", unit="user") as progress:
            takes = simulated_takes(scenario, presets, seeds, args.cache, args.workers,
                                    progress)  # fmt: skip
        problems: list[str] = []
        source = f"{args.scenario} ({', '.join(presets)}; seeds {', '.join(map(str, seeds))})"
        if overrides:
            source += " with " + ", ".join(overrides)
    else:
        takes, problems = load_takes(args.folder)
        source = str(args.folder)
    for p in problems:
        say(f"skipped: {p}")
    if problems and args.strict:
        say(f"{len(problems)} damaged or unlabelled file(s); nothing evaluated (--strict)")
        return 2
    if not takes:
        say(f"no takes found in {source}")
        return 2
    say(
        f"{len(takes)} takes of {len({t.person for t in takes})} people from {source}; "
        f"{len(configs)} configurations × {len(protocols)} protocols"
    )
    timing: dict[str, float] = {}
    rep = evaluate_takes(
        takes, configs, protocols, args.seed, say, timing, getattr(args, "order", "first")
    )
    rep["source"] = source
    rep["problems"] = problems
    (out / "report.md").write_text(report_markdown(rep), encoding="utf-8")
    (out / "report.json").write_text(json.dumps(rep, indent=1), encoding="utf-8")
    timing["total"] = round(time.perf_counter() - t0, 3)
    (out / "timing.json").write_text(json.dumps(timing, indent=1) + "\n", encoding="utf-8")
    figs = write_figures(rep, out)
    say(
        f"wrote {out / 'report.md'}, report.json, timing.json"
        + (", " + ", ".join(figs) if figs else " (no figures: pip install matplotlib)")
        + f" in {time.perf_counter() - t0:.0f} s"
    )
    return 0
