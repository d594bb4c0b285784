"""``gesturebot docs-figures``: rebuild the pictures and tables the README and docs show.

Each job below makes some files under ``docs/img`` and, for a table, rewrites the text
between ``<!-- docs-figures:NAME begin -->`` and ``<!-- docs-figures:NAME end -->`` in the
Markdown file it names: what the docs show is what the current code makes. ``--list``
names the jobs, ``--only a,b`` runs some. A test checks that every picture in docs/img is
made by a job here and linked from the docs.

Jobs (minutes on the project's 2 cores):

- ``world`` (< 1): ``docs/img/world.png``, the scene and the robot's depth view;
- ``gestures`` (< 1): ``docs/img/gestures.png`` and ``trajectories.png``, the paper's four
  gestures by the ideal user and their 6-D hand paths;
- ``body_gestures`` (1): ``docs/img/body_gestures/<name>.png``, the fourteen whole-body
  gestures;
- ``study`` (about 10): the main job, ``gesturebot run scenarios/paper_study.yaml``, at seeds
  0, 1 and 2: Fig. 4 and Table II of seed 0 (``docs/img/paper_study_fig4.png``,
  ``paper_study_table2.png``) and the README's table of the three seeds;
- ``rejection`` (about 10, 3 once ``runs/cache`` holds the sessions):
  ``docs/img/rejection_ceiling.png``, `gesturebot evaluate`'s trade-off of rejection on
  ``mixed.yaml``'s twenty novices with every other take stored (J's cut-off and the cue
  oracle, docs/sweep.md);
- ``users_table`` (2.5), ``drift`` (2), ``soak`` (3.5), ``env_agents`` (1.5): what those
  commands print, verbatim, in docs/users.md, docs/reliability.md and docs/envs.md.

The docs' other tables (the sweeps over twelve populations, the evaluations of the mixed
population, the benchmarks) take hours or depend on the machine; each names the command
that rebuilds it and carries its date.
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["JOBS", "Job", "main_docs_figures", "replace_block"]


@dataclass(frozen=True)
class Job:
    description: str
    files: tuple[str, ...]  # paths relative to the repository root
    run: Callable[[Path], None]
    blocks: tuple[tuple[str, str], ...] = ()  # (Markdown file, block name) it rewrites

    def outputs(self) -> list[str]:
        return list(self.files)


def replace_block(path: Path, name: str, text: str) -> None:
    """Put ``text`` between the ``docs-figures:name`` markers of ``path`` (a Markdown file
    that must have them)."""
    begin, end = f"<!-- docs-figures:{name} begin -->", f"<!-- docs-figures:{name} end -->"
    doc = path.read_text(encoding="utf-8")
    pattern = re.compile(re.escape(begin) + r".*?" + re.escape(end), re.S)
    if not pattern.search(doc):
        raise ValueError(f"{path}: no {begin} … {end} block to rewrite")
    doc = pattern.sub(lambda _m: f"{begin}\n{text.strip()}\n{end}", doc, count=1)
    path.write_text(doc, encoding="utf-8")


def _world(root: Path) -> None:
    from .sim.picture import scene_picture

    scene_picture(root / "docs/img/world.png")


def _gestures(root: Path) -> None:
    from .sim.picture import gesture_pictures

    gesture_pictures(root / "docs/img/gestures.png", root / "docs/img/trajectories.png")


def _body_gestures(root: Path) -> None:
    from .sim.picture import body_gesture_strips

    body_gesture_strips(root / "docs/img/body_gestures")


STUDY_SEEDS = (0, 1, 2)


def _study(root: Path) -> None:
    from .experiments.report import report_dict
    from .experiments.scenario import load_scenario
    from .experiments.study import run_study
    from .figures import fig4_figure, save, table2_figure
    from .paper import PAPER_TABLE_I
    from .progress import bar

    reps = []
    path = root / "scenarios" / "paper_study.yaml"
    if not path.exists():  # a --root elsewhere: the project's own scenario
        path = Path(__file__).resolve().parents[1] / "scenarios" / "paper_study.yaml"
    for seed in STUDY_SEEDS:
        sc = load_scenario(path, seed=seed)
        with bar(sc["users"]["count"], f"paper_study seed {seed}", unit="user") as progress:
            result = run_study(sc, None, progress)
        reps.append(report_dict(result, list(sc["protocol"]["teach"])))
    save(fig4_figure(reps[0]), root / "docs/img/paper_study_fig4.png")
    save(table2_figure(reps[0]), root / "docs/img/paper_study_table2.png")

    def pct(v: float) -> str:
        return f"{100 * v:.1f} %"

    o = [r["table_i"]["ours"] for r in reps]
    seeds = " / ".join(map(str, STUDY_SEEDS))
    t2 = np.array([r["table_ii"]["ours"] for r in reps], dtype=float)  # (seeds, 4, 4)
    mean = np.nanmean(t2, axis=0)
    off = ~np.eye(len(mean), dtype=bool)
    paper = np.array(reps[0]["table_ii"]["paper"])
    rows = [f"| | simulated, seeds {seeds} | paper |", "| --- | --- | --- |"]
    for key in ("true_positive", "false_negative", "false_positive"):
        rows.append(f"| {key.replace('_', ' ')}s | {' / '.join(pct(x[key]) for x in o)} | "
                    f"{pct(PAPER_TABLE_I[key])} |")  # fmt: skip
    rows.append(f"| Table II, intra-class J (mean of the seeds) | {np.diag(mean).min():.2f}–"
                f"{np.diag(mean).max():.2f} | {np.diag(paper).min():.2f}–"
                f"{np.diag(paper).max():.2f} |")  # fmt: skip
    rows.append(f"| Table II, inter-class J (mean of the seeds) | {mean[off].min():.2f}–"
                f"{mean[off].max():.2f} | {paper[off].min():.2f}–"
                f"{paper[off].max():.2f} |")  # fmt: skip
    gap_in = max(float(np.nanmax(np.abs(np.diag(t) - np.diag(paper)))) for t in t2)
    gap_out = max(float(np.nanmax(np.abs(t[off] - paper[off]))) for t in t2)
    rows += ["", f"Largest gap to the paper's Table II at any of these seeds: {gap_in:.3f} "
             f"(intra-class cells), {gap_out:.3f} (inter-class). Made by `gesturebot "
             f"docs-figures --only study` at the current code."]  # fmt: skip
    replace_block(root / "README.md", "study", "\n".join(rows))


def _gesturebot(root: Path, argv) -> str:
    """Run ``gesturebot ARGV`` in a new process in ``root`` (as a user would): what it
    prints; a RuntimeError with the end of its stderr when it fails."""
    import subprocess

    done = subprocess.run([sys.executable, "-m", "gesturebot", *argv], cwd=root,
                          capture_output=True, text=True, check=False)  # fmt: skip
    if done.returncode != 0:
        raise RuntimeError(f"gesturebot {' '.join(argv)} failed ({done.returncode}):\n"
                           f"{done.stderr[-2000:]}")  # fmt: skip
    return done.stdout


def _rejection(root: Path) -> None:
    import shutil
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        _gesturebot(root, ["evaluate", "--scenario", "scenarios/mixed.yaml", "--preset",
                           "novice", "--seeds", "0,1", "--cache", "runs/cache", "--protocol",
                           "ceiling", "--out", tmp])  # fmt: skip
        made = Path(tmp) / "rejection_ceiling.png"
        if not made.exists():
            raise RuntimeError("gesturebot evaluate drew no rejection_ceiling.png: is "
                               "matplotlib installed (pip install -e '.[test]')?")  # fmt: skip
        shutil.copyfile(made, root / "docs/img/rejection_ceiling.png")


def _command(doc: str, block: str, argv: tuple[str, ...]) -> Callable[[Path], None]:
    """A job that runs ``gesturebot ARGV`` in a new process (as a user would) and puts
    what it prints, verbatim, into the ``block`` of ``doc``."""

    def run(root: Path) -> None:
        start = time.perf_counter()
        stdout = _gesturebot(root, argv)
        wall = time.perf_counter() - start
        text = (f"```text\n$ gesturebot {' '.join(argv)}   # {wall:.0f} s on this machine\n"
                f"{stdout.rstrip()}\n```")  # fmt: skip
        replace_block(root / doc, block, text)

    return run


def _body_files() -> tuple[str, ...]:
    from .sim.bodygestures import BODY_GESTURES

    return tuple(f"docs/img/body_gestures/{n}.png" for n in BODY_GESTURES)


_STUDY_FILES = ("docs/img/paper_study_fig4.png", "docs/img/paper_study_table2.png")
JOBS: dict[str, Job] = {
    "world": Job("the scene and the robot's depth view (gesturebot picture)",
                 ("docs/img/world.png",), _world),
    "gestures": Job("the paper's four gestures and their hand paths",
                    ("docs/img/gestures.png", "docs/img/trajectories.png"), _gestures),
    "body_gestures": Job("the whole-body gestures", _body_files(), _body_gestures),
    "study": Job("the main job at seeds 0-2: Fig. 4, Table II, the README's table",
                 _STUDY_FILES, _study, (("README.md", "study"),)),
    "rejection": Job("the mixed novices' trade-off of rejection: J and the cue oracle",
                     ("docs/img/rejection_ceiling.png",), _rejection),
}  # fmt: skip
for _name, _doc, _argv, _what in (
    ("users_table", "docs/users.md", ("users-table",), "Table II outside the loop"),
    ("drift", "docs/reliability.md", ("drift",), "online learning and look-alikes"),
    ("soak", "docs/reliability.md", ("soak",), "24 simulated hours of the loop"),
    ("env_agents", "docs/envs.md", ("env-agents",), "the example agents' returns"),
):
    JOBS[_name] = Job(f"{_doc}: gesturebot {' '.join(_argv)} ({_what})", (),
                      _command(_doc, _name, _argv), ((_doc, _name),))  # fmt: skip


def main_docs_figures(args: argparse.Namespace) -> int:
    """CLI glue: ``gesturebot docs-figures``."""
    if args.list:
        for name, job in JOBS.items():
            print(f"{name:<14} {job.description}")
            for f in job.outputs():
                print(f"{'':<14}   {f}")
            for doc, block in job.blocks:
                print(f"{'':<14}   {doc} (its docs-figures:{block} block)")
        return 0
    names = [n.strip() for n in args.only.split(",")] if args.only else list(JOBS)
    unknown = [n for n in names if n not in JOBS]
    if unknown:
        raise SystemExit(f"gesturebot docs-figures: unknown job(s) {', '.join(unknown)}; "
                         f"known: {', '.join(JOBS)}")  # fmt: skip
    root = Path(args.root)
    for name in names:
        start = time.perf_counter()
        print(f"docs-figures: {name} ({JOBS[name].description})", flush=True)
        job = JOBS[name]
        job.run(root)
        made = job.outputs()[:3] + [f"{doc} ({block})" for doc, block in job.blocks]
        more = " …" if len(job.outputs()) > 3 else ""
        print(f"  done in {time.perf_counter() - start:.0f} s: {', '.join(made)}{more}", flush=True)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main_docs_figures(argparse.Namespace(list=False, only=None, root=".")))
