"""Every picture the project writes, drawn with matplotlib (the Agg backend: no display).

One rule holds for all of them and :func:`save` enforces it before a file is written: a
title, both axes labelled, a unit in brackets on every numeric axis (``"time (s)"``,
``"J (dimensionless)"``; axes with named ticks, such as gestures, need none) and a legend
wherever an axes draws more than one labelled series. A figure that breaks the rule is a
:class:`FigureError`, not a silent picture nobody can read.

PNGs are written without a timestamp or software version in their metadata, so the same
data gives the same bytes. matplotlib is in the ``sim``, ``envs`` and ``test`` extras
(``pip install 'gesturebot[sim]'``); the recognition core never imports this module.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "LEARNING_STYLES",
    "FigureError",
    "confusion_figure",
    "fig4_figure",
    "image_figure",
    "learning_figure",
    "pyplot",
    "save",
    "sweep_figure",
    "table2_figure",
    "trajectories_figure",
]

_UNIT = re.compile(r"\(([^()]+)\)\s*$")


class FigureError(ValueError):
    """A figure without its title, axis labels, units or legend."""


def pyplot():
    """matplotlib's pyplot on the Agg backend (no display needed)."""
    try:
        import matplotlib
    except ImportError as exc:  # pragma: no cover - the extras install it
        raise ImportError(
            "gesturebot's figures need matplotlib: pip install 'gesturebot[sim]'"
        ) from exc
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _is_named(axis) -> bool:
    """Whether ``axis`` shows named ticks (categories, such as gestures) rather than
    numbers: some tick label is not a number."""
    labels = axis.get_major_formatter().format_ticks(list(axis.get_majorticklocs()))
    for label in labels:  # (as drawn: a shared axis hides its labels, not its formatter)
        text = str(label).replace("\u2212", "-").replace(",", "").strip("$ ")
        if not text:
            continue
        try:
            float(text)
        except ValueError:
            return True
    return False


def check(fig) -> None:
    """Raise :class:`FigureError` unless ``fig`` has a title, labelled axes with units on
    numeric axes, and a legend on every axes with more than one labelled series."""
    title = fig._suptitle.get_text() if fig._suptitle is not None else ""
    axes = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
    if not axes:
        raise FigureError("a figure without axes")
    for ax in axes:
        if not (title or ax.get_title()):
            raise FigureError("a figure without a title (suptitle or the axes' own)")
        if not ax.axison:
            continue
        for name, axis, label in (("x", ax.xaxis, ax.get_xlabel()),
                                  ("y", ax.yaxis, ax.get_ylabel())):  # fmt: skip
            if not label.strip():
                raise FigureError(f"axes {ax.get_title()!r}: the {name} axis has no label")
            if not _is_named(axis) and not _UNIT.search(label):
                raise FigureError(f"axes {ax.get_title()!r}: the {name} label {label!r} gives "
                                  "no unit in brackets")  # fmt: skip
        series = [h for h in ax.get_lines() + list(ax.collections)
                  if not h.get_label().startswith("_")]  # fmt: skip
        if len(series) > 1 and ax.get_legend() is None and fig.legends == []:
            raise FigureError(f"axes {ax.get_title()!r}: {len(series)} series and no legend")


def save(fig, path: str | Path, dpi: int = 110) -> Path:
    """:func:`check` ``fig``, write it as a PNG at ``path`` (folders made) and close it."""
    plt = pyplot()
    try:
        check(fig)
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=dpi, metadata={"Software": None})
    finally:
        plt.close(fig)
    return path


