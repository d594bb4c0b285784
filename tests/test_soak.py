"""The soak run: a stretch of simulated use through InteractionLoop, with the library on disk.

The full run (24 simulated hours, ``gesturebot soak``) is a command whose figures are in
docs/reliability.md; here a half hour checks what it promises: no unexpected event, a
sound library whose size the history cap bounds, and an exact replay from the seed.
"""

from __future__ import annotations

import sqlite3

import numpy as np
import pytest

from gesturebot.experiments.soak import SoakConfig, build_pool, run_soak, variant

CFG = SoakConfig(hours=0.5, users=2, takes=1, gap=8.0, max_history=1, seed=3)


@pytest.fixture(scope="module")
def pool():
    return build_pool(CFG)


def test_half_an_hour_of_use_has_no_unexpected_event_and_a_bounded_sound_library(pool, tmp_path):
    path = tmp_path / "soak.gbl"
    r = run_soak(CFG, library=path, pool=pool)
    assert r["unexpected"] == [] and r["library_check"] == []
    assert r["events"].get("error", 0) == 0
    assert r["visits"] >= 40 and r["taught_commands"] >= 25
    # the owner's own gestures and their colleague's, one demonstration each: most run
    assert r["true_positives"] >= 0.6 * r["taught_commands"]
    # learning filled every gesture; the history cap (1 per gesture) held in memory and file
    assert r["library_examples"] <= 4 * 5
    assert r["library_history"] <= 4 * 1
    learned = r["events"]["recognised"]
    assert learned > 4 * 5  # so without the cap there would be more history than this
    db = sqlite3.connect(path)
    try:
        rows = db.execute("SELECT COUNT(*) FROM examples").fetchone()[0]
        history = db.execute(
            "SELECT COUNT(*) FROM examples WHERE set_aside_by IS NOT NULL"
        ).fetchone()[0]
    finally:
        db.close()
    assert rows == r["library_examples"] + r["library_history"] and history <= 4


def test_a_soak_replays_exactly_from_its_seed(pool, tmp_path):
    a = run_soak(CFG, library=tmp_path / "a.gbl", pool=pool)
    b = run_soak(CFG, library=tmp_path / "b.gbl", pool=pool)
    keys = ("visits", "true_positives", "false_positives", "false_negatives", "events",
            "library_examples", "library_history", "frames", "loop_steps")  # fmt: skip
    assert {k: a[k] for k in keys} == {k: b[k] for k in keys}


def test_a_soak_refuses_a_library_that_already_holds_gestures(pool, tmp_path):
    from gesturebot.recognition import Recognizer

    path = tmp_path / "used.gbl"
    with Recognizer.open(path, max_history=CFG.max_history) as rec:
        rec.teach("wave", np.cumsum(np.full((20, 6), 0.01), axis=0))
    with pytest.raises(ValueError, match="already holds gestures"):
        run_soak(CFG, library=path, pool=pool)


def test_a_variant_is_the_take_at_another_tempo_resampled_to_30_hz(pool):
    teach, _ = pool
    take = teach["move_right"][0]
    rng = np.random.default_rng(0)
    for _ in range(20):
        v = variant(take, rng, start=100.0, user_id=7)
        stamps = np.array([f.stamp for f in v])
        assert stamps[0] == 100.0 and np.allclose(np.diff(stamps), 1 / 30)
        ratio = (stamps[-1] - stamps[0]) / (take[-1].stamp - take[0].stamp)
        assert 0.85 - 0.02 <= ratio <= 1.15 + 0.02
        assert {f.user_id for f in v} == {7}
        assert np.all(np.isfinite(np.stack([f.positions for f in v])))


BAD = [dict(hours=0), dict(hours=float("nan")), dict(users=0), dict(gap=-1.0),
       dict(lookalike_share=0.7, everyday_share=0.5)]  # fmt: skip


@pytest.mark.parametrize("bad", BAD)
def test_bad_settings_are_refused_with_a_clear_error(bad):
    with pytest.raises(ValueError):
        SoakConfig(**bad)
