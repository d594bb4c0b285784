"""``gesturebot library``: a robot's memory for its owner — list, show, forget, undo, export,
import — and the library files of earlier releases.

What a user relies on: an export imported on another robot answers every ``classify``
exactly as the original; files written by the previous releases open (and upgrade on their
first write); a damaged, foreign or newer file is refused in one line naming it and is
left byte for byte as it was; nothing is forgotten or taken back without confirmation.
"""

from __future__ import annotations

import importlib.util
import json
import shutil
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from gesturebot.cli import main
from gesturebot.experiments.library_tool import demonstration_costs
from gesturebot.recognition import GestureLibrary, Recognizer, configuration
from gesturebot.recognition.library import SCHEMA_VERSION
from gesturebot.recognition.portable import (
    FORMAT_VERSION,
    PortableError,
    import_library,
)

FIXTURES = Path(__file__).parent / "fixtures"
_spec = importlib.util.spec_from_file_location("make_library", FIXTURES / "make_library.py")
make_library = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(make_library)


def _walk(rng, n, d):
    return np.cumsum(rng.normal(0.0, 0.05, (n, d)), axis=0)


def _library(path: Path, config: str, seed: int = 0) -> int:
    """A bound library of 8 gestures with learned examples and replaced ones (undo
    history): returns D."""
    settings = configuration(config)
    settings["max_examples"] = 3
    d = 48 if settings["features"] == "paper_jackknife" else 6
    rng = np.random.default_rng(seed)
    with Recognizer.open(path, **settings) as rec:
        bases = {f"g{k}": _walk(rng, int(rng.integers(20, 40)), d) for k in range(8)}
        for label, base in bases.items():
            rec.teach(label, base)
        for k in range(12):  # the first gestures fill up and replace what they learned
            label = f"g{k % 4}"
            rec.learn(label, bases[label] + rng.normal(0, 0.01, bases[label].shape), 0.3)
        assert rec.set_aside_examples()
    return d


def _answers(rec: Recognizer, inputs) -> list[tuple]:
    out = []
    for x in inputs:
        r = rec.classify(x)
        out.append((r.label, r.accepted, r.cost, r.candidate, r.nearest, r.distance,
                    r.threshold, dict(r.costs)))  # fmt: skip
    return out


@pytest.mark.parametrize("config", ["paper", "recommended"])
def test_export_then_import_answers_every_classify_as_the_original(tmp_path, config, capsys):
    src, doc, dst = tmp_path / "robot1.gbl", tmp_path / "memory.json", tmp_path / "robot2.gbl"
    d = _library(src, config)
    assert main(["library", str(src), "export", str(doc)]) == 0
    assert main(["library", str(dst), "import", str(doc)]) == 0
    assert "imported 8 gestures" in capsys.readouterr().out
    data = json.loads(doc.read_text())
    assert data["version"] == FORMAT_VERSION and data["features"] == configuration(config)[
        "features"]  # fmt: skip
    with GestureLibrary.open(src, readonly=True) as a, GestureLibrary.open(dst) as b:
        one, two = a.load(), b.load()
    assert one.settings() == two.settings()
    rng = np.random.default_rng(7)
    inputs = [e.sequence + 0.002 for g in one.gestures for e in one.examples(g)]  # accepted
    inputs += [_walk(rng, int(rng.integers(15, 45)), d) for _ in range(200 - len(inputs))]
    assert len(inputs) == 200 and any(r[1] for r in _answers(one, inputs))
    assert _answers(one, inputs) == _answers(two, inputs)
    # the undo history came along: taking back the last learned example does the same
    assert one.undo_last_learned().id == two.undo_last_learned().id
    assert {g: [e.id for e in one.examples(g)] for g in one.gestures} == {
        g: [e.id for e in two.examples(g)] for g in two.gestures}  # fmt: skip


