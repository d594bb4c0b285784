"""What a rejection that sees many cues reaches: an oracle for ``gesturebot evaluate``.

The recogniser's rules accept or reject from one or two numbers (J of the nearest gesture,
its margin to the next). :func:`cue_oracle` asks how much better a rejection does when it
also sees *how* the input differs from the example it is nearest to: for every trial of a
run that learns nothing, :func:`trial_cues` describes the input against that example (the
one the recogniser names, ``Recognition.nearest``: for the ``paper_jackknife`` rule, the
candidate's example of lowest J) —

* J and the margin ``log(J_other / J)``, the lowest J of any other gesture over the
  candidate's (negative when the rule chose a gesture that is not the lowest J), within
  ±5;
* ``log(N / M)``, the input's length over the example's (samples at the features' rate);
* per joint of the features (each three columns, in the features' units: metres for
  positions): the log-ratios of the path lengths and of the extents (the diagonal of the
  bounding box), the distances between the centroids, the first frames and the last
  frames, and the example's own path length (log; how much that joint moves at all);

and a logistic regression (L2, standardised cues, Newton's method) is trained on the other
people's trials to tell an input its candidate should be accepted for (a command whose
nearest gesture is its own) from everything else (a negative, a command nearest another
gesture), in ``folds`` folds by person: each person's trials are scored by a model that
never saw that person, and the folds' scores are pooled under one cut, as J's are. From
the scores, as :func:`~.evaluate.operating_point` does from J: the true positives at the
highest cut that accepts at most ``negatives_rate`` of the negatives, and at the highest
that also takes no command for another gesture. Each of ``l2s`` (the penalty) is tried and
the best kept, chosen on these very trials: an optimistic figure.

An oracle, not a rule the robot can run: the model learns from labelled negatives of other
people, which a robot taught by one person does not have. It is not a proof that nothing
does better — another model, or cues it does not see (the second-nearest example, the
alignment, the rest of the library), might — but it is what a rejection on these cues
reaches with that advantage; a figure of it far from a target says that a linear
rejection on these cues falls short.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

__all__ = [
    "NEGATIVES_RATE",
    "cue_oracle",
    "fit_logistic",
    "j_scores",
    "score_point",
    "sequence_cues",
    "tradeoff",
    "trial_cues",
]

#: Added to path lengths and extents (m) before their log-ratios: a joint that does not
#: move gives log(1) = 0 against another that does not, not a division by zero.
_EPS_M = 0.02
#: Cap of the margin cue when there is no second gesture (or its J is infinite).
_MAX_MARGIN = 5.0
#: The share of the negatives a cut-off may accept (issue 23: at most 2 %).
NEGATIVES_RATE = 0.02


def sequence_cues(query: np.ndarray, example: np.ndarray) -> np.ndarray:
    """Cues of ``query`` (N, 3·J) against ``example`` (M, 3·J), both features in metres
    (module docstring): ``1 + 6·J`` values, the length log-ratio first, then per joint
    path, extent, centroid, first frame, last frame and the example's log path length."""
    q = np.asarray(query, dtype=np.float64)
    e = np.asarray(example, dtype=np.float64)
    if q.ndim != 2 or e.ndim != 2 or q.shape[1] != e.shape[1] or q.shape[1] % 3:
        raise ValueError(f"query and example must be (N, 3·J) with the same J, got "
                         f"{q.shape} and {e.shape}")  # fmt: skip
    if len(q) == 0 or len(e) == 0:
        raise ValueError("query and example need at least one frame each")
    joints = q.shape[1] // 3
    qp, ep = q.reshape(len(q), joints, 3), e.reshape(len(e), joints, 3)

    def path(p: np.ndarray) -> np.ndarray:
        return np.linalg.norm(np.diff(p, axis=0), axis=2).sum(axis=0)

    def extent(p: np.ndarray) -> np.ndarray:
        return np.linalg.norm(p.max(axis=0) - p.min(axis=0), axis=1)

    path_q, path_e = path(qp), path(ep)
    parts = [
        np.log((path_q + _EPS_M) / (path_e + _EPS_M)),
        np.log((extent(qp) + _EPS_M) / (extent(ep) + _EPS_M)),
        np.linalg.norm(qp.mean(axis=0) - ep.mean(axis=0), axis=1),
        np.linalg.norm(qp[0] - ep[0], axis=1),
        np.linalg.norm(qp[-1] - ep[-1], axis=1),
        np.log(path_e + _EPS_M),
    ]
    return np.concatenate([[math.log(len(q) / len(e))], *parts])


