"""Shared fixtures and helpers for the test suite."""

from __future__ import annotations

import os

import numpy as np
import pytest
from hypothesis import settings

from gesturebot.experiments.fuzz import SEED_ENV, fuzz_seed
from gesturebot.synthetic import PAPER_GESTURES, UserStyle, perform
from tests.sockets import ListenWatch, loopback_only_namespace, outside_loopback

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
    _report_listening(terminalreporter)


# -- the suite listens on loopback only (tests/sockets.py, tests/test_loopback.py) ----------
# A watch samples, every 0.5 s of the whole run, the sockets that this process and
# everything it starts listen on; any outside 127.0.0.0/8 and ::1 fails the run, naming
# the test during which it was first seen. Cyclone DDS's wildcard receive sockets (it binds
# them so whatever its configuration) do not fail it: in a network namespace whose one
# interface is loopback (./run tests runs the suite in one) they reach nothing else, and
# elsewhere they are listed as a note.
_CURRENT = {"test": "(collection)"}
_SUITE_WATCH: ListenWatch | None = None


def pytest_sessionstart(session) -> None:
    global _SUITE_WATCH
    _SUITE_WATCH = ListenWatch(period=0.5, label=lambda: _CURRENT["test"]).__enter__()


def pytest_runtest_setup(item) -> None:
    _CURRENT["test"] = item.nodeid


def _outside() -> tuple[list[str], list[str]]:
    """(what fails the run, what is only noted), each line naming its first test."""
    if _SUITE_WATCH is None:
        return [], []
    watch = _SUITE_WATCH
    fail = outside_loopback(watch.seen, allow_dds_wildcard=True)
    noted = (
        [] if loopback_only_namespace() else sorted(set(outside_loopback(watch.seen)) - set(fail))
    )
    where = {str(s): t for s, t in watch.first.items()}
    return (
        [f"{x}, first seen in {where.get(x, '?')}" for x in fail],
        [f"{x}, first seen in {where.get(x, '?')}" for x in noted],
    )


def pytest_sessionfinish(session, exitstatus) -> None:
    if _SUITE_WATCH is not None:
        _SUITE_WATCH.__exit__(None, None, None)
    if _outside()[0] and session.exitstatus == 0:
        session.exitstatus = 1  # the run fails: something listened outside loopback


def _report_listening(terminalreporter) -> None:
    fail, noted = _outside()
    if fail:
        terminalreporter.section("listening outside loopback (the run fails)", red=True)
        for line in fail:
            terminalreporter.write_line(line)
    if noted:
        terminalreporter.write_line(
            "note: Cyclone DDS's receive sockets listened on the wildcard address (it binds "
            "them so whatever its configuration); ./run tests runs the suite in a "
            "loopback-only network namespace, where they reach nothing else:"
        )
        for line in noted:
            terminalreporter.write_line(f"  {line}")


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
