"""``gesturebot sweep``: a grid of recogniser variants over a scenario's recorded sessions.

Each user's session is recorded once through the simulated study and replayed through the
robot's loop per variant. A small grid runs on the local process pool and on a local Ray
instance (Ray is in the test extra, so CI runs it for real); both must give the same table,
the table must add up, recorded sessions must replay from the cache exactly, and — what the
sweep is for — a cell must measure what ``gesturebot run`` measures: act for act at the
recogniser the sessions were recorded with, and within a point of true positives with the
same false positives at another.
"""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

pytest.importorskip("pybullet")

from gesturebot.experiments.scenario import load_scenario
from gesturebot.experiments.sweep import format_table, parse_rule, run_sweep, verdicts
from gesturebot.experiments.takesets import (
    load_session,
    population_scenario,
    record_session,
    replay_session,
    scripted_session,
)
from gesturebot.recognition import RECOMMENDED, Recognizer
from gesturebot.recognition.configs import config_from_text

SCENARIO = """
name: tiny
users: {preset: novice, count: 2}
world: {behaviours: false, render: false}
protocol:
  teach: [move_right, move_left, wave]
  commands_each: 1
  everyday: [scratch_head, small_circle]
  everyday_each: 2
  everyday_armed: true
"""
GRID = dict(bands=[10], feature_sets=["paper", "body"], rules=["paper", "margin:ratio=0.9"],
            presets=["novice"], seeds=[0])  # fmt: skip


@pytest.fixture(scope="module")
def scenario(tmp_path_factory):
    path = tmp_path_factory.mktemp("sweep") / "tiny.yaml"
    path.write_text(SCENARIO)
    return load_scenario(path)


@pytest.fixture(scope="module")
def local(scenario, tmp_path_factory):
    cache = tmp_path_factory.mktemp("cache")
    return run_sweep(scenario, workers=2, cache=cache, **GRID), cache


def test_the_table_has_a_row_per_set_up_that_adds_up_best_first(local):
    report, _ = local
    table = report["table"]
    assert len(table) == 4 and {r["config"] for r in table} == {
        "R=10 paper paper", "R=10 paper margin:ratio=0.9", "R=10 body paper",
        "R=10 body margin:ratio=0.9"}  # fmt: skip
    for row in table:
        assert row["commands"] == 2 * 3 * 1  # users × gestures × commands each
        assert row["tp"] + row["fp"] + row["fn"] == row["commands"]
        assert row["negatives"] == 2 * 2  # users × everyday motions each
        assert row["demonstrations"] >= 2 * 3
        assert row["fp_all"] == row["fp"] + row["negatives_fp"]  # behaviours nobody asked for
        assert row["wrong"] == row["commands"] - row["tp"] + row["negatives_fp"]  # acts wrong
    keys = [(r["wrong"], r["fp_all"], -r["tp_rate"]) for r in table]
    assert keys == sorted(keys)
    text = format_table(report)
    assert text.count("\n") == 1 + len(table) and "| 1 |" in text
    # every cell keeps each user's acts, in the order they were made
    cell = report["cells"][0]
    assert [u["user"] for u in cell["users"]] == [1, 2]
    kinds = [a["kind"] for a in cell["users"][0]["acts"]]
    assert kinds[:3] == ["teach"] * 3 and kinds.count("everyday") == 2
    # throughput: every act recorded once, every variant's commands and negatives scored
    tp = report["throughput"]
    assert tp["workers"] == 2 and tp["record_s"] > 0 and tp["replay_s"] > 0
    first = report["cells"][0]
    assert tp["acts_recorded"] == first["commands"] + first["negatives"] + first["demonstrations"]
    assert tp["commands_scored"] == sum(r["commands"] + r["negatives"] for r in table)
    assert tp["commands_scored_per_s"] == tp["commands_scored"] / tp["replay_s"]


def test_the_named_configurations_stand_beside_the_grid_without_twins(scenario, local):
    _, cache = local
    named = [config_from_text(n) for n in ("paper", "recommended", "jackknife")]
    report = run_sweep(scenario, bands=[10], feature_sets=["paper"], rules=["paper"],
                       presets=["novice"], seeds=[0], workers=1, cache=cache,
                       named=named)  # fmt: skip
    labels = sorted(r["label"] for r in report["table"])
    assert labels == ["jackknife", "paper", "recommended"]  # the grid's cell is the paper's
    jk = next(r for r in report["table"] if r["label"] == "jackknife")
    assert jk["extra"]["max_examples"] == 1 and jk["features"] == "jackknife"
    lines = verdicts(report)
    assert len(lines) == 2 and all(("does not lose" in x) != ("LOSES" in x) for x in lines)
    assert "| recommended |" in format_table(report)


