"""``gesturebot sweep``: a grid of recogniser variants over a scenario's recorded users.

A small grid runs on the local process pool and on a local Ray instance (Ray is in the
test extra, so CI runs it for real); both must give the same table, the table must add up,
and recorded takes must replay from the cache exactly.
"""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from gesturebot.experiments.scenario import load_scenario
from gesturebot.experiments.sweep import format_table, parse_rule, run_sweep
from gesturebot.experiments.takesets import record_takes

SCENARIO = """
name: tiny
users: {preset: novice, count: 2}
world: {behaviours: false}
protocol:
  teach: [move_right, move_left, wave]
  commands_each: 1
  everyday: [scratch_head, small_circle]
  everyday_each: 1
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
        assert row["negatives"] == 2 * 2 * 1
    keys = [(r["fp"], -r["tp_rate"], r["negatives_fp_rate"]) for r in table]
    assert keys == sorted(keys)
    text = format_table(report)
    assert text.count("\n") == 1 + len(table) and "| 1 |" in text


def test_a_local_ray_instance_gives_the_same_table(scenario, local):
    report, cache = local
    on_ray = run_sweep(scenario, ray="local", cache=cache, **GRID)

    def strip(rows):
        return [{k: v for k, v in r.items() if k != "seconds"} for r in rows]

    assert strip(on_ray["table"]) == strip(report["table"])


def test_recorded_takes_replay_from_the_cache_and_a_damaged_file_is_recorded_again(scenario, local):
    _, cache = local
    files = sorted(cache.glob("*.npz"))
    assert len(files) == 2  # one per user
    args = ("novice", 0, 2, ["move_right", "move_left", "wave"], 1,
            ["scratch_head", "small_circle"], 1)  # fmt: skip
    at = scenario["users"]["distance"]  # the sweep records where the scenario's users stand
    fresh = record_takes(*args, user=1, distance=at)
    cached = record_takes(*args, cache=cache, user=1, distance=at)
    assert sorted(cache.glob("*.npz")) == files  # read back, not recorded again
    assert fresh.takes.keys() == cached.takes.keys()
    for key in fresh.takes:
        for a, b in zip(fresh.takes[key], cached.takes[key], strict=True):
            assert a.segment == b.segment and a.label == b.label
            x, y = a.arrays(), b.arrays()
            assert all(np.array_equal(x[k], y[k]) for k in x)
    target = next(f for f in files if "-u1-" in f.name)
    target.write_bytes(b"not a zip file")
    again = record_takes(*args, cache=cache, user=1, distance=at)
    assert again.takes.keys() == fresh.takes.keys()
    assert target.stat().st_size > 1000  # replaced by a good recording


def test_rules_with_parameters_parse_and_bad_ones_are_refused():
    assert parse_rule("margin:ratio=0.9,bound=1") == ("margin", {"ratio": 0.9, "bound": 1.0})
    assert parse_rule("paper") == ("paper", {})
    bad_rules = (("nonsense", "unknown acceptance rule"), ("margin:ratio", "key=value"),
                 ("margin:ratio=x", "not a number"), ("margin:ratio=3", "ratio"))  # fmt: skip
    for bad, message in bad_rules:
        with pytest.raises((KeyError, ValueError), match=message):
            parse_rule(bad)


def test_the_command_writes_the_table_and_the_figures(scenario, tmp_path, capsys):
    from gesturebot.cli import main

    out = tmp_path / "out"
    code = main(["sweep", scenario.path, "--features", "body,paper", "--rule", "paper",
                 "--workers", "1", "--users", "1", "--out", str(out)])  # fmt: skip
    assert code == 0
    printed = capsys.readouterr().out
    assert "best: R=10 " in printed
    # the paper's method is named beside the best, in the output and in the file
    assert "the paper's method: R=10 paper paper (novice)" in printed
    assert "the paper's method: R=10 paper paper" in (out / "sweep.md").read_text()
    report = json.loads((out / "sweep.json").read_text())
    assert report["table"][0]["commands"] == 3 and os.path.exists(out / "sweep.md")
