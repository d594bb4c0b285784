"""The paper's own numbers, in one place (Hamlet, Emami & Crane, §V): the four gestures in
the order of its tables, Table I (rates over 160 commands) and Table II (mean J, rows
executed, columns known)."""

from __future__ import annotations

import numpy as np

__all__ = ["PAPER_FIG1", "PAPER_GESTURES", "PAPER_TABLE_I", "PAPER_TABLE_II", "fig1_series"]

PAPER_GESTURES = ("move_right", "move_left", "turn_back_and_forth", "rotate_in_circle")
PAPER_TABLE_I = {"true_positive": 0.925, "false_positive": 0.0, "false_negative": 0.075}
PAPER_TABLE_II = np.array(
    [
        [0.48, 1.31, 1.17, 1.04],
        [1.34, 0.47, 1.27, 1.73],
        [1.41, 1.48, 0.61, 1.32],
        [1.20, 1.75, 1.28, 0.58],
    ]
)

#: Fig. 1's two distances: the per-step ("Euclidean") sum and the DTW distance.
PAPER_FIG1 = {"euclidean": 24.54, "dtw": 2.00}


def fig1_series() -> tuple[np.ndarray, np.ndarray]:
    """The paper's Fig. 1: y = sin t + sin 2t and y = sin 0.75t + sin 1.5t, sampled at
    10 Hz from 0 s to 4.8 s and to 6.4 s inclusive: arrays of 49 and 65 samples (the first
    is the faster, red wave; the second the blue one, 0.75 times as fast)."""
    t1 = np.arange(49) / 10.0
    t2 = np.arange(65) / 10.0
    return np.sin(t1) + np.sin(2 * t1), np.sin(0.75 * t2) + np.sin(1.5 * t2)
