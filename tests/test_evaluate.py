"""``gesturebot evaluate``: the one-shot, stream (with and without learning) and paper
protocols on labelled takes — a folder of each import format, and simulated people.

What a user relies on: every protocol presents what it says (one command per gesture and
person for one-shot; every other take, in a seeded random order, for the stream, the same
order without learning; four rounds for the paper's), the counts add up, the paper's method
and the peer are always in the report, and one command turns a folder into report.md,
report.json and the figures.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from gesturebot.cli import main
from gesturebot.experiments.evaluate import (
    Config,
    default_configs,
    evaluate_takes,
    operating_point,
    report_markdown,
    run_protocol,
    session_takes,
)
from gesturebot.recognition import configuration
from gesturebot.sensing.importers import (
    write_azure_kinect,
    write_bvh,
    write_kinect_v2_blocks,
    write_kinect_v2_rows,
)
from gesturebot.sensing.recording import Segment, write_recording
from gesturebot.sensing.takefolder import load_takes

from .test_importers import take

#: Three gestures of the right hand far apart, and a negative (the hand held still).
PATHS = {
    "circle": lambda ph: (-0.2, 0.15 * np.cos(ph), 0.3 + 0.15 * np.sin(ph)),
    "swipe": lambda ph: (-0.2, 0.3 * np.sin(ph / 2), 0.3),
    "lift": lambda ph: (-0.1, 0.0, 0.5 * np.sin(ph / 2)),
    "negative_still": lambda ph: (-0.05, 0.0, 0.02),
}
TAKES = 3  # per gesture and person


def make_folder(root, writer, ext, persons=("p1", "p2")):
    for i, person in enumerate(persons):
        for label, path in PATHS.items():
            for k in range(TAKES if not label.startswith("negative") else 2):
                d = root / person / label
                d.mkdir(parents=True, exist_ok=True)
                writer(d / f"t{k}.{ext}", take(45 + 3 * k, seed=10 * i + k, hand_path=path))
    return root


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return make_folder(tmp_path_factory.mktemp("takes"), write_kinect_v2_rows, "csv")


def test_each_protocol_presents_what_it_says(folder):
    takes, problems = load_takes(folder)
    assert not problems
    paper = Config("paper", configuration("paper"))
    one = run_protocol("one-shot", paper, takes)
    assert sum(not t["negative"] for t in one) == 2 * 3  # one command per gesture, person
    assert sum(t["negative"] for t in one) == 2 * 2
    stream = run_protocol("stream", paper, takes, seed=1)
    control = run_protocol("stream", paper, takes, seed=1, learn=False)
    assert sum(not t["negative"] for t in stream) == 2 * 3 * (TAKES - 1)
    assert [t["source"] for t in stream] == [t["source"] for t in control]  # the same order
    other = run_protocol("stream", paper, takes, seed=2)
    assert [t["source"] for t in stream] != [t["source"] for t in other]
    assert not any(t["learned"] for t in control)
    assert any(t["learned"] for t in stream)
    # examples stored grow with use; the k-th showing counts up per gesture
    kth = [t["kth"] for t in stream if t["truth"] == "circle" and t["person"] == "p1"]
    assert kth == list(range(1, TAKES))
    rounds = run_protocol("paper", paper, takes)
    assert sum(t["negative"] for t in rounds) == 0
    # round by round, in teaching order (the folder's sorted order)
    assert [t["truth"] for t in rounds[:6]] == ["circle", "lift", "swipe"] * 2


def _lifts_made_as_swipes(takes):
    """p1's later takes of "lift" made as swipes: taken for "swipe", wrong answers."""
    from dataclasses import replace

    swipe = {t.source[-6:]: t for t in takes if t.person == "p1" and t.label == "swipe"}
    return [replace(t, frames=swipe[t.source[-6:]].frames)
            if t.person == "p1" and t.label == "lift" and not t.source.endswith("t0.csv")
            else t for t in takes]  # fmt: skip


