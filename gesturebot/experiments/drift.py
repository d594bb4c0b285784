"""``gesturebot drift``: does learning from accepted inputs drift toward false positives?

Online learning keeps every accepted input as an example. A confusable gesture accepted
once becomes a template — which may accept more of it. This experiment measures it: each
simulated user teaches the paper's four gestures once, then gives a long stream of
commands through the simulated tracker, half of them the taught gestures and half the
confusable look-alikes of ``CONFUSABLE`` that were never taught (``small_circle`` beside
``rotate_in_circle``, ``high_move_right`` and ``swipe_left`` beside ``move_right``). Every
accepted look-alike is a false positive. The stream runs twice on the same takes: with
the paper's learning (every accepted input is learned) and with the guard
(``Recognizer(learn_below=...)``: only inputs accepted with J below the guard are
learned), and the false-positive rate is reported per third of the stream.
"""

from __future__ import annotations

import sys

import numpy as np

from ..paper import PAPER_GESTURES
from ..recognition import Recognizer
from ..sim.gestures import CONFUSABLE
from .outcomes import outcome
from .users_table import gesture_takes

__all__ = ["LOOKALIKES", "run_drift"]

#: The never-taught look-alikes of the paper's gestures.
LOOKALIKES = tuple(b for a, b in CONFUSABLE if a in PAPER_GESTURES)


def _stream(takes, users: int, rng: np.random.Generator):
    """Per user: the teaching takes and a shuffled command stream [(gesture, take)]."""
    out = []
    for u in range(users):
        teach = {g: takes[(u, g)][0] for g in PAPER_GESTURES if takes.get((u, g))}
        commands = [(g, x) for g in (*PAPER_GESTURES, *LOOKALIKES)
                    for x in takes.get((u, g), [])[1 if g in PAPER_GESTURES else 0:]]  # fmt: skip
        order = rng.permutation(len(commands))
        out.append((teach, [commands[i] for i in order]))
    return out


def _run(streams, learn_below: float | None, parts: int = 3) -> dict:
    fp = np.zeros(parts)
    lookalike = np.zeros(parts)
    tp = np.zeros(parts)
    taught = np.zeros(parts)
    accepted_lookalike = np.zeros(parts)
    learned_lookalikes = 0
    for teach, commands in streams:
        rec = Recognizer(learn_below=learn_below, clock=lambda: 0.0)
        for g, x in teach.items():
            rec.teach(g, x)
        for k, (g, x) in enumerate(commands):
            part = min(parts - 1, k * parts // len(commands))
            r = rec.recognize(x)
            result = outcome(g if g in PAPER_GESTURES else None, r.label if r.accepted else None)
            tp[part] += result == "tp"
            fp[part] += result == "fp"
            if g in PAPER_GESTURES:
                taught[part] += 1
            else:
                lookalike[part] += 1
                accepted_lookalike[part] += r.accepted
                learned_lookalikes += r.learned is not None
    commands = taught + lookalike
    return {
        "learn_below": learn_below,
        "false_positive_per_third": (fp / np.maximum(commands, 1)).tolist(),
        "lookalikes_accepted_per_third": (accepted_lookalike / np.maximum(lookalike, 1)).tolist(),
        "true_positive": float(tp.sum() / max(taught.sum(), 1)),
        "false_positive": float(fp.sum() / max(commands.sum(), 1)),
        "lookalikes_learned": int(learned_lookalikes),
        "commands": int(commands.sum()),
    }


def run_drift(users: int = 6, executions: int = 16, guards=(None, 0.8, 0.6), seed: int = 0,
              preset: str = "novice", out=None) -> dict:  # fmt: skip
    """Run the experiment (see the module docstring); returns one row per guard."""
    say = (lambda t: print(t, file=out, flush=True)) if out is not None else (lambda t: None)
    say(f"gesturebot drift: {users} {preset} users; the paper's four taught once, then "
        f"{executions - 1} commands of each and {executions} of each look-alike "
        f"({', '.join(LOOKALIKES)}) in random order")  # fmt: skip
    takes = gesture_takes((*PAPER_GESTURES, *LOOKALIKES), preset=preset, users=users,
                          executions=executions, seed=seed, progress=say)  # fmt: skip
    streams = _stream(takes, users, np.random.default_rng(seed))
    rows = [_run(streams, g) for g in guards]
    say(f"\n  {'learning':<24}{'look-alikes accepted, 1st third':>32}{'2nd':>7}{'3rd':>7}"
        f"{'FP all':>8}{'TP':>8}{'look-alikes learned':>21}")  # fmt: skip
    for r in rows:
        name = (
            "every accepted (paper)" if r["learn_below"] is None else f"only J < {r['learn_below']}"
        )
        a, b, c = r["lookalikes_accepted_per_third"]
        say(f"  {name:<24}{a:32.1%}{b:7.1%}{c:7.1%}{r['false_positive']:8.1%}"
            f"{r['true_positive']:8.1%}{r['lookalikes_learned']:21d}")  # fmt: skip
    return {"users": users, "commands": rows[0]["commands"], "rows": rows}


def main_drift(args) -> int:
    """CLI glue: ``gesturebot drift``."""
    run_drift(users=args.users, executions=args.executions, seed=args.seed, out=sys.stdout)
    return 0