def test_a_local_ray_instance_gives_the_same_table(scenario, local):
    report, cache = local
    on_ray = run_sweep(scenario, ray="local", cache=cache, **GRID)

    def strip(rows):
        return [{k: v for k, v in r.items() if k != "seconds"} for r in rows]

    assert strip(on_ray["table"]) == strip(report["table"])


def test_a_ray_cluster_of_two_nodes_runs_the_same_sweep(scenario):
    """``gesturebot bench-ray``'s measurement: a cluster of 1 node, then of 2 (each its own
    raylet and object store), runs the same cell over the same users and records every act
    on both sizes."""
    from gesturebot.experiments.sweep import ray_node_scaling

    rep = ray_node_scaling(scenario, users=1, nodes=(2, 1))
    assert rep["nodes"] == [1, 2] and rep["alive"] == [1, 2]
    assert rep["acts"][0] == rep["acts"][1] > 0
    assert all(t > 0 for t in rep["seconds"]) and rep["speedup"][0] == 1.0
    with pytest.raises(ValueError, match="nodes"):
        ray_node_scaling(scenario, users=1, nodes=(0,))


def test_recorded_sessions_replay_from_the_cache_and_a_damaged_file_is_recorded_again(
    scenario, local
):
    _, cache = local
    files = sorted(cache.glob("*.npz"))
    assert len(files) == 2  # one per user
    pop = population_scenario(scenario, "novice", 0)
    fresh = record_session(pop, 1)
    cached = record_session(pop, 1, cache)
    assert sorted(cache.glob("*.npz")) == files  # read back, not recorded again
    assert fresh.acts == cached.acts
    np.testing.assert_array_equal(fresh.ticks, cached.ticks)
    np.testing.assert_array_equal(fresh.tick_frames, cached.tick_frames)
    np.testing.assert_array_equal(fresh.mine, cached.mine)
    for a, b in zip(fresh.frames, cached.frames, strict=True):
        assert a.stamp == b.stamp and a.user_id == b.user_id
        np.testing.assert_array_equal(a.positions, b.positions)
        np.testing.assert_array_equal(a.confidence, b.confidence)
    target = next(f for f in files if "-u1-" in f.name)
    target.write_bytes(b"not a zip file")
    with pytest.raises(ValueError, match="not a recorded session"):
        load_session(target)
    again = record_session(pop, 1, cache)
    assert again.acts == fresh.acts
    assert target.stat().st_size > 1000  # replaced by a good recording


def test_a_session_replayed_with_its_own_recogniser_gives_the_studys_outcomes_act_for_act(
    scenario,
):
    from gesturebot.experiments.session import run_user
    from gesturebot.sim.users import Population

    pop = population_scenario(scenario, "novice", 0)
    take = record_session(pop, 0)
    study = run_user(pop, Population("novice", 0).draw(1)[0], 0)
    replayed = [r for r in replay_session(pop, take) if r["kind"] != "teach"]
    assert [r["outcome"] for r in replayed] == [c.outcome for c in study["commands"]]
    assert [r["label"] for r in replayed] == [c.label for c in study["commands"]]
    for r, c in zip(replayed, study["commands"], strict=True):
        assert (r["cost"] is None) == (c.cost is None)
        if c.cost is not None:
            assert r["cost"] == pytest.approx(c.cost, rel=1e-9)
    # the scripted cut is a different measurement: it never sees the pose detectors, so it
    # is cut on the performed segment — the same acts, in the same order
    scripted = scripted_session(pop, take)
    assert [(r["kind"], r["gesture"]) for r in scripted] == [
        (r["kind"], r["gesture"]) for r in replay_session(pop, take)
    ]