# -- the study (gesturebot run) ---------------------------------------------------------
def fig4_figure(rep: Mapping[str, Any]):
    """The paper's Fig. 4 from a run's report: mean J of the right gesture against the
    number of its stored examples, one line per gesture, the band the users' own means
    span (min to max across users) shaded. The paper prints no values for its Fig. 4, only
    the shape (falls with each example, levels out at three or four), which is written in
    the corner. None if the report has no command with the right gesture's cost."""
    per: dict[str, dict[int, dict[int, list[float]]]] = {}
    for c in rep.get("commands", []):
        exp = c.get("expected")
        j = (c.get("costs") or {}).get(exp) if exp else None
        if j is None or not math.isfinite(j) or c.get("bystander"):
            continue
        per.setdefault(c["gesture"], {}).setdefault(c["examples_before"], {}).setdefault(
            c["user"], []
        ).append(j)
    if not per:
        return None
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for name in rep["table_ii"]["gestures"]:
        if name not in per:
            continue
        ks = sorted(per[name])
        mean = [np.mean([v for vs in per[name][k].values() for v in vs]) for k in ks]
        users = [[np.mean(vs) for vs in per[name][k].values()] for k in ks]
        (line,) = ax.plot(ks, mean, marker="o", label=name)
        ax.fill_between(ks, [min(u) for u in users], [max(u) for u in users],
                        color=line.get_color(), alpha=0.15, linewidth=0)  # fmt: skip
    ax.axhline(1.0, color="0.4", linestyle=":", linewidth=1, label="J = 1 (the threshold)")
    ax.set_xlabel("examples of the gesture stored before the command (count)")
    ax.set_ylabel("J of the right gesture (dimensionless)")
    ax.set_title(f"Fig. 4: {rep['scenario']}, seed {rep['seed']}, {rep['users']} users "
                 "(shaded: range of users' means)", fontsize=9)  # fmt: skip
    ax.xaxis.get_major_locator().set_params(integer=True)
    ax.text(1.02, 0.02, "paper (no values\nprinted): falls\nwith each example,\nlevels "
            "out at\n3 to 4 examples", transform=ax.transAxes, ha="left", va="bottom",
            fontsize=7, color="0.3")  # fmt: skip
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    return fig


def table2_figure(rep: Mapping[str, Any]):
    """Table II as an annotated heat map: mean J of each executed gesture (rows) against
    each known one (columns), the value in each cell and the paper's in brackets, cells
    under J = 1 (accepted) outlined, the J = 1 level marked on the colour bar."""
    t2 = rep["table_ii"]
    names = t2["gestures"]
    vals = np.array([[np.nan if v is None else v for v in row] for row in t2["ours"]], float)
    if vals.size == 0:
        return None
    plt = pyplot()
    n = len(names)
    side = max(4.5, 0.9 * n + 2.5)
    fig, ax = plt.subplots(figsize=(side, side * 0.8))
    top = max(2.5, float(np.nanmax(vals)) if np.isfinite(vals).any() else 2.5)
    im = ax.imshow(vals, cmap="viridis_r", vmin=0.0, vmax=top)
    bar = fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04)
    bar.set_label("mean J (dimensionless)")
    bar.ax.axhline(1.0, color="red", linewidth=2)
    ticks = sorted({0.0, 0.5, 1.0, *np.arange(1.5, top + 1e-9, 0.5).tolist()})
    bar.set_ticks(ticks, labels=["1 (J = 1)" if t == 1.0 else f"{t:g}" for t in ticks])
    paper = t2.get("paper")
    for i in range(n):
        for j in range(n):
            v = vals[i, j]
            text = "–" if not math.isfinite(v) else f"{v:.2f}"
            if paper:
                text += f"\n[{paper[i][j]:.2f}]"
            dark = math.isfinite(v) and v > 0.55 * top
            ax.text(j, i, text, ha="center", va="center", fontsize=8,
                    color="white" if dark else "black",
                    fontweight="bold" if i == j else "normal")  # fmt: skip
            if math.isfinite(v) and v < 1.0:
                ax.add_patch(plt.Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False,
                                           edgecolor="red", linewidth=1.5))  # fmt: skip
    ax.set_xticks(range(n), [f"{k + 1} {g}" for k, g in enumerate(names)], rotation=30,
                  ha="right", fontsize=8)  # fmt: skip
    ax.set_yticks(range(n), [f"{k + 1} {g}" for k, g in enumerate(names)], fontsize=8)
    ax.set_xlabel("gesture known (its stored examples)")
    ax.set_ylabel("gesture performed")
    ax.set_title("Table II: mean J" + (" (paper's in brackets)" if paper else "")
                 + "; outlined: J < 1, accepted", fontsize=9)  # fmt: skip
    fig.tight_layout()
    return fig


