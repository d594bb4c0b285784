"""Shared fixtures and helpers for the test suite."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import settings

from gesturebot.synthetic import PAPER_GESTURES, UserStyle, perform

# Hypothesis runs derandomised so that every run of the suite replays exactly.
settings.register_profile("gesturebot", derandomize=True, deadline=None, print_blob=True)
settings.load_profile("gesturebot")


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture
def style() -> UserStyle:
    return UserStyle(jitter=0.015)


@pytest.fixture
def taught(rng, style):
    """A recogniser taught the paper's four gestures once each, with the rng and style."""
    from gesturebot.recognition import Recognizer

    rec = Recognizer(clock=lambda: 1000.0)
    for name in PAPER_GESTURES:
        rec.teach(name, perform(name, rng, style))
    return rec