def trial_cues(query: np.ndarray, example: np.ndarray, candidate: str, cost: float,
               costs: Mapping[str, float]) -> list[float] | None:  # fmt: skip
    """J of ``candidate`` (``cost``), the margin against every other gesture of ``costs``
    (within ±5: no other gesture, or J = 0, is +5; another gesture at J = 0, −5) and
    :func:`sequence_cues` of one decision, as floats; None when J is not finite."""
    if not math.isfinite(cost):
        return None
    others = [v for g, v in costs.items() if g != candidate and math.isfinite(v)]
    other = min(others, default=math.inf)
    if other == math.inf or cost == 0.0:
        margin = _MAX_MARGIN
    elif other == 0.0:
        margin = -_MAX_MARGIN
    else:
        margin = max(-_MAX_MARGIN, min(_MAX_MARGIN, math.log(other / cost)))
    return [float(cost), margin, *sequence_cues(query, example).tolist()]


def fit_logistic(x: np.ndarray, y: np.ndarray, l2: float = 1.0,
                 iterations: int = 50) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """An L2-regularised logistic regression of ``y`` (n,) in {0, 1} on ``x`` (n, d):
    ``(mean, scale, w)``, the standardisation and the weights (d + 1,, the intercept
    last). The score of new rows is ``((x - mean) / scale) @ w[:-1] + w[-1]``. Newton's
    method on the penalised log-likelihood (the intercept not penalised)."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if x.ndim != 2 or y.shape != (len(x),) or len(x) == 0:
        raise ValueError(f"x must be (n, d) and y (n,), got {x.shape} and {y.shape}")
    mean = x.mean(axis=0)
    scale = x.std(axis=0)
    scale[scale == 0] = 1.0
    z = np.hstack([(x - mean) / scale, np.ones((len(x), 1))])
    penalty = np.full(z.shape[1], float(l2))
    penalty[-1] = 0.0
    w = np.zeros(z.shape[1])
    for _ in range(iterations):
        p = 1.0 / (1.0 + np.exp(-np.clip(z @ w, -30, 30)))
        grad = z.T @ (p - y) + penalty * w
        hess = (z * (p * (1 - p))[:, None]).T @ z + np.diag(penalty) + 1e-9 * np.eye(len(w))
        delta = np.linalg.solve(hess, grad)
        w -= delta
        if np.max(np.abs(delta)) < 1e-8:
            break
    return mean, scale, w


def cue_oracle(trials: Sequence[Mapping[str, Any]], negatives_rate: float = NEGATIVES_RATE,
              folds: int = 5, keep: float = 0.95,
              l2s: Sequence[float] = (0.01, 0.1, 1.0, 10.0, 100.0)
              ) -> dict[str, Any] | None:  # fmt: skip
    """The oracle of the module docstring over ``trials`` (each with ``person``,
    ``negative``, ``truth``, ``candidate`` and ``cues``, a list or None; trials without
    cues or candidate are rejected, as :func:`~.evaluate.operating_point` rejects trials
    without a candidate); None when there are fewer than two people, or no negatives, or
    nothing on one side to learn from. The penalty of ``l2s`` with the most true positives
    at ``negatives_rate`` is kept (``l2``; the others' true positives in ``tp_by_l2``).

    Also, at the cut that keeps ``keep`` of the commands whose nearest gesture is right
    (a trial is kept iff its score is at least the cut), the negatives kept with them, per
    negative label (``negatives_at_keep``: label -> [kept, of]): which look-alikes a
    rejection on these cues does not hold off."""
    usable = [t for t in trials if t.get("cues") is not None and t.get("candidate") is not None]
    persons = sorted({t["person"] for t in trials})
    negatives = sum(t["negative"] for t in trials)
    if len(persons) < 2 or negatives == 0 or not usable:
        return None
    x = np.array([t["cues"] for t in usable], dtype=np.float64)
    right = np.array([not t["negative"] and t["candidate"] == t["truth"] for t in usable])
    if right.all() or not right.any():
        return None
    k = min(folds, len(persons))
    fold_of = {p: i % k for i, p in enumerate(persons)}
    fold = np.array([fold_of[t["person"]] for t in usable])
    results = []
    for l2 in l2s:
        scores = np.empty(len(usable))
        for f in range(k):
            test, train = fold == f, fold != f
            if right[train].all() or not right[train].any():
                scores[test] = 0.0  # nothing to learn from: every trial the same score
                continue
            mean, scale, w = fit_logistic(x[train], right[train].astype(float), l2=l2)
            scores[test] = ((x[test] - mean) / scale) @ w[:-1] + w[-1]
        results.append({"l2": float(l2), "_scores": scores,
                        **score_point(trials, usable, scores, negatives_rate, keep)})  # fmt: skip
    best = max(results, key=lambda r: (r["tp"], -r["fp"]))  # the first of equals
    curve = best.pop("_scores")
    for r in results:
        r.pop("_scores", None)
    for key in ("cut", "cut_zero_fp"):  # the model's own scale: nothing to compare
        best.pop(key)
    return {"cues": int(x.shape[1]), "folds": k, **best,
            "tp_by_l2": {str(r["l2"]): r["tp"] for r in results},
            "curve": tradeoff(trials, usable, curve),
            "curve_j": tradeoff(trials, *j_scores(trials))}  # fmt: skip


def j_scores(trials: Sequence[Mapping[str, Any]]) -> tuple[list[Mapping[str, Any]], np.ndarray]:
    """The trials with a candidate and a J, and −J of each: J's cut-off as a score (a take
    accepted iff J < c is one whose −J is above −c)."""
    scored = [t for t in trials if t.get("candidate") is not None and t.get("cost") is not None]
    return scored, -np.array([t["cost"] for t in scored], dtype=np.float64)


def tradeoff(trials: Sequence[Mapping[str, Any]], scored: Sequence[Mapping[str, Any]],
             scores: np.ndarray) -> list[list[float]]:  # fmt: skip
    """The trade-off of a score per trial of ``scored`` (a subset of ``trials``; accepted
    iff above a cut, every other trial rejected) at every cut that lets one more negative
    in: ``[share of the negatives accepted, share of the commands accepted for their own
    gesture]`` (0–1, over all of ``trials``), from the strictest cut (above every negative)
    to none, each point once."""
    scores = np.asarray(scores, dtype=np.float64)
    right = np.sort(scores[np.array([not t["negative"] and t["candidate"] == t["truth"]
                                     for t in scored], dtype=bool)])  # fmt: skip
    neg = np.sort(scores[np.array([t["negative"] for t in scored], dtype=bool)])
    negatives = max(sum(t["negative"] for t in trials), 1)
    commands = max(len(trials) - sum(t["negative"] for t in trials), 1)
    cuts = [*neg[::-1].tolist(), -math.inf]  # above the highest negative first
    out: list[list[float]] = []
    for cut in cuts:
        na = len(neg) - int(np.searchsorted(neg, cut, side="right"))
        tp = len(right) - int(np.searchsorted(right, cut, side="right"))
        point = [na / negatives, tp / commands]
        if not out or point != out[-1]:
            out.append(point)
    return out


def score_point(trials: Sequence[Mapping[str, Any]], scored: Sequence[Mapping[str, Any]],
                scores: np.ndarray, negatives_rate: float = NEGATIVES_RATE,
                keep: float = 0.95) -> dict[str, Any]:  # fmt: skip
    """:func:`~.evaluate.operating_point`'s counts for a score per trial of ``scored`` (a
    subset of ``trials``; accepted iff its score is above the cut, every other trial
    rejected): the highest cut accepting at most ``negatives_rate`` of the negatives of
    ``trials`` (``cut``; −inf: no limit), its true and false positives among the
    commands, the true positives at the highest cut that also takes no command for another
    gesture (``cut_zero_fp``); and the negatives kept beside ``keep`` of the right commands
    (:func:`cue_oracle`). :func:`~.evaluate.operating_point` is this on :func:`j_scores`."""
    scores = np.asarray(scores, dtype=np.float64)
    right = np.array([not t["negative"] and t["candidate"] == t["truth"] for t in scored],
                     dtype=bool)  # fmt: skip
    negative = np.array([t["negative"] for t in scored], dtype=bool)
    negatives = sum(t["negative"] for t in trials)
    commands = len(trials) - negatives
    allowed = math.floor(negatives_rate * negatives + 1e-9)
    neg_scores = np.sort(scores[negative])[::-1]
    cut = float(neg_scores[allowed]) if allowed < len(neg_scores) else -math.inf
    wrong = scores[~negative & ~right]
    zero = max(cut, float(wrong.max())) if len(wrong) else cut
    accepted = scores > cut
    tp = int((accepted & right).sum())
    fp = int((accepted & ~negative & ~right).sum())
    tp0 = int(((scores > zero) & right).sum())
    ranked = np.sort(scores[right])
    at_keep: dict[str, list[int]] = {}
    for t in trials:
        if t["negative"]:
            at_keep.setdefault(t["truth"], [0, 0])[1] += 1
    if len(ranked):
        keep_cut = float(ranked[min(len(ranked) - 1, math.floor((1.0 - keep) * len(ranked)))])
        for t, sc in zip(scored, scores.tolist(), strict=True):
            if t["negative"] and sc >= keep_cut:
                at_keep[t["truth"]][0] += 1
    n = max(commands, 1)
    return {"negatives_rate": negatives_rate, "negatives_allowed": allowed,
            "cut": cut, "cut_zero_fp": zero,
            "negatives_accepted": int((accepted & negative).sum()), "tp": tp, "fp": fp,
            "tp_rate": tp / n, "tp_zero_fp": tp0, "tp_zero_fp_rate": tp0 / n, "keep": keep,
            "negatives_at_keep": dict(sorted(at_keep.items()))}  # fmt: skip
