"""The paper's own numbers, in one place (Hamlet, Emami & Crane, §V): the four gestures in
the order of its tables, Table I (rates over 160 commands) and Table II (mean J, rows
executed, columns known)."""

from __future__ import annotations

import numpy as np

__all__ = ["PAPER_GESTURES", "PAPER_TABLE_I", "PAPER_TABLE_II"]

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
