"""Movement, threshold and J against the paper's eqs. 3–5, computed by hand."""

from __future__ import annotations

import numpy as np
import pytest

from gesturebot.recognition import (
    PAPER_OFFSET,
    PAPER_SLOPE,
    Recognizer,
    dtw_distance,
    movement,
    normalised_cost,
    threshold,
)


def test_movement_is_the_sum_of_absolute_steps_over_frames_and_dimensions():
    x = np.array([[0.0, 0.0], [0.1, -0.2], [0.4, -0.2], [0.4, 0.3]])
    # |0.1| + |-0.2| + |0.3| + |0| + |0| + |0.5| = 1.1
    assert movement(x) == pytest.approx(1.1, abs=1e-15)
    assert movement(np.zeros((10, 6))) == 0.0


def test_threshold_is_0_47_movement_plus_11():
    x = np.array([[0.0, 0.0], [0.1, -0.2], [0.4, -0.2], [0.4, 0.3]])
    assert (PAPER_SLOPE, PAPER_OFFSET) == (0.47, 11.0)
    assert threshold(x) == pytest.approx(0.47 * 1.1 + 11.0, abs=1e-15)
    assert threshold(x, slope=1.0, offset=2.0) == pytest.approx(3.1, abs=1e-15)
    for slope, offset in ((-0.1, 11.0), (0.47, 0.0), (0.47, float("nan"))):
        with pytest.raises(ValueError):
            threshold(x, slope=slope, offset=offset)


def test_cost_j_is_distance_over_the_templates_threshold():
    template = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])  # movement 2
    query = np.array([[0.0, 0.0, 0.0], [1.0, 3.0, 0.0], [2.0, 0.0, 0.0]])
    # DTW: the middle frames are 3 apart; the diagonal path costs 0 + 3 + 0 = 3,
    # and any detour visits (1, 0) or (1, 2) whose costs are sqrt(10) > 3.
    assert dtw_distance(query, template) == pytest.approx(3.0)
    assert threshold(template) == pytest.approx(0.47 * 2 + 11)
    expected_j = 3.0 / (0.47 * 2 + 11)
    assert normalised_cost(3.0, threshold(template)) == pytest.approx(expected_j)
    rec = Recognizer(band=None)
    rec.teach("line", template)
    result = rec.classify(query)
    assert result.cost == pytest.approx(expected_j, rel=1e-12)
    assert result.distance == pytest.approx(3.0, rel=1e-12)
    assert result.threshold == pytest.approx(11.94, rel=1e-12)
    assert result.accepted and result.label == "line"  # 0.251 < 1


def test_the_threshold_is_the_templates_not_the_inputs():
    still = np.zeros((5, 1))
    moving = np.array([[0.0], [10.0], [20.0], [10.0], [0.0]])  # movement 40
    rec = Recognizer(band=None, slope=0.5, offset=1.0)
    rec.teach("moving", moving)
    r = rec.classify(still)
    # DTW(still, moving) = 0 + 10 + 20 + 10 + 0 = 40 on the diagonal; threshold 0.5*40+1 = 21
    assert r.distance == pytest.approx(40.0)
    assert r.threshold == pytest.approx(21.0)
    assert r.cost == pytest.approx(40.0 / 21.0)
    assert not r.accepted and r.label is None and r.candidate == "moving"


def test_normalised_cost_refuses_a_non_positive_threshold():
    with pytest.raises(ValueError):
        normalised_cost(1.0, 0.0)
