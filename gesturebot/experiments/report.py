"""``gesturebot run SCENARIO``: run a scenario and write its report.

Writes into ``--out`` (default ``runs/<scenario name>``): ``report.json`` (every figure),
``report.md`` (the tables, beside the paper's numbers), ``fig4.png`` (J of the right
gesture against the number of its stored examples, per gesture, with the users' spread),
``table2.png`` (Table II as an annotated heat map) and ``events.jsonl`` (the controller's
event log). The same scenario and seed give byte-identical ``report.json``, ``report.md``
and ``events.jsonl``; the wall time goes to ``timing.json`` alone.
"""

from __future__ import annotations

import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ..paper import PAPER_GESTURES, PAPER_TABLE_I, PAPER_TABLE_II
from .study import StudyResult, run_study

__all__ = ["main_run", "report_dict", "report_markdown"]

PAPER_FIG4 = "falls as examples accumulate (paper Fig. 4)"


def report_dict(result: StudyResult, gestures: list[str]) -> dict:
    """Every figure of a run (report.json): the same scenario and seed give the same dict,
    so the file is byte-identical between runs; the wall time is kept apart (timing.json)."""
    rates = result.rates()
    t2 = result.table_ii(gestures)
    diag = np.diag(t2)
    off = t2[~np.eye(len(t2), dtype=bool)]
    per_user = {}
    for c in result.commands:
        d = per_user.setdefault(c.user, {"commands": 0, "tp": 0, "fp": 0, "fn": 0,
                                         "negatives": 0, "fp_all": 0})  # fmt: skip
        d["fp_all"] += c.outcome == "fp"
        if c.expected is None:
            d["negatives"] += 1
            continue
        d["commands"] += 1
        d[c.outcome] += 1
    everyday = [c for c in result.commands if c.everyday]
    return {
        "scenario": result.scenario,
        "seed": result.seed,
        "users": result.users,
        "table_i": {"ours": rates, "paper": PAPER_TABLE_I},
        # the one false-positive column: every behaviour run that nobody asked for
        "negatives": result.negatives(),
        "table_ii": {
            "gestures": gestures,
            "ours": _nan_to_none(t2.tolist()),
            "paper": PAPER_TABLE_II.tolist() if tuple(gestures) == PAPER_GESTURES else None,
            "intra_mean": _mean(diag),
            "inter_mean": _mean(off),
        },
        "fig4": {g: {str(k): v for k, v in d.items()} for g, d in result.fig4().items()},
        "per_user": {str(u): d for u, d in sorted(per_user.items())},
        "taught": {str(u): g for u, g in result.taught.items()},
        "everyday": {
            "motions": len(everyday),
            "false_positives": sum(c.outcome == "fp" for c in everyday),
            "seconds": result.everyday_seconds,
            "false_positives_per_hour": result.everyday_false_positives_per_hour(),
        },
        "tracking": {"user_lost": result.user_lost, "reacquired": result.reacquired},
        "safety": {"collisions": result.collisions, "path_stops": result.path_stops},
        "simulated_seconds": result.simulated_seconds,
        "commands": [
            {
                k: (_num(v) if isinstance(v, float) else v)
                for k, v in c.__dict__.items()
                if k != "costs"
            }
            | {"costs": {k: _num(v) for k, v in c.costs.items()}}
            for c in result.commands
        ],
    }


def _mean(values: np.ndarray) -> float | None:
    finite = values[np.isfinite(values)]
    return float(finite.mean()) if finite.size else None


def _num(v):
    return None if v is None or not math.isfinite(v) else float(v)


def _nan_to_none(rows):
    return [[_num(v) for v in row] for row in rows]