def test_the_oracle_teacher_learns_right_answers_and_nothing_else(folder, monkeypatch):
    from gesturebot.experiments import evaluate
    from gesturebot.experiments.evaluate import RIGHT_ONLY

    takes = _lifts_made_as_swipes(load_takes(folder)[0])
    paper = Config("paper", configuration("paper"))
    # seed 5: p1's two lifts (answered "swipe") come before p1's two swipes
    policy = run_protocol("stream", paper, takes, seed=5)
    control = run_protocol("stream", paper, takes, seed=5, learn=False)

    def no_cues(*args):
        raise AssertionError("the oracle teacher's library changes: it describes no decision")

    monkeypatch.setattr(evaluate, "trial_cues", no_cues)
    oracle = run_protocol("stream", paper, takes, seed=5, learn=RIGHT_ONLY)
    assert [t["source"] for t in oracle] == [t["source"] for t in control]  # the same order
    p1 = [(t["truth"], t["answer"]) for t in oracle if t["person"] == "p1" and not t["negative"]]
    assert p1.index(("lift", "swipe")) < p1.index(("swipe", "swipe"))
    # the paper's policy stores its wrong answers as swipes: p1's swipes meet 3 and 4 examples
    swipes = [t["stored"] for t in policy if t["person"] == "p1" and t["truth"] == "swipe"]
    assert swipes == [3, 4]
    # the oracle stored none of them: the demonstration, then the first swipe itself
    swipes = [t["stored"] for t in oracle if t["person"] == "p1" and t["truth"] == "swipe"]
    assert swipes == [1, 2]
    assert [t["learned"] for t in oracle if t["answer"] == "swipe" and t["truth"] == "lift"] == [
        False, False]  # fmt: skip
    assert all(t["learned"] for t in oracle if t["answer"] == t["truth"])
    assert not any(t["learned"] for t in oracle if t["negative"] or t["answer"] is None)
    assert not any("cues" in t for t in oracle)


def _circles(person, spec, seed):
    """Takes of ``person``: one circle of the right hand per (label, radius m) of ``spec``."""
    from gesturebot.sensing.takefolder import LabelledTake

    def circle(r):
        return lambda ph: (-0.2, r * np.cos(ph), 0.3 + r * np.sin(ph))

    return [LabelledTake(person, label, tuple(take(45, seed=seed + k, hand_path=circle(r))),
                         f"{person}/{label}/t{k}")
            for k, (label, r) in enumerate(spec)]  # fmt: skip


def _shrinking_circles(person="p3"):
    """A person whose circles shrink take by take (radius 0.30, 0.22, 0.14, 0.08 m): under
    a tight bound each is near the one before it only, so what is learned decides."""
    return _circles(person, [("circle", r) for r in (0.30, 0.22, 0.14, 0.08)], seed=40)


def _big_and_small_circles(person="p5"):
    """A person with a big and a small circle (radius 0.30 and 0.08 m) whose big circles
    are drawn smaller (0.14: nearer the small one, a wrong answer; 0.20: nearer the big
    one, unless the wrong answer was learned as a small circle)."""
    spec = [("big", 0.30), ("small", 0.08), ("big", 0.14), ("big", 0.20), ("small", 0.085)]
    return _circles(person, spec, seed=60)


