"""Movement, threshold and normalised cost (paper §III, eqs. 3–5)."""

from __future__ import annotations

import numpy as np

from ._validate import as_sequence, finite_float

__all__ = ["PAPER_OFFSET", "PAPER_SLOPE", "movement", "normalised_cost", "threshold"]

#: Slope of the paper's threshold line (eq. 3), per unit of movement. The paper fitted it
#: to hand positions in metres sampled at 10 Hz; other units or rates need other values.
PAPER_SLOPE = 0.47
#: Offset of the paper's threshold line (eq. 3), in the units of the DTW distance (metres).
PAPER_OFFSET = 11.0


def movement(x: np.typing.ArrayLike) -> float:
    """How far the sequence moves: Σ_{n≥2} Σ_d |X[n, d] − X[n−1, d]| (paper eq. 4).

    ``x`` has shape (N, D) (or (N,) for D = 1), in the units of the features (metres
    for the paper's hand positions). A single frame has no movement (0.0).
    """
    arr = as_sequence(x, "x", allow_1d=True)
    return float(np.abs(np.diff(arr, axis=0)).sum())


def threshold(
    x: np.typing.ArrayLike, slope: float = PAPER_SLOPE, offset: float = PAPER_OFFSET
) -> float:
    """The template's acceptance threshold: ``slope · movement(x) + offset`` (paper eq. 3).

    ``x`` is the template, shape (N, D). The result is in the units of the DTW distance.
    ``slope`` must be ≥ 0 and ``offset`` > 0 so that every threshold is positive and the
    normalised cost J of eq. 5 is defined.
    """
    slope = finite_float(slope, "slope", minimum=0.0)
    offset = finite_float(offset, "offset", minimum=0.0, strict=True)
    return slope * movement(x) + offset


def normalised_cost(distance: float, template_threshold: float) -> float:
    """J = distance / threshold (paper eq. 5): below 1 means within the threshold."""
    if not template_threshold > 0:
        raise ValueError(f"threshold must be > 0, got {template_threshold!r}")
    return float(distance) / float(template_threshold)
