"""Shared fixtures and helpers for the test suite."""

from __future__ import annotations

import os

import numpy as np
import pytest
from hypothesis import settings

from gesturebot.experiments.fuzz import SEED_ENV, fuzz_seed
from gesturebot.synthetic import PAPER_GESTURES, UserStyle, perform

# Hypothesis runs derandomised so that every run of the suite replays exactly — except the
# fuzz tests (tests/test_fuzz.py), which explore from a seed drawn afresh for each run of the
# suite, printed in pytest's header; GESTUREBOT_FUZZ_SEED=N replays a run (README).
settings.register_profile("gesturebot", derandomize=True, deadline=None, print_blob=True)
settings.load_profile("gesturebot")

#: This run's fuzz seed; in the environment too, so that child processes share it.
FUZZ_SEED = fuzz_seed()
os.environ[SEED_ENV] = str(FUZZ_SEED)


def pytest_terminal_summary(terminalreporter) -> None:
    terminalreporter.write_line(f"fuzz seed: {FUZZ_SEED} ({SEED_ENV}={FUZZ_SEED} replays it)")


def pytest_report_header(config) -> str:
    return (f"fuzz seed: {FUZZ_SEED} (replay this run's fuzzing: {SEED_ENV}={FUZZ_SEED} "
            f"pytest tests/test_fuzz.py; or gesturebot fuzz --seed {FUZZ_SEED})")  # fmt: skip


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