def test_what_learning_adds_is_reported_against_the_control(folder):
    from gesturebot.recognition.configs import config_from_text

    takes = (_lifts_made_as_swipes(load_takes(folder)[0]) + _shrinking_circles()
             + _big_and_small_circles())  # fmt: skip
    tight = Config("tight", config_from_text("tight:rule=paper:bound=0.15")[1])
    rep = evaluate_takes(takes, [tight, Config("jackknife", configuration("jackknife"))],
                         ["stream"], seed=1)  # fmt: skip
    runs = {(r["config"], r["protocol"]): r["summary"] for r in rep["results"]}
    text = report_markdown(rep)
    table = text.split("## What learning adds (stream)")[1].split("\n## ")[0]
    rows = {
        line.split(" | ")[0][2:]: line.strip("| ").split(" | ")
        for line in table.splitlines()
        if line.startswith("| ") and "---" not in line
    }
    control = runs[("tight", "stream, no learning")]
    policy, oracle = runs[("tight", "stream")], runs[("tight", "stream, right answers learned")]
    # learning the shrinking circles helps; the policy also learns a wrong answer, which
    # costs it a later command: the three runs differ, so each column is its own run's
    assert control["tp"] < oracle["tp"] and policy["tp"] < oracle["tp"]
    assert policy["false_positives_second_half"] != oracle["false_positives_second_half"]
    cells = rows["tight"]
    assert cells[1] == f"{100 * control['tp_rate']:.1f} % ({control['tp']})"
    assert cells[2] == f"{100 * policy['tp_rate']:.1f} % ({policy['tp']})"
    assert cells[3] == f"{100 * (policy['tp_rate'] - control['tp_rate']):+.1f}"
    assert cells[4] == (f"{policy['false_positives_first_half']} → "
                        f"{policy['false_positives_second_half']}")  # fmt: skip
    assert cells[5] == f"{100 * oracle['tp_rate']:.1f} % ({oracle['tp']})"
    assert cells[6] == f"{100 * (oracle['tp_rate'] - control['tp_rate']):+.1f}"
    assert cells[7] == (f"{oracle['false_positives_first_half']} → "
                        f"{oracle['false_positives_second_half']}")  # fmt: skip
    # the peer keeps one example: it is said to learn nothing, and has no oracle run
    assert "keeps one example" in rows["jackknife"][2]
    assert ("jackknife", "stream, right answers learned") not in runs


@pytest.mark.parametrize("name", ["paper", "jackknife"])
def test_the_ceiling_stores_every_other_take_of_the_person_and_never_the_query(folder, name):
    takes, _ = load_takes(folder)
    config = Config(name, configuration(name))  # jackknife keeps one example: raised here
    trials = run_protocol("ceiling", config, takes)
    commands = [t for t in trials if not t["negative"]]
    # every command once (its k-th showing), the negatives once
    assert len(commands) == 2 * 3 * (TAKES - 1)
    assert sorted(t["source"] for t in commands) == sorted(
        t.source for t in takes if not t.label.startswith("negative") and t.source.endswith(
            tuple(f"t{k}.csv" for k in range(1, TAKES))))  # fmt: skip
    assert sum(t["negative"] for t in trials) == 2 * 2
    assert {t["kth"] for t in commands} == set(range(1, TAKES))
    # the demonstration and every other command stored, the query itself not (its J > 0)
    assert all(t["stored"] == TAKES - 1 for t in commands)
    assert all(t["true_cost"] > 0 for t in commands)
    assert not any(t["learned"] for t in trials)
    with pytest.raises(ValueError, match="ceiling"):
        run_protocol("no-such", config, takes)
    rep = evaluate_takes(takes, [config], ["ceiling"])
    assert "operating_point" in rep["results"][0]["summary"]  # it learns nothing
    assert f"| {name} | ceiling | {len(commands)} |" in report_markdown(rep)


def test_the_report_adds_up_and_shows_the_paper_and_the_peer(folder, tmp_path):
    from gesturebot.experiments.evaluate import write_figures

    from .test_sim_tools import read_png

    takes, _ = load_takes(folder)
    rep = evaluate_takes(takes, default_configs(), seed=0)
    # every figure of every protocol: Pillow reads it back, none is blank
    names = write_figures(rep, tmp_path)
    assert {"fig4.png", "kth.png", "learning.png", "rejection_one_shot.png",
            "rejection_stream_no_learning.png"} <= set(names)  # fmt: skip
    assert sum(n.startswith("confusion_") for n in names) == len(rep["results"])
    for name in names:
        read_png(tmp_path / name)
    names = {r["config"] for r in rep["results"]}
    assert names == {"paper", "recommended", "jackknife"}
    protocols = [r["protocol"] for r in rep["results"] if r["config"] == "paper"]
    assert protocols == ["one-shot", "stream", "stream, no learning",
                         "stream, right answers learned", "paper"]  # fmt: skip
    # the peer keeps one example: an oracle teacher would learn nothing, so it is not run
    peer = [r["protocol"] for r in rep["results"] if r["config"] == "jackknife"]
    assert peer == ["one-shot", "stream", "stream, no learning", "paper"]
    for r in rep["results"]:
        s = r["summary"]
        assert s["tp"] + s["fp"] + s["fn"] == s["commands"]
        assert sum(sum(row.values()) for row in s["confusion"].values()) == (
            s["commands"] + s["negatives"]
        )
        assert s["false_positives_first_half"] + s["false_positives_second_half"] == (
            s["fp"] + s["negatives_accepted"]
        )
    paper_one = next(r for r in rep["results"] if r["config"] == "paper"
                     and r["protocol"] == "one-shot")["summary"]  # fmt: skip
    assert paper_one["tp_rate"] == 1.0  # three gestures far apart
    text = report_markdown(rep)
    assert "| paper | one-shot | 6 | 100.0 % (6)" in text
    one_shot_row = next(line for line in text.splitlines() if line.startswith("| paper | one-shot"))
    assert "| — |" in one_shot_row  # its order has no halves to compare
    assert "Confusion matrix: jackknife, stream" in text
    # another cut-off only where nothing was learned: one-shot and the stream's control
    pointed = {r["protocol"] for r in rep["results"] if "operating_point" in r["summary"]}
    assert pointed == {"one-shot", "stream, no learning"}
    assert "## Another cut-off of J (runs that learn nothing)" in text


