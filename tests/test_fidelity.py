"""The simulated body tracker against real sensors: the default tracker (fitted to real
Kinect v2 takes; with ``tracker.errors: kinect_v2``, its failures) gives the joint statistics of
the real Kinect v2 takes (docs/real.md), measured by the same code
(:mod:`gesturebot.experiments.sensorstats`).

The real figures are constants here, so that the test needs no recording; recompute them
from the dev set with::

    gesturebot evaluate ../shared/realdata/kinect-v2-takes --protocol one-shot --out runs/real-1

(the report's last table, "The tracker's joints"; or
``take_statistics(load_takes(folder)[0])`` in Python).
"""

from __future__ import annotations

import pytest

pytest.importorskip("pybullet")

from gesturebot.experiments.evaluate import simulated_takes
from gesturebot.experiments.scenario import load_scenario
from gesturebot.experiments.sensorstats import take_statistics

#: The dev set's statistics (5 people, 425 takes): residual RMS (mm) in still frames and
#: over all frames, and the lag-1 autocorrelation, per group of joints.
REAL = {
    "torso": (0.439, 1.784, 0.263),
    "elbows": (0.623, 8.778, 0.093),
    "hands": (0.939, 13.584, 0.185),
    "feet": (0.726, 10.706, -0.081),
}
#: One person's longest take of a gesture over their shortest: median, largest.
REAL_DURATIONS = (1.223, 1.831)

#: The dev set's stream (drawn order, seed 0, without learning: every configuration
#: keeps what it was taught), true positives and commands taken for another, % of 340:
#: ``gesturebot evaluate ../shared/realdata/kinect-v2-takes --order drawn --protocol stream``
REAL_STREAM = {"paper": (87.9, 12.1), "recommended": (99.7, 0.3), "jackknife": (99.7, 0.3)}

#: whole_body.yaml's sixteen gestures, by experts at the real people's distance
SCENARIO = """
name: fidelity
seed: 0
users: {preset: expert, count: 3, distance: 2.8}
world: {behaviours: false, render: false}
tracker: {errors: kinect_v2}
protocol:
  teach: [kick, kick_left, punch, punch_left, spinkick, jump, spin, dance, duck, side_step,
          jumping_jacks, two_handed_push, punch_combo, march, front_kick, front_kick_left]
  commands_each: 4
"""


@pytest.fixture(scope="module")
def takes(tmp_path_factory):
    path = tmp_path_factory.mktemp("fidelity") / "fidelity.yaml"
    path.write_text(SCENARIO)
    return simulated_takes(load_scenario(path), ["expert"], [0])


@pytest.fixture(scope="module")
def simulated(takes):
    return take_statistics(takes)


def test_the_fitted_tracker_moves_its_joints_as_a_real_kinect_v2_does(simulated):
    """Every residual RMS within 30 % of the real one, every lag-1 autocorrelation within
    0.15: still joints to half a millimetre, moving hands to about 14 mm."""
    for group, (still, every, lag) in REAL.items():
        got = simulated["joints"][group]
        assert got["still_rms_mm"] == pytest.approx(still, rel=0.3), (group, got)
        assert got["all_rms_mm"] == pytest.approx(every, rel=0.3), (group, got)
        assert got["lag1"] == pytest.approx(lag, abs=0.15), (group, got)


def test_the_simulated_people_vary_their_takes_as_real_people_do(simulated):
    """One person's longest take of a gesture over their shortest, median and largest,
    within 30 % of the real ones; the person stands where the real ones stood."""
    d = simulated["durations"]
    assert d["median"] == pytest.approx(REAL_DURATIONS[0], rel=0.3), d
    assert d["max"] == pytest.approx(REAL_DURATIONS[1], rel=0.3), d
    assert 2.6 <= simulated["torso_distance_m"]["median"] <= 3.1


@pytest.mark.parametrize("name", list(REAL_STREAM))
def test_the_simulated_experts_are_as_hard_as_the_real_people_for_each_configuration(takes, name):
    """On the stream without learning (drawn order), each configuration's true positives
    and commands taken for another are within 3 points of its figures on the dev set: the
    paper's method, which sees only the hands, takes real and simulated kicks that differ
    in the legs alone for one another; ``recommended`` and the peer do not."""
    from gesturebot.experiments.evaluate import Config, run_protocol, summarise
    from gesturebot.recognition import configuration

    trials = run_protocol("stream", Config(name, configuration(name)), takes, 0, False, {}, "drawn")
    s = summarise(trials)
    tp, wrong = REAL_STREAM[name]
    assert s["commands"] == 3 * 16 * 4
    assert abs(100 * s["tp_rate"] - tp) <= 3.0, (name, s["tp"], s["fp"])
    assert abs(100 * s["fp_rate"] - wrong) <= 3.0, (name, s["tp"], s["fp"])


def test_the_joint_noise_is_checked_and_its_scale_is_exact():
    """The cascade's σ is the long run's; a JointNoise with a value per group too few, a
    negative σ or a smoothness outside (0, 1] is refused with the field's name."""
    import numpy as np

    from gesturebot.sim import JointNoise
    from gesturebot.sim.tracker import _cascade_std

    rng = np.random.default_rng(0)
    gain = np.array([0.45, 0.9, 1.0])
    e = rng.standard_normal((100_000, 3))
    u = np.zeros(3)
    z = np.zeros(3)
    out = np.empty_like(e)
    for k in range(len(e)):
        u += gain * (e[k] - u)
        z += gain * (u - z)
        out[k] = z
    assert np.allclose(out[1000:].std(axis=0), _cascade_std(gain), rtol=0.02)
    assert JointNoise().per_joint("still").shape == (15,)
    for bad in (
        {"still": (1.0,)},
        {"body": (1.0, 1.0, -1.0, 1.0, 1.0)},
        {"smoothness": (0.0, 1.0, 1.0, 1.0, 1.0)},
        {"reference_m": 0.0},
    ):
        name = next(iter(bad))
        with pytest.raises(ValueError, match=f"JointNoise.{name}"):
            JointNoise(**bad)