def test_the_sweeps_cell_at_another_recogniser_agrees_with_gesturebot_run(tmp_path):
    """The acceptance line on a reduced scenario: the sessions are recorded with the
    paper's recogniser (the scenario's), the cells at two others (the recommended one, and
    body-frame velocity features with the calibrated rule) are compared with the
    closed-loop study run with each."""
    path = tmp_path / "agree.yaml"
    path.write_text("""
name: agree
seed: 2
users: {preset: novice, count: 3}
world: {behaviours: false, render: false}
protocol:
  teach: [move_right, swipe_left, wave, swipe_up]
  commands_each: 3
  everyday: [small_circle, scratch_head, check_watch]
  everyday_each: 3
  everyday_armed: true
""")
    sc = load_scenario(path)
    # another recogniser than the recording's (the paper's): RECOMMENDED learns otherwise,
    # and the body-frame velocity features with the calibrated rule see other features
    others = [("recommended", dict(RECOMMENDED)),
              ("calibrated", {"band": 10, "features": "body_velocity", "rule": "calibrated",
                              "rule_params": {"factor": 1.0, "ratio": 0.9}})]  # fmt: skip
    named = [(label, Recognizer(**settings).settings()) for label, settings in others]
    report = run_sweep(sc, bands=[10], feature_sets=["paper"], rules=["paper"],
                       presets=["novice"], seeds=[2], workers=2, named=named)  # fmt: skip
    assert {r["label"] for r in report["table"]} == {"", "recommended", "calibrated"}
    for label, settings in others:
        _agrees(path, next(r for r in report["table"] if r["label"] == label), settings)


def _agrees(path, row, settings):
    from gesturebot.experiments.study import run_study

    overrides = [f"recognizer.{k}={json.dumps(v) if isinstance(v, dict) else v}"
                 for k, v in settings.items()]  # fmt: skip
    chosen = load_scenario(path, overrides=overrides)
    study = run_study(chosen, workers=2)
    commands = [c for c in study.commands if c.expected is not None]
    tp = sum(c.outcome == "tp" for c in commands)
    fp = sum(c.outcome == "fp" for c in commands)
    assert row["commands"] == len(commands) == 3 * 4 * 3
    assert abs(row["tp_rate"] - tp / len(commands)) <= 0.01
    assert row["fp"] == fp


def test_the_sweeps_rule_syntax_is_the_robots():
    """One parser (``gesturebot.recognition.configs``, tested in test_robot_settings.py):
    a rule swept is written as the robot's ``--rule`` takes it."""
    from gesturebot.recognition.configs import parse_rule as robots

    for text in ("margin:ratio=0.9,bound=1", "paper", "calibrated:factor=1,ratio=0.9"):
        assert parse_rule(text) == robots(text)
    with pytest.raises(ValueError, match="not a number"):
        parse_rule("margin:ratio=x")


def test_bad_grids_are_refused_before_anything_is_recorded(scenario):
    with pytest.raises(ValueError, match="unknown cut 'segments'"):
        run_sweep(scenario, cuts=["segments"], **GRID)
    with pytest.raises(ValueError, match="unknown preset 'experts'"):
        run_sweep(scenario, **{**GRID, "presets": ["experts"]})


def test_the_command_writes_the_table_and_the_figures(scenario, tmp_path, capsys):
    from gesturebot.cli import main

    out = tmp_path / "out"
    code = main(["sweep", scenario.path, "--features", "body,paper", "--rule", "paper",
                 "--cut", "detectors,scripted", "--learn-below", "none,0.7",
                 "--workers", "1", "--users", "1", "--out", str(out), "--no-named"])  # fmt: skip
    assert code == 0
    printed = capsys.readouterr().out
    assert "best: R=10 " in printed
    # the paper's method is named beside the best, in the output and in the file
    assert "the paper's method: R=10 paper paper (novice)" in printed
    assert "the paper's method: R=10 paper paper" in (out / "sweep.md").read_text()
    report = json.loads((out / "sweep.json").read_text())
    assert len(report["table"]) == 2 * 2 * 2  # features × learning guards × cuts
    cuts = [r["cut"] for r in report["table"]]
    # the robot's cut ranks first, the diagnostic after it; the best is never a diagnostic
    assert cuts == ["detectors"] * 4 + ["scripted"] * 4
    best = next(line for line in printed.splitlines() if line.startswith("best:"))
    assert "scripted" not in best
    assert "| scripted |" in (out / "sweep.md").read_text()
    assert report["table"][0]["commands"] == 3 and os.path.exists(out / "sweep.md")


@pytest.mark.parametrize("flags, message", [
    (["--seeds", "0,-1"], "--seeds: integers ≥ 0 such as 0,1, got '0,-1'"),
    (["--seeds", "1,1"], "--seeds: 1, 1 names one twice"),
    (["--preset", "novice,bogus"], "--preset: unknown preset 'bogus'"),
])  # fmt: skip
def test_the_sweep_refuses_the_populations_evaluate_refuses(tmp_path, flags, message):
    from gesturebot.cli import main

    with pytest.raises(SystemExit) as err:
        main(["sweep", "scenarios/paper_study.yaml", *flags, "--out", str(tmp_path / "out")])
    assert str(err.value).startswith(f"gesturebot sweep: {message}")
    assert not (tmp_path / "out").exists()