def _trial(truth, candidate, cost):
    negative = truth is None
    return {"negative": negative, "truth": "negative" if negative else truth,
            "candidate": candidate, "cost": cost}  # fmt: skip


def test_another_cut_off_counts_what_it_would_accept():
    cmds = [_trial("a", "a", 0.2), _trial("b", "b", 0.5), _trial("a", "b", 0.7),
            _trial("b", "b", 0.9), _trial("a", None, None)]  # fmt: skip
    many = [_trial(None, "a", 0.6)] + [_trial(None, "b", 2.0)] * 49
    o = operating_point(cmds + many)  # 2 % of 50: one negative may pass
    assert o["negatives_allowed"] == 1 and o["cutoff"] == 2.0
    assert (o["tp"], o["fp"]) == (3, 1) and o["tp_rate"] == 3 / 5
    assert o["cutoff_zero_fp"] == 0.7 and o["tp_zero_fp"] == 2
    few = operating_point(cmds + many[:10])  # none may pass: below the negative at 0.6
    assert few["negatives_allowed"] == 0 and few["cutoff"] == 0.6
    assert (few["tp"], few["fp"], few["tp_zero_fp"]) == (2, 0, 2)
    unscored = operating_point(cmds + [_trial(None, None, None)] * 10)
    assert unscored["cutoff"] is None  # no negative ever has a candidate: no limit
    assert (unscored["tp"], unscored["fp"], unscored["cutoff_zero_fp"]) == (3, 1, 0.7)


@pytest.mark.parametrize(("writer", "ext"), [(write_azure_kinect, "json"),
                                             (write_kinect_v2_blocks, "skeleton"),
                                             (write_bvh, "bvh")])  # fmt: skip
def test_one_command_evaluates_a_folder_of_each_format(tmp_path, writer, ext, capsys):
    root = make_folder(tmp_path / "in", writer, ext, persons=("p1",))
    out = tmp_path / "out"
    assert main(["evaluate", str(root), "--out", str(out), "--protocol", "one-shot,stream"]) == 0
    rep = json.loads((out / "report.json").read_text())
    assert rep["persons"] == 1 and rep["takes"] == 3 * TAKES + 2
    assert (out / "report.md").read_text().startswith("# Evaluation on recorded takes")
    from .test_sim_tools import read_png

    for name in ("kth.png", "learning.png", "confusion_paper_one_shot.png",
                 "confusion_paper_stream_no_learning.png"):  # fmt: skip
        read_png(out / name)  # Pillow reads it; not blank
    assert json.loads((out / "timing.json").read_text())["total"] > 0
    assert "wrote" in capsys.readouterr().out


