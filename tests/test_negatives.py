"""Honest negatives: bystanders who raise the attention pose and gesture, alone or at the
same time as the user, are counted in the one false-positive column of every report."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gesturebot.experiments.report import report_dict, report_markdown
from gesturebot.experiments.results import StudyResult
from gesturebot.experiments.scenario import ScenarioError, load_scenario
from gesturebot.experiments.session import run_user
from gesturebot.sim.users import Population

SCENARIO = """
name: negatives
seed: 3
world: {{render: false}}
users: {{preset: ideal, count: 1}}
protocol:
  teach: [rotate_in_circle, move_right]
  commands_each: 2
  everyday: [scratch_head]
  everyday_each: 1
  everyday_armed: true
bystanders:
  {{count: 1, distance: 3.6, acts: 3, gestures: [rotate_in_circle], with_user: {with_user}}}
"""


def _session(with_user: bool) -> tuple[dict, StudyResult]:
    sc = load_scenario("negatives.yaml", text=SCENARIO.format(with_user=str(with_user).lower()))
    user = Population("ideal", sc.seed).draw(1)[0]
    out = run_user(sc, user, 0)
    result = StudyResult(sc.name, sc.seed, 1, commands=out["commands"])
    return out, result


@pytest.fixture(scope="module")
def alone():
    return _session(False)


def test_a_bystanders_command_is_a_negative_and_counted_when_the_robot_runs_it(alone):
    _, result = alone
    theirs = [c for c in result.commands if c.bystander]
    assert len(theirs) == 3 and all(c.expected is None for c in theirs)
    assert all(c.gesture == "rotate_in_circle" for c in theirs)
    # a bystander's costs are not the user's Table II
    assert result.table_ii(["rotate_in_circle"])[0, 0] == pytest.approx(
        np.mean(
            [
                c.costs["rotate_in_circle"]
                for c in result.commands
                if c.expected == "rotate_in_circle" and "rotate_in_circle" in c.costs
            ]
        )
    )
    # the paper's robot serves whoever raises the attention pose: a bystander performing a
    # taught gesture is served (and that is a behaviour nobody asked for)
    assert any(c.outcome == "fp" and c.label == "rotate_in_circle" for c in theirs)
    neg = result.negatives()
    assert neg["bystander"] == 3 and neg["everyday"] == 1
    assert neg["false_positives"] == sum(c.outcome == "fp" for c in result.commands)
    assert neg["false_positives"] >= neg["bystander_accepted"] >= 1
    # the user's own commands are still scored as theirs
    mine = [c for c in result.commands if c.expected is not None]
    assert len(mine) == 4 and all(c.outcome == "tp" for c in mine)


def test_the_report_has_one_false_positive_column_with_the_negatives_in_it(alone):
    _, result = alone
    rep = report_dict(result, ["rotate_in_circle", "move_right"])
    json.dumps(rep)  # plain values
    assert rep["negatives"]["false_positives"] == result.negatives()["false_positives"]
    md = report_markdown(rep)
    assert "false positives, negatives included" in md
    assert f"**{rep['negatives']['false_positives']}**" in md
    assert rep["per_user"]["1"]["fp_all"] == rep["negatives"]["false_positives"]
    assert rep["per_user"]["1"]["negatives"] == 4


def test_a_second_person_gesturing_with_the_user_is_kept_apart_from_the_users_command():
    _, result = _session(True)
    theirs = [c for c in result.commands if c.bystander]
    mine = [c for c in result.commands if c.expected is not None]
    assert len(theirs) == 3 and len(mine) == 4
    # each act is scored on its own person's events: the base serves one person at a
    # time, so of a command and the bystander's made with it at most one is served, and a
    # behaviour run for the bystander is never the user's answer
    by_index = {c.index: c for c in theirs}
    assert set(by_index) <= {c.index for c in mine}
    for c in mine:
        if c.index in by_index:
            served = (c.outcome == "tp") + (by_index[c.index].outcome == "fp")
            assert served <= 1, (c, by_index[c.index])
    assert result.negatives()["bystander"] == 3


def test_bystander_acts_are_checked():
    bad = SCENARIO.format(with_user="false").replace("gestures: [rotate_in_circle]",
                                                     "gestures: [no_such]")  # fmt: skip
    with pytest.raises(ScenarioError, match=r"bystanders\.gestures"):
        load_scenario("bad.yaml", text=bad)
    lonely = SCENARIO.format(with_user="false").replace("count: 1, distance", "count: 0, distance")
    with pytest.raises(ScenarioError, match="needs a bystander"):
        load_scenario("bad.yaml", text=lonely)


@pytest.mark.parametrize("with_user", [False, True])
def test_a_sweeps_replay_scores_bystanders_as_the_study_does(with_user):
    from gesturebot.experiments.sweep import Variant, evaluate
    from gesturebot.experiments.takesets import population_scenario, record_session, replay_session

    sc = load_scenario("negatives.yaml", text=SCENARIO.format(with_user=str(with_user).lower()))
    pop = population_scenario(sc, "ideal", sc.seed)
    take = record_session(pop, 0)
    study = run_user(pop, Population("ideal", sc.seed).draw(1)[0], 0)["commands"]
    replayed = [r for r in replay_session(pop, take) if r["kind"] != "teach"]
    assert [(r["kind"] == "bystander", r["outcome"], r["label"]) for r in replayed] == [
        (c.bystander, c.outcome, c.label) for c in study
    ]
    assert sum(a.bystander for a in take.acts) == 3
    row = evaluate(pop, take, Variant(10, "paper", "paper", (), "ideal", sc.seed))
    assert row["negatives"] == 4  # the everyday motion and the bystanders' three
    assert row["negatives_fp"] == sum(c.outcome == "fp" for c in study if c.expected is None)