# -- gesturebot evaluate -------------------------------------------------------------------
def confusion_figure(summary: Mapping[str, Any], title: str):
    """A confusion matrix of counts: rows the truth (``negative`` for negatives), columns
    the answer (``(none)``: rejected); from :func:`~gesturebot.experiments.evaluate.summarise`'s
    ``confusion``."""
    conf = summary["confusion"]
    rows = sorted(conf, key=lambda r: (r == "negative", r))
    cols = sorted({c for r in conf.values() for c in r}, key=lambda c: (c == "(none)", c))
    m = np.array([[conf[r].get(c, 0) for c in cols] for r in rows], float)
    plt = pyplot()
    size = (max(4.5, 0.32 * len(cols) + 3), max(4.0, 0.3 * len(rows) + 2.5))
    fig, ax = plt.subplots(figsize=size)
    im = ax.imshow(m, cmap="Blues")
    fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04).set_label("trials (count)")
    if len(rows) * len(cols) <= 400:
        for i in range(len(rows)):
            for j in range(len(cols)):
                if m[i, j]:
                    ax.text(j, i, f"{int(m[i, j])}", ha="center", va="center", fontsize=6,
                            color="white" if m[i, j] > 0.6 * m.max() else "black")  # fmt: skip
    ax.set_xticks(range(len(cols)), cols, rotation=90, fontsize=6)
    ax.set_yticks(range(len(rows)), rows, fontsize=6)
    ax.set_xlabel("answer of the recogniser")
    ax.set_ylabel("true gesture")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    return fig


#: Line styles of :func:`learning_figure`'s runs, by the protocol's name.
LEARNING_STYLES = {"stream": "-", "stream, no learning": "--", "stream, right answers learned": ":"}