def test_project_recordings_are_evaluated_and_damage_is_reported(tmp_path, capsys):
    root = tmp_path / "in"
    root.mkdir()
    for person in ("p1", "p2"):
        frames, segments, t0 = [], [], 0.0
        for label, path in PATHS.items():
            for k in range(2):
                part = take(45, seed=k, hand_path=path)
                frames += [type(f)(f.stamp + t0, 1, f.positions, f.confidence) for f in part]
                segments.append(Segment(label, 1, t0, t0 + part[-1].stamp))
                t0 += part[-1].stamp + 0.5
        write_recording(root / f"{person}.jsonl", frames, segments)
    text = (root / "p2.jsonl").read_text().split("\n")
    text[5] = text[5][: len(text[5]) // 2]  # a broken line: the file is refused
    (root / "p2.jsonl").write_text("\n".join(text))
    out = tmp_path / "out"
    assert main(["evaluate", str(root), "--out", str(out), "--protocol", "one-shot"]) == 0
    printed = capsys.readouterr().out
    assert "p2.jsonl:6:" in printed
    rep = json.loads((out / "report.json").read_text())
    assert rep["persons"] == 1 and any("p2.jsonl:6:" in p for p in rep["problems"])
    assert main(["evaluate", str(root), "--out", str(out), "--strict"]) == 2


SCENARIO = """
name: tiny_evaluate
users: {preset: novice, count: 1}
world: {behaviours: false, render: false}
protocol:
  teach: [move_right, wave]
  commands_each: 2
  everyday: [scratch_head]
  everyday_each: 1
  everyday_armed: true
"""


def test_simulated_people_are_evaluated_from_their_recorded_sessions(tmp_path, capsys):
    pytest.importorskip("pybullet")
    from gesturebot.experiments.scenario import load_scenario
    from gesturebot.experiments.takesets import population_scenario, record_session

    path = tmp_path / "tiny.yaml"
    path.write_text(SCENARIO)
    sc = population_scenario(load_scenario(path), "novice", 0)
    sess = record_session(sc, 0, tmp_path / "cache")
    takes = session_takes(sess, "u0")
    assert [t.label for t in takes].count("move_right") == 3  # the demonstration + 2
    assert [t.label for t in takes].count("negative_scratch_head") == 1
    out = tmp_path / "out"
    assert main(["evaluate", "--scenario", str(path), "--cache", str(tmp_path / "cache"),
                 "--out", str(out), "--protocol", "one-shot,stream"]) == 0  # fmt: skip
    rep = json.loads((out / "report.json").read_text())
    stream = next(r for r in rep["results"] if r["config"] == "paper"
                  and r["protocol"] == "stream")["summary"]  # fmt: skip
    assert stream["commands"] == 2 * 2 and stream["negatives"] == 1
    assert f"people from {path} (novice; seeds 0)," in (out / "report.md").read_text()


def test_a_scenario_key_overridden_is_another_recording_in_the_cache(tmp_path):
    from gesturebot.experiments.scenario import load_scenario
    from gesturebot.experiments.takesets import cache_path, population_scenario

    path = tmp_path / "tiny.yaml"
    path.write_text(SCENARIO)
    plain = population_scenario(load_scenario(path), "novice", 0)
    quiet = population_scenario(load_scenario(path, overrides=["tracker.noise=false"]),
                                "novice", 0)  # fmt: skip
    assert quiet["tracker"]["noise"] is False
    # another recording: a session of the plain scenario is never read back for it
    assert cache_path(plain, 0, tmp_path) != cache_path(quiet, 0, tmp_path)


@pytest.mark.parametrize("argv, message", [
    (["--scenario", "{tiny}", "--set", "tracker.nosie=false"], "did you mean 'noise'"),
    (["--scenario", "{tiny}", "--seeds", "0,x"], "--seeds: integers ≥ 0 such as 0,1, got '0,x'"),
    (["--scenario", "{tiny}", "--preset", "novice,bogus"], "unknown preset 'bogus'"),
    (["--scenario", "{tiny}", "--protocol", "one-shot,foo"], "unknown protocol 'foo'"),
    (["--scenario", "{tiny}", "--config", "x:bogus=1"], "--config: bogus"),
    (["--scenario", "{missing}"], "cannot read"),
    (["{folder}", "--set", "tracker.noise=false"], "--set changes a scenario: give --scenario"),
    (["--scenario", "{tiny}", "--seeds=-1"], "--seeds: integers ≥ 0"),
    (["--scenario", "{tiny}", "--seeds", "0,0"], "--seeds: 0, 0 names one twice"),
    (["--scenario", "{tiny}", "--preset", "novice,novice"], "names one twice"),
    (["--scenario", "{tiny}", "--config", "x:features=bogus"], "unknown feature set 'bogus'"),
    (["--scenario", "{tiny}", "--set", "users.overrides=[1"], "users.overrides"),
    (["{missing}"], "not a folder of takes"),
    (["{folder}", "--preset", "novice"], "choose simulated people: give --scenario"),
])  # fmt: skip
def test_bad_arguments_are_refused_before_anything_is_recorded(tmp_path, folder, argv, message):
    path = tmp_path / "tiny.yaml"
    path.write_text(SCENARIO)
    names = {"tiny": path, "missing": tmp_path / "missing.yaml", "folder": folder}
    cache = tmp_path / "cache"
    with pytest.raises(SystemExit) as err:
        main(["evaluate", *(a.format(**names) for a in argv), "--cache", str(cache),
              "--out", str(tmp_path / "out")])  # fmt: skip
    assert str(err.value).startswith("gesturebot evaluate: ")
    assert message in str(err.value) and "\n" not in str(err.value)
    assert not cache.exists() and not (tmp_path / "out").exists()


def test_an_output_folder_that_cannot_be_written_is_refused_before_the_work(tmp_path, folder):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.raises(SystemExit, match=r"--out .*file/out"):
        main(["evaluate", str(folder), "--out", str(blocker / "out")])


def test_a_run_without_trials_draws_no_confusion_matrix(tmp_path, folder):
    from gesturebot.experiments.evaluate import write_figures

    takes = [t for t in load_takes(folder)[0] if t.source.endswith("t0.csv")]  # one take each
    rep = evaluate_takes(takes, [Config("paper", configuration("paper"))], ["paper"])
    assert rep["results"][0]["trials"] == []  # nothing to present after the demonstrations
    assert not any(n.startswith("confusion_") for n in write_figures(rep, tmp_path))


def test_the_spread_of_take_lengths_is_over_one_persons_takes_of_one_gesture(folder):
    from gesturebot.experiments.evaluate import length_spread
    from gesturebot.sensing.takefolder import LabelledTake

    def lt(person, label, seconds):
        n = round(seconds * 30) + 1
        frames = take(max(n, 2))[:n]
        return LabelledTake(person, label, tuple(frames), f"{person}/{label}/{seconds}")

    takes = [lt("p1", "a", 2.0), lt("p1", "a", 1.0), lt("p1", "a", 1.5),  # longest first
             lt("p2", "a", 3.0),  # another person's: no pair with p1's
             lt("p1", "b", 1.0), lt("p1", "b", 1.2),
             lt("p1", "b", 0.0),  # one frame: no duration, no pair
             lt("p1", "negative", 1.0), lt("p1", "negative", 9.0)]  # fmt: skip
    s = length_spread(takes)
    # p1's a: 2/1, 2/1.5, 1.5/1; p1's b: 1.2/1
    ratios = [1.0, 1 / 3, 0.5, 0.2]
    assert s["pairs"] == 4
    assert s["median"] == pytest.approx(np.median(ratios))
    assert s["p95"] == pytest.approx(np.percentile(ratios, 95))
    assert s["max"] == pytest.approx(1.0)
    assert length_spread(takes[3:4]) is None
    # the report says it, for the fixture folder's takes too (45, 48, 51 frames at 30 Hz)
    folder_takes, _ = load_takes(folder)
    rep = evaluate_takes(folder_takes, [Config("paper", configuration("paper"))], ["one-shot"])
    assert rep["length_spread"]["max"] == pytest.approx(50 / 44 - 1)
    assert "differ in length by a median of 6.8 %" in report_markdown(rep)


def test_every_stream_run_has_a_line_style_in_the_learning_figure():
    from gesturebot.experiments.evaluate import STREAM_RUNS
    from gesturebot.figures import LEARNING_STYLES

    assert set(LEARNING_STYLES) == {name for _, name in STREAM_RUNS}