def test_import_refuses_a_library_that_holds_gestures_and_damaged_exports(tmp_path, capsys):
    src, doc = tmp_path / "a.gbl", tmp_path / "a.json"
    _library(src, "paper")
    assert main(["library", str(src), "export", str(doc)]) == 0
    before = src.read_bytes()
    capsys.readouterr()
    assert main(["library", str(src), "import", str(doc)]) == 2
    out = capsys.readouterr().out.strip()
    assert out.count("\n") == 0 and str(src) in out and "already holds 8 gestures" in out
    assert src.read_bytes() == before
    good = json.loads(doc.read_text())
    damaged = {
        "truncated": doc.read_text()[: len(doc.read_text()) // 2],
        "newer": json.dumps({**good, "version": FORMAT_VERSION + 1}),
        "NaN frame": json.dumps({**good, "examples": [
            {**good["examples"][0], "frames": [[float("nan")] * 6]}, *good["examples"][1:]]}),
        "unknown label": json.dumps({**good, "examples": [
            {**good["examples"][0], "label": "nobody"}, *good["examples"][1:]]}),
        "ragged": json.dumps({**good, "examples": [
            {**good["examples"][0], "frames": [[0.0] * 6, [0.0] * 5]}, *good["examples"][1:]]}),
        "no settings": json.dumps({k: v for k, v in good.items() if k != "settings"}),
    }  # fmt: skip
    for name, text in damaged.items():
        bad = tmp_path / f"{name}.json"
        bad.write_text(text)
        target = tmp_path / f"{name}.gbl"
        assert main(["library", str(target), "import", str(bad)]) == 2, name
        out = capsys.readouterr().out.strip()
        assert out.startswith(f"error: {bad}") and "\n" not in out, (name, out)
        assert not target.exists(), name  # nothing created for a refused import
    with pytest.raises(PortableError, match="newer"):
        import_library({**good, "version": FORMAT_VERSION + 1})


@pytest.mark.parametrize("fixture", ["library-schema1.gbl", "library-081c4b4.gbl"])
def test_a_library_written_by_a_previous_release_opens_and_upgrades(tmp_path, fixture, capsys):
    path = tmp_path / fixture
    shutil.copy(FIXTURES / fixture, path)
    before = path.read_bytes()
    assert main(["library", str(path), "list"]) == 0
    out = capsys.readouterr().out
    assert "3 gestures, 2 learned examples" in out and "wave" in out and "push" in out
    assert path.read_bytes() == before  # reading does not upgrade
    with Recognizer.open(path) as rec:
        assert rec.gestures == make_library.GESTURES
        for k, g in enumerate(make_library.GESTURES):
            assert np.array_equal(rec.examples(g)[0].sequence, make_library.demonstration(k))
        for g, n, shift, cost in make_library.LEARNED:
            (learned,) = [e for e in rec.examples(g) if e.source == "learned"]
            seq = make_library.sequence(make_library.GESTURES.index(g), n) + shift
            assert np.array_equal(learned.sequence, seq) and learned.accepted_cost == cost
        assert rec.classify(make_library.demonstration(0) + 0.001).label == "wave"
        rec.learn("push", make_library.demonstration(2) + 0.002)  # the first write upgrades
    with sqlite3.connect(path) as db:
        assert db.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION
    with GestureLibrary.open(path, readonly=True) as lib:
        assert lib.check() == [] and len(lib.load().examples("push")) == 2


def _newer(path: Path) -> None:
    with sqlite3.connect(path) as db:
        db.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")


def _truncated(path: Path) -> None:
    path.write_bytes(path.read_bytes()[:3000])


def _bit_flipped(path: Path) -> None:
    data = bytearray(path.read_bytes())
    for k in range(len(data) // 2, len(data), 97):  # the pages of the examples' frames
        data[k] ^= 0x10
    path.write_bytes(bytes(data))


def _foreign(path: Path) -> None:
    path.write_text("not a library\n")


@pytest.mark.parametrize("damage", [_newer, _truncated, _bit_flipped, _foreign])
@pytest.mark.parametrize("action", [["list"], ["show"], ["export", "x.json"], ["undo", "--yes"],
                                    ["forget", "g1", "--yes"]])  # fmt: skip
def test_a_damaged_or_newer_file_is_refused_in_one_line_and_left_unchanged(
    tmp_path, damage, action, capsys
):
    path = tmp_path / "lib.gbl"
    _library(path, "paper")
    damage(path)
    before = path.read_bytes()
    capsys.readouterr()
    argv = [a if a != "x.json" else str(tmp_path / a) for a in action]
    assert main(["library", str(path), *argv]) == 2
    out = capsys.readouterr().out.strip()
    assert out.startswith("error: ") and str(path) in out and "\n" not in out, out
    if damage is _newer:
        assert "newer" in out
    assert path.read_bytes() == before
    assert not (tmp_path / "x.json").exists()


def test_forget_and_undo_ask_first_and_name_what_they_change(tmp_path, capsys):
    from argparse import Namespace

    from gesturebot.experiments.library_tool import main_library

    path = tmp_path / "lib.gbl"
    _library(path, "paper")
    before = path.read_bytes()
    said: list[str] = []
    no = main_library(Namespace(path=path, action="forget", label="g5", yes=False),
                      said.append, ask=lambda q: "n")  # fmt: skip
    assert no == 0 and said == ["nothing changed"] and path.read_bytes() == before
    asked: list[str] = []
    assert main_library(Namespace(path=path, action="forget", label="g5", yes=False),
                        said.append, ask=lambda q: asked.append(q) or "y") == 0  # fmt: skip
    assert "forget 'g5' and its 1 example?" in asked[0] and said[-1].startswith("forgot 'g5'")
    with GestureLibrary.open(path, readonly=True) as lib:
        rec = lib.load()
    assert "g5" not in rec.gestures
    last = max((e for g in rec.gestures for e in rec.examples(g) if e.source == "learned"),
               key=lambda e: e.id)  # fmt: skip
    assert main_library(Namespace(path=path, action="undo", yes=False), said.append,
                        ask=lambda q: asked.append(q) or "yes") == 0  # fmt: skip
    assert repr(last.label) in asked[-1] and f"example {last.id}" in said[-1]
    with GestureLibrary.open(path, readonly=True) as lib:
        assert last.id not in lib.load().held_examples()
    # an unknown label: one line naming the file and the known gestures, nothing changed
    before = path.read_bytes()
    assert main(["library", str(path), "forget", "nobody", "--yes"]) == 2
    out = capsys.readouterr().out.strip()
    assert str(path) in out and "'nobody'" in out and "g0" in out and "\n" not in out
    # without a terminal and without --yes: refused, nothing changed
    assert main(["library", str(path), "undo"]) == 2
    assert "--yes" in capsys.readouterr().out and path.read_bytes() == before


def test_show_gives_the_j_between_demonstrations_the_recogniser_computes(tmp_path, capsys):
    rng = np.random.default_rng(3)
    a = _walk(rng, 30, 6)
    path = tmp_path / "lib.gbl"
    with Recognizer.open(path) as rec:
        rec.teach("a", a)
        rec.teach("a_again", a + 0.005)  # the same gesture taught twice
        rec.teach("far", _walk(rng, 30, 6) + 2.0)
        costs = demonstration_costs(rec)
    for (x, y), j in costs.items():  # what classify says of x's demonstration against y
        only = Recognizer(exact_costs=True)
        only.teach(y, rec.examples(y)[0].sequence)
        assert j == pytest.approx(only.classify(rec.examples(x)[0].sequence).costs[y],
                                  rel=1e-12)  # fmt: skip
    assert costs[("a", "a_again")] < 1.0 < costs[("a", "far")]
    assert main(["library", str(path), "show"]) == 0
    out = capsys.readouterr().out
    assert "a / a_again" in out and "accepted as the other" in out
    closest = out.split("closest pairs")[1].splitlines()[1]
    assert "a / a_again" in closest  # the closest pair first