def report_markdown(rep: dict) -> str:
    t1 = rep["table_i"]
    lines = [f"# {rep['scenario']} (seed {rep['seed']}, {rep['users']} users)", ""]
    o = t1["ours"]
    lines += [
        "## Table I: commands",
        "",
        "| | ours | paper |",
        "| --- | --- | --- |",
        f"| commands | {o['commands']} | 160 |",
    ]
    for key in ("true_positive", "false_negative", "false_positive"):
        lines.append(f"| {key.replace('_', ' ')} | {_pct(o[key])} | {_pct(t1['paper'][key])} |")
    neg = rep.get("negatives")
    if neg:
        lines += [
            f"| negatives (everyday motions, half and untaught gestures; bystanders' "
            f"commands) | {neg['everyday']}; {neg['bystander']} | 0 |",
            f"| **false positives, negatives included** (behaviours nobody asked for) | "
            f"**{neg['false_positives']}** | 0 |",
        ]
    t2 = rep["table_ii"]
    g = t2["gestures"]
    lines += [
        "",
        "## Table II: mean J (rows executed, columns known; paper in brackets)",
        "",
        "| | " + " | ".join(f"{i + 1} {n}" for i, n in enumerate(g)) + " |",
        "| --- |" + " --- |" * len(g),
    ]
    for i, name in enumerate(g):
        cells = []
        for j in range(len(g)):
            v = t2["ours"][i][j]
            cell = "–" if v is None else f"{v:.2f}"
            if t2["paper"]:
                cell += f" [{t2['paper'][i][j]:.2f}]"
            cells.append(f"**{cell}**" if i == j else cell)
        lines.append(f"| {i + 1} {name} | " + " | ".join(cells) + " |")
    lines += [
        "",
        (
            f"Intra-class mean {t2['intra_mean']:.2f}, inter-class mean "
            f"{t2['inter_mean']:.2f}" + (" (paper: 0.54 and 1.36)." if t2["paper"] else ".")
        )
        if t2["intra_mean"] is not None and t2["inter_mean"] is not None
        else "",
        "",
        "## Fig. 4: J of the right gesture by stored examples",
        "",
        "| gesture | " + " | ".join(str(k) for k in range(1, 6)) + " |",
        "| --- |" + " --- |" * 5,
    ]
    for name, d in rep["fig4"].items():
        lines.append(
            f"| {name} | "
            + " | ".join(f"{d[str(k)]:.2f}" if str(k) in d else "–" for k in range(1, 6))
            + " |"
        )
    lines += [
        "",
        "The paper's Fig. 4: the cost " + PAPER_FIG4 + ".",
        "",
        "## Per user",
        "",
        "| user | commands | true positives | false negatives | negatives | false positives "
        "(negatives included) |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for u, d in rep["per_user"].items():
        lines.append(f"| {u} | {d['commands']} | {d['tp']} | {d['fn']} | "
                     f"{d.get('negatives', 0)} | {d.get('fp_all', d['fp'])} |")  # fmt: skip
    ev = rep["everyday"]
    if ev["motions"]:
        fph = ev["false_positives_per_hour"]
        lines += [
            "",
            f"Everyday (non-gesture) motions: {ev['motions']}, acted on "
            f"{ev['false_positives']}"
            + (f" ({fph:.1f} per hour of such motion)." if fph is not None else "."),
        ]
    if neg and neg["bystander"]:
        lines += [
            "",
            f"Bystanders' commands (attention pose, then a gesture): {neg['bystander']}, "
            f"acted on {neg['bystander_accepted']}.",
        ]
    tr = rep["tracking"]
    lines += [
        "",
        f"Tracking: the user was lost {tr['user_lost']} times (mostly while the robot "
        f"turned) and re-acquired {tr['reacquired']} times.",
        f"Safety: the robot touched a person in {rep['safety']['collisions']} control steps "
        "(PyBullet contact points); the path guard stopped "
        f"{rep['safety'].get('path_stops', 0)} behaviours.",
        f"Simulated {rep['simulated_seconds']:.0f} s (the wall time is in timing.json).",
        "",
    ]
    return "\n".join(lines)


def _pct(v) -> str:
    return "–" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{100 * v:.1f} %"


def _figures(rep: dict, out: Path) -> list[str]:
    """fig4.png and table2.png (matplotlib, :mod:`gesturebot.figures`); the names written."""
    from ..figures import fig4_figure, save, table2_figure

    written = []
    for name, make in (("fig4.png", fig4_figure), ("table2.png", table2_figure)):
        fig = make(rep)
        if fig is not None:
            save(fig, out / name)
            written.append(name)
    return written


def _write_profile(parent, prof_dir: str, path: str) -> None:
    """The run's profile (this process's and every user's, added) into ``path``, and the
    functions that took the most time, on stderr."""
    import glob
    import io
    import shutil

    from .pool import merge_profiles

    parent.disable()
    own = os.path.join(prof_dir, "parent.prof")
    parent.dump_stats(own)
    stats = merge_profiles([own, *sorted(glob.glob(os.path.join(prof_dir, "task*.prof")))], path)
    shutil.rmtree(prof_dir, ignore_errors=True)
    text = io.StringIO()
    stats.stream = text
    stats.sort_stats("tottime").print_stats(12)
    lines = [ln for ln in text.getvalue().splitlines() if ln.strip()]
    print(f"profile of the run (this process and every user's) in {path}; open it with "
          f"`python -m pstats {path}` or `snakeviz {path}`. The most time spent in:",
          file=sys.stderr)  # fmt: skip
    print("\n".join(lines[-13:]), file=sys.stderr)


def main_run(args) -> int:
    from .scenario import ScenarioError, load_scenario

    try:
        scenario = load_scenario(
            args.scenario, seed=args.seed, overrides=getattr(args, "set", None) or ()
        )
    except ScenarioError as exc:
        print(f"gesturebot run: {exc}", file=sys.stderr)
        return 2
    if args.users is not None:
        scenario.values["users"]["count"] = args.users
    if getattr(args, "rerun", None):
        from ..rerunlog import require_rerun

        try:  # before any user runs, not in a worker an hour later
            require_rerun()
        except ImportError as exc:
            print(f"gesturebot run: {exc}", file=sys.stderr)
            return 2
    out = Path(args.out or Path("runs") / scenario.name)
    n = scenario["users"]["count"]
    print(
        f"gesturebot run {args.scenario}: {n} users, seed {scenario.seed}, report in {out}",
        flush=True,
    )
    start = time.perf_counter()

    from ..progress import bar

    profile = getattr(args, "profile", None)
    prof_dir = tempfile.mkdtemp(prefix="gesturebot-profile-") if profile else None
    parent = None
    if profile:
        import cProfile

        parent = cProfile.Profile()
        parent.enable()
    with bar(n, "users", unit="user") as progress:
        result = run_study(scenario, out, progress, workers=args.workers,
                           rerun=getattr(args, "rerun", None),
                           rerun_depth_hz=getattr(args, "rerun_depth_hz", 1.0),
                           profile_dir=prof_dir)  # fmt: skip
    wall = time.perf_counter() - start
    rep = report_dict(result, list(scenario["protocol"]["teach"]))
    out.mkdir(parents=True, exist_ok=True)
    (out / "report.json").write_text(json.dumps(rep, indent=1, sort_keys=True) + "\n")
    md = report_markdown(rep)
    (out / "report.md").write_text(md)
    timing = {"wall_seconds": round(wall, 3), "workers": args.workers,
              "simulated_seconds": rep["simulated_seconds"]}  # fmt: skip
    (out / "timing.json").write_text(json.dumps(timing, indent=1, sort_keys=True) + "\n")
    figures = _figures(rep, out)
    if parent is not None:
        _write_profile(parent, prof_dir, profile)
    # the console gets Table I and Table II
    text = md.split("## Fig. 4")[0]
    print(text.rstrip() + "\n")
    print(
        f"wrote {out / 'report.md'}, report.json, {', '.join(figures)}, events.jsonl, "
        f"timing.json ({wall:.0f} s wall)"
    )
    if getattr(args, "rerun", None):
        print(f"wrote {args.rerun}: open it with `rerun {args.rerun}`")
    return 0
