"""Every figure has a title, labelled axes with units and a legend; each is read back
with Pillow (not the project's own code); a run's 3-D log is read back by rerun's reader."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gesturebot.figures import (
    FigureError,
    check,
    confusion_figure,
    fig4_figure,
    learning_figure,
    pyplot,
    save,
    sweep_figure,
    table2_figure,
    trajectories_figure,
)

from .test_sim_tools import read_png


def _report():
    """A small run report as `gesturebot run` writes it: 2 users, 2 gestures."""
    cmds = []
    for user in (1, 2):
        for k in range(3):
            for g, base in (("wave", 0.6), ("point", 0.5)):
                cmds.append({"user": user, "gesture": g, "expected": g, "examples_before": k + 1,
                             "costs": {"wave": base - 0.05 * k + 0.02 * user, "point": 1.4},
                             "bystander": False})  # fmt: skip
    return {"scenario": "tiny", "seed": 0, "users": 2, "commands": cmds,
            "table_ii": {"gestures": ["wave", "point"], "ours": [[0.5, 1.4], [1.3, None]],
                         "paper": None}}  # fmt: skip


def test_a_figure_without_title_labels_units_or_legend_is_refused(tmp_path):
    plt = pyplot()
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    with pytest.raises(FigureError, match="title"):
        check(fig)
    ax.set_title("t")
    with pytest.raises(FigureError, match="x axis has no label"):
        check(fig)
    ax.set_xlabel("time")
    ax.set_ylabel("height (m)")
    with pytest.raises(FigureError, match="no unit"):
        check(fig)
    ax.set_xlabel("time (s)")
    check(fig)
    ax.plot([0, 1], [1, 0], label="b")
    ax.lines[0].set_label("a")
    with pytest.raises(FigureError, match="no legend"):
        check(fig)
    ax.legend()
    check(fig)
    # named ticks (categories) need no unit
    fig2, ax2 = plt.subplots()
    ax2.imshow(np.eye(2))
    ax2.set_xticks([0, 1], ["wave", "point"])
    ax2.set_yticks([0, 1], ["wave", "point"])
    ax2.set_xlabel("known")
    ax2.set_ylabel("performed")
    ax2.set_title("t")
    check(fig2)
    ax.set_title("")
    with pytest.raises(FigureError, match="title"):
        save(fig, tmp_path / "x.png")
    assert not (tmp_path / "x.png").exists()  # nothing is written for a refused figure
    plt.close("all")


def test_the_study_figures_are_readable_and_deterministic(tmp_path):
    rep = _report()
    a = read_png(save(fig4_figure(rep), tmp_path / "fig4.png"))
    read_png(save(table2_figure(rep), tmp_path / "table2.png"))
    # the same report, the same bytes (no timestamp in the file)
    save(fig4_figure(rep), tmp_path / "again.png")
    assert (tmp_path / "again.png").read_bytes() == (tmp_path / "fig4.png").read_bytes()
    assert a.shape[1] > 500
    assert fig4_figure({"commands": [], "table_ii": {"gestures": []}}) is None


def test_evaluate_and_sweep_figures_are_readable(tmp_path):
    summary = {"confusion": {"wave": {"wave": 3, "(none)": 1}, "negative": {"point": 2}}}
    read_png(save(confusion_figure(summary, "answers"), tmp_path / "c.png"))
    curves = [("paper", [(0.1, 80.0), (0.5, 90.0)], "stream"),
              ("paper", [(0.1, 80.0), (0.5, 85.0)], "stream, no learning"),
              ("paper", [(0.1, 82.0), (0.5, 93.0)], "stream, right answers learned")]  # fmt: skip
    read_png(save(learning_figure(curves, "learning"), tmp_path / "l.png"))
    fig = learning_figure([*curves, ("peer", [(0.1, 30.0)], "stream")], "learning")
    colours = [line.get_color() for line in fig.axes[0].lines]
    assert len(set(colours[:3])) == 1 and colours[3] != colours[0]  # one per configuration
    assert [line.get_linestyle() for line in fig.axes[0].lines[:3]] == ["-", "--", ":"]
    with pytest.raises(ValueError, match="unknown stream run 'one-shot'"):
        learning_figure([("paper", [(0.1, 80.0)], "one-shot")], "learning")
    pts = [{"label": "a", "tp": 90.0, "negatives": 20.0, "paper": False},
           {"label": "p", "tp": 88.0, "negatives": 70.0, "paper": True}]  # fmt: skip
    read_png(save(sweep_figure(pts, "sweep"), tmp_path / "s.png"))
    seq = np.sin(np.linspace(0, 3, 60))[:, None] * np.ones((1, 6))
    read_png(save(trajectories_figure([("wave", seq, 30.0)], "hands"), tmp_path / "t.png"))


def test_the_sweep_writes_its_plot(tmp_path):
    from gesturebot.experiments.sweep import write_sweep_figures

    row = {"cut": "detectors", "negatives": 10, "preset": "novice", "label": "", "band": 10,
           "features": "paper", "rule": "paper", "rule_params": {}, "learn_below": None,
           "tp_rate": 0.9, "negatives_fp_rate": 0.5}  # fmt: skip
    other = dict(row, features="body", tp_rate=0.95, negatives_fp_rate=0.2)
    names = write_sweep_figures({"scenario": "s", "table": [row, other]}, tmp_path)
    assert names == ["sweep_novice.png"]
    read_png(tmp_path / names[0])


def test_every_picture_in_docs_is_made_by_docs_figures_and_linked():
    from pathlib import Path

    from gesturebot.docsfigures import JOBS

    root = Path(__file__).resolve().parents[1]
    made = {p for job in JOBS.values() for p in job.outputs()}
    on_disk = {p.relative_to(root).as_posix() for p in (root / "docs" / "img").rglob("*.png")}
    assert on_disk <= made, f"pictures in docs/img that no job makes: {on_disk - made}"
    text = (root / "README.md").read_text() + "".join(
        p.read_text() for p in (root / "docs").glob("*.md")
    )
    for p in sorted(made):
        link = p.removeprefix("docs/")
        assert link in text, f"{p} is not linked from the docs"
    for job in JOBS.values():  # every table a job rewrites has its markers in its file
        for doc, name in job.blocks:
            body = (root / doc).read_text()
            assert body.count(f"<!-- docs-figures:{name} begin -->") == 1, (doc, name)
            assert body.count(f"<!-- docs-figures:{name} end -->") == 1, (doc, name)


def test_a_table_block_is_rewritten_and_a_missing_one_is_an_error(tmp_path):
    from gesturebot.docsfigures import replace_block

    doc = tmp_path / "d.md"
    doc.write_text(
        "before\n<!-- docs-figures:t begin -->\nold\n<!-- docs-figures:t end -->\nafter\n"
    )
    replace_block(doc, "t", "new | table")
    assert doc.read_text() == ("before\n<!-- docs-figures:t begin -->\nnew | table\n"
                               "<!-- docs-figures:t end -->\nafter\n")  # fmt: skip
    with pytest.raises(ValueError, match="no <!-- docs-figures:u begin -->"):
        replace_block(doc, "u", "x")


def test_docs_figures_rebuilds_pictures_into_a_folder(tmp_path, capsys):
    from gesturebot.cli import main

    assert main(["docs-figures", "--list"]) == 0
    listed = capsys.readouterr().out
    assert "world" in listed and "study" in listed
    assert main(["docs-figures", "--only", "world", "--root", str(tmp_path)]) == 0
    read_png(tmp_path / "docs" / "img" / "world.png")
    with pytest.raises(SystemExit, match="unknown"):
        main(["docs-figures", "--only", "nothing"])


def test_a_run_logs_its_3d_replay_for_rerun(tmp_path):
    """`gesturebot run scenarios/paper_study.yaml --rerun out.rrd` (one user, one command
    per gesture): rerun's own reader loads the file and finds the skeletons, the robot's
    pose, the depth image and the recognitions; the report is the run's without it."""
    pytest.importorskip("rerun")
    from pathlib import Path

    from rerun.chunk import RrdReader

    from gesturebot.cli import main

    root = Path(__file__).resolve().parents[1]
    rrd = tmp_path / "out.rrd"
    args = ["run", str(root / "scenarios" / "paper_study.yaml"), "--users", "1",
            "--set", "protocol.commands_each=1", "--workers", "1"]  # fmt: skip
    assert main([*args, "--out", str(tmp_path / "a"), "--rerun", str(rrd)]) == 0
    reader = RrdReader(rrd)
    (store,) = reader.recordings()
    assert store.application_id == "gesturebot"
    chunks = reader.stream().to_chunks()
    entities = {c.entity_path for c in chunks}
    assert any(e.startswith("/user_01/world/skeletons/") and e.endswith("/joints")
               for e in entities)  # fmt: skip
    assert {"/user_01/world/robot", "/user_01/camera/depth", "/user_01/events",
            "/user_01/recognition/answer"} <= entities  # fmt: skip
    assert any(e.startswith("/user_01/recognition/J/") for e in entities)
    assert any(e.startswith("/user_01/world/gesture_window/") for e in entities)
    cols = {n for c in chunks if c.entity_path == "/user_01/camera/depth"
            for n in c.to_record_batch().schema.names}  # fmt: skip
    assert any("DepthImage" in n for n in cols)
    assert not list(tmp_path.glob("out.rrd.*"))  # the per-user parts were merged and removed
    # logging changes nothing the run measures
    assert main([*args, "--out", str(tmp_path / "b")]) == 0
    a = json.loads((tmp_path / "a" / "report.json").read_text())
    b = json.loads((tmp_path / "b" / "report.json").read_text())
    assert a == b


def test_without_rerun_sdk_a_rerun_run_is_refused_before_it_starts(tmp_path, monkeypatch,
                                                                   capsys):  # fmt: skip
    import sys

    from gesturebot.cli import main

    path = tmp_path / "tiny.yaml"
    path.write_text("name: tiny\nusers: {count: 1}\nworld: {render: false}\n"
                    "protocol: {teach: [wave], commands_each: 1,"
                    " behaviour_of: {wave: move_left}}\n")  # fmt: skip
    monkeypatch.setitem(sys.modules, "rerun", None)  # `import rerun` fails
    assert main(["run", str(path), "--out", str(tmp_path / "r"), "--rerun", "x.rrd"]) == 2
    assert "pip install 'gesturebot[viz]'" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()  # nothing ran