def learning_figure(curves: Sequence[tuple[str, Sequence[tuple[float, float]], str]],
                    title: str):  # fmt: skip
    """True positives along the stream: ``curves`` of (label, [(position 0–1, TP %)],
    protocol), the protocol one of :data:`LEARNING_STYLES`' keys: one colour per label (a
    configuration), learning solid, the control (no learning) dashed, the oracle teacher
    (right answers learned) dotted."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 3.8))
    colours = {label: f"C{i % 10}" for i, label in enumerate(dict.fromkeys(c[0] for c in curves))}
    for label, curve, protocol in curves:
        if protocol not in LEARNING_STYLES:
            raise ValueError(f"unknown stream run {protocol!r}; known: "
                             f"{', '.join(LEARNING_STYLES)}")  # fmt: skip
        if curve:
            xs, ys = zip(*curve, strict=True)
            kind = "learning" if protocol == "stream" else protocol.removeprefix("stream, ")
            ax.plot(
                [100 * x for x in xs],
                ys,
                LEARNING_STYLES[protocol],
                color=colours[label],
                marker="o",
                markersize=3,
                label=f"{label} ({kind})",
            )
    ax.set_xlabel("position in each person's stream (%)")
    ax.set_ylabel("true positives (%)")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def tradeoff_figure(curves: Sequence[tuple[str, Sequence[Sequence[float]], bool]], title: str,
                    mark: float | None = None):  # fmt: skip
    """True positives against negatives accepted as a cut-off moves: ``curves`` of (label,
    [[negatives accepted 0–1, true positives 0–1]], dashed), drawn as steps in %; a
    dotted vertical line at ``mark`` (0–1; the target's share of negatives)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    colours: dict[str, Any] = {}
    for label, curve, dashed in curves:
        if not curve:
            continue
        xs, ys = zip(*curve, strict=True)
        group = label.split(":")[0]
        line = ax.step([100 * x for x in xs], [100 * y for y in ys], where="post",
                       linestyle="--" if dashed else "-", color=colours.get(group),
                       label=label)[0]  # fmt: skip
        colours.setdefault(group, line.get_color())
    if mark is not None:
        ax.axvline(100 * mark, color="grey", linestyle=":", linewidth=1)
    ax.set_xlabel("negatives accepted (%)")
    ax.set_ylabel("true positives (%)")
    ax.set_xlim(0, 100)
    ax.set_ylim(0, 100)
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    return fig


def lines_figure(series: Mapping[str, Sequence[tuple[float, float]]], title: str,
                 xlabel: str, ylabel: str):  # fmt: skip
    """One line per entry of ``series`` (label → [(x, y)]), markers at the points."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    for label, pts in series.items():
        if pts:
            xs, ys = zip(*pts, strict=True)
            ax.plot(xs, ys, marker="o", label=label)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    if len(series) > 1:
        ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


# -- gesturebot sweep ---------------------------------------------------------------------
def sweep_figure(points: Sequence[Mapping[str, Any]], title: str):
    """Each configuration as a point: negatives accepted (%) against true positives (%);
    ``points`` of {"label", "tp" (%), "negatives" (%), "paper" (bool)}; the paper's method
    drawn as a red star."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    ours = [p for p in points if not p.get("paper")]
    paper = [p for p in points if p.get("paper")]
    if ours:
        ax.scatter([p["negatives"] for p in ours], [p["tp"] for p in ours], s=22,
                   color="tab:blue", label="configurations")  # fmt: skip
        for p in ours:
            ax.annotate(p["label"], (p["negatives"], p["tp"]), fontsize=5, xytext=(3, 2),
                        textcoords="offset points")  # fmt: skip
    if paper:
        ax.scatter([p["negatives"] for p in paper], [p["tp"] for p in paper], s=120,
                   marker="*", color="tab:red", label="the paper's method", zorder=3)  # fmt: skip
    ax.set_xlabel("negatives accepted (%)")
    ax.set_ylabel("true positives (%)")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    return fig


# -- pictures of the world and of gestures ------------------------------------------------
def image_figure(panels: Sequence[tuple[np.ndarray, str]], title: str,
                 columns: int | None = None, panel_inches: float = 2.2):  # fmt: skip
    """Images side by side (``panels`` of (H, W, 3) uint8 image, its caption), each with
    its pixel axes, under one ``title``; ``columns`` per row (default all in one row)."""
    plt = pyplot()
    n = len(panels)
    cols = columns or n
    rows = math.ceil(n / cols)
    h, w = panels[0][0].shape[:2]
    size = (cols * panel_inches, rows * panel_inches * h / w + 0.7)
    fig, axes = plt.subplots(rows, cols, squeeze=False, figsize=size)
    for k, ax in enumerate(axes.flat):
        if k >= n:
            ax.axis("off")
            continue
        img, caption = panels[k]
        ax.imshow(img, interpolation="nearest")
        ax.set_title(caption, fontsize=7)
        ax.set_xlabel("u (px)", fontsize=6)
        ax.set_ylabel("v (px)", fontsize=6)
        ax.tick_params(labelsize=5)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return fig


def trajectories_figure(panels: Sequence[tuple[str, np.ndarray, float]], title: str):
    """The 6-D hand trajectories (hand minus torso, sensor frame): ``panels`` of (gesture,
    (N, 6) m, sample rate Hz), one panel each, the six coordinates as lines against time."""
    plt = pyplot()
    cols = 2 if len(panels) > 1 else 1
    rows = math.ceil(len(panels) / cols)
    fig, axes = plt.subplots(rows, cols, squeeze=False, figsize=(5.2 * cols, 2.8 * rows),
                             sharey=True)  # fmt: skip
    names = ["left x", "left y", "left z", "right x", "right y", "right z"]
    styles = ["-", "-", "-", "--", "--", "--"]
    colours = ["tab:red", "tab:green", "tab:blue"] * 2
    for k, ax in enumerate(axes.flat):
        if k >= len(panels):
            ax.axis("off")
            continue
        name, seq, hz = panels[k]
        t = np.arange(len(seq)) / hz
        for c in range(seq.shape[1]):
            ax.plot(t, seq[:, c], styles[c], color=colours[c], linewidth=1.2, label=names[c])
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("time from the gesture's start (s)")
        ax.set_ylabel("hand − torso (m)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6, ncol=2, loc="upper right")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig
