"""One loop: what a simulated study measures is what the robot runs.

The simulated study (``gesturebot run``) and the ROS node's replay (``gesturebot replay``)
both step :class:`~gesturebot.interaction.loop.InteractionLoop`. Here the frames a
simulated user's session handed to the loop are written to a ROS bag, as openni_tracker
would publish them, and replayed through the node's path: the same frames give the same
events — taught, recognised, behaviours started, the re-centring turn, finished.
"""

from __future__ import annotations

import io
import json

import pytest

pytest.importorskip("pybullet")
pytest.importorskip("rosbags")

from gesturebot.experiments.scenario import load_scenario
from gesturebot.experiments.session import run_user
from gesturebot.hardware.replay import replay_bag
from gesturebot.sensing.rosbag import write_tf_bag
from gesturebot.sim.users import Population

SCENARIO = """name: one_loop
seed: 3
users: {count: 1, preset: novice}
world: {render: false}
protocol:
  teach: [move_right, rotate_in_circle]
  commands_each: 1
"""
# what must be the same, event by event
SAME = ("kind", "label", "user")


def test_the_same_frames_through_the_study_and_through_gesturebot_replay_give_the_same_events(
    tmp_path,
):
    path = tmp_path / "one_loop.yaml"
    path.write_text(SCENARIO)
    sc = load_scenario(path)
    user = Population(sc["users"]["preset"], sc.seed).draw(1)[0]
    frames: list = []
    out = run_user(sc, user, 0, record=frames)
    study = [json.loads(line) for line in io.StringIO(out["log"]) if '"kind"' in line]
    study = [e for e in study if e["kind"] != "user"]
    kinds = [e["kind"] for e in study]
    # the session did what it must for the comparison to mean something
    assert kinds.count("labelled") == 2 and kinds.count("recognised") == 2
    assert kinds.count("behaviour_started") == 2 and kinds.count("recentred") == 2
    assert [c.outcome for c in out["commands"]] == ["tp", "tp"]

    bag = tmp_path / "session.bag"
    write_tf_bag(bag, frames)
    answers = [e["label"] for e in study if e["kind"] == "labelled"]
    replayed = [json.loads(e.to_json()) for e in replay_bag(bag, answers=answers)["events"]]
    assert [tuple(e.get(k) for k in SAME) for e in replayed] == [
        tuple(e.get(k) for k in SAME) for e in study
    ]
    for a, b in zip(study, replayed, strict=True):
        if a["kind"] in ("recognised", "rejected", "recorded", "labelled", "command_started"):
            # decided on the frames alone: the same tick, the same cost
            assert b["time"] == pytest.approx(a["time"], abs=1e-6), a["kind"]
            if "cost" in a:
                assert b["cost"] == pytest.approx(a["cost"], rel=1e-6)
        elif a["kind"] == "recentred":
            # the turn is computed from the frames of the user after the behaviour; the
            # replay's base is dead-reckoned, the study's a simulated TurtleBot
            assert b["angle"] == pytest.approx(a["angle"], abs=0.05)
        else:  # behaviours end on odometry: the two bases differ a little
            assert b["time"] == pytest.approx(a["time"], abs=1.0), a["kind"]
