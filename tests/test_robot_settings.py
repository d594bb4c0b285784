"""The recogniser's settings on the robot's command line, without ROS.

``gesturebot live`` and ``gesturebot replay`` take the same recogniser options
(gesturebot.hardware.settings): a named configuration (gesturebot.recognition.configs)
with single settings on top, parsed and validated before anything starts, and checked
against an existing library's own settings (refused, naming each difference). The node
itself under ROS is tests/test_ros1.py.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from gesturebot.cli import build_parser, main
from gesturebot.hardware.settings import (
    RECOGNIZER_OPTIONS,
    open_recognizer,
    recognizer_settings,
)
from gesturebot.recognition import (
    CONFIGURATIONS,
    DEFAULT_BAND,
    DEFAULT_MAX_EXAMPLES,
    DEFAULT_MAX_FRAMES,
    DEFAULT_MAX_HISTORY,
    DEFAULT_MIN_FRAMES,
    PAPER_OFFSET,
    PAPER_SLOPE,
    RECOMMENDED,
    Recognizer,
    SettingsMismatchError,
    check_library,
    configuration,
    parse_rule,
    resolve_settings,
)
from gesturebot.recognition.configs import SETTING_NAMES, parse_setting, setting_differences
from gesturebot.sensing.features import FEATURE_SETS


def _settings(*argv: str, command: str = "live", param=None) -> dict:
    head = ["live", "--ros"] if command == "live" else ["replay", "some.bag"]
    return recognizer_settings(build_parser().parse_args([*head, *argv]), param)


# -- named configurations -----------------------------------------------------------------


def test_the_named_configurations_are_the_papers_defaults_and_the_sweeps_choice():
    assert set(CONFIGURATIONS) == {"paper", "recommended", "jackknife"}
    assert configuration("paper") == Recognizer().settings()
    rec = configuration("recommended")
    assert rec == Recognizer(**RECOMMENDED).settings()
    # the sweep's choice since 2026-12-19: the paper's DTW and threshold, the gesture chosen
    # with Jackknife's score too, learning balanced and guarded
    assert rec == {**configuration("paper"), "features": "paper_jackknife",
                   "rule": "paper_jackknife",
                   "rule_params": {"bound": 1.0, "points": 16, "direction_band": 2},
                   "count_correction": 0.2, "learn_margin": 0.9}  # fmt: skip
    assert set(rec) == set(SETTING_NAMES) == set(Recognizer().settings())
    peer = configuration("jackknife")
    assert (peer["features"], peer["rule"], peer["max_examples"]) == ("jackknife", "jackknife", 1)


def test_a_configuration_is_a_fresh_copy_each_time():
    first = configuration("recommended")
    first["rule_params"]["bound"] = 0.1
    first["band"] = 3
    assert configuration("recommended")["rule_params"]["bound"] == 1.0
    assert configuration("recommended")["band"] == 10
    assert RECOMMENDED["band"] == 10 and "rule_params" not in RECOMMENDED


def test_an_unknown_configuration_is_refused_listing_the_known_ones():
    with pytest.raises(ValueError, match="unknown configuration 'nope'; known: paper, recommended"):
        configuration("nope")
    with pytest.raises(ValueError, match="--config: unknown configuration"):
        _settings("--config", "nope")


# -- parsing ------------------------------------------------------------------------------


def test_rules_parse_with_their_parameters_and_bad_ones_are_refused():
    expected = ("calibrated", {"factor": 1.0, "ratio": 0.9})
    assert parse_rule("calibrated:factor=1,ratio=0.9") == expected
    assert parse_rule("paper") == ("paper", {})
    bad_rules = (("nonsense", "unknown acceptance rule"), ("margin:ratio", "key=value"),
                 ("margin:ratio=x", "not a number"), ("margin:ratio=3", "ratio"))  # fmt: skip
    for bad, message in bad_rules:
        with pytest.raises((KeyError, ValueError), match=message):
            parse_rule(bad)


def test_no_recogniser_option_asks_for_nothing():
    assert _settings() == {}
    assert _settings(command="replay") == {}
    assert resolve_settings() == {}


def test_every_option_parses_to_its_setting():
    got = _settings("--band", "7", "--features", "body", "--rule", "margin:ratio=0.9",
                    "--max-examples", "3", "--learn-below", "0.7", "--max-history", "12",
                    "--min-frames", "4", "--max-frames", "50", "--slope", "0.5", "--offset",
                    "12", "--replacement", "nearest", "--storage", "float32")  # fmt: skip
    assert got == {"band": 7, "features": "body", "rule": "margin", "rule_params": {"ratio": 0.9},
                   "max_examples": 3, "learn_below": 0.7, "max_history": 12, "min_frames": 4,
                   "max_frames": 50, "slope": 0.5, "offset": 12.0, "replacement": "nearest",
                   "storage": "float32"}  # fmt: skip
    # every setting a library stores has its option
    assert {name for _, name, _, _ in RECOGNIZER_OPTIONS} - {"config"} | {"rule_params"} == set(
        SETTING_NAMES
    )


def test_none_means_no_band_no_learning_guard_and_unbounded_history():
    got = _settings("--band", "none", "--learn-below", "none", "--max-history", "None")
    assert got == {"band": None, "learn_below": None, "max_history": None}
    assert Recognizer(**got).band is None


def test_the_replay_takes_the_same_options():
    assert _settings("--config", "recommended", "--band", "none", command="replay") == {
        **configuration("recommended"), "band": None}  # fmt: skip


def test_explicit_options_override_the_named_configuration():
    got = _settings("--config", "recommended", "--band", "5", "--max-examples", "3")
    assert got == {**configuration("recommended"), "band": 5, "max_examples": 3}
    # a rule replaces the configuration's rule and its parameters: those not written are
    # the new rule's defaults, not the configuration's
    got = _settings("--config", "recommended", "--rule", "margin")
    assert (got["rule"], got["rule_params"]) == ("margin", {"bound": 1.0, "ratio": 0.8})
    assert got["count_correction"] == 0.2  # the configuration's, kept
    got = _settings("--config", "recommended", "--rule", "calibrated:factor=0.8")
    assert got["rule_params"] == {"bound": 1.0, "factor": 0.8, "ratio": 0.8}


@pytest.mark.parametrize(("argv", "message"), [
    (("--band", "x"), "--band: expected a whole number or 'none', got 'x'"),
    (("--band", "-1"), "--band: band must be a non-negative"),
    (("--band", "2.5"), "--band: expected a whole number"),
    (("--features", "nope"), "--features: unknown feature set 'nope'; known: paper"),
    (("--features", "two words"), "--features: features must be a feature-set name"),
    (("--rule", "nonsense"), "--rule: unknown acceptance rule 'nonsense'"),
    (("--rule", "margin:ratio=3"), "--rule: ratio must be in"),
    (("--rule", "margin:size=3"), "--rule: bad parameters for acceptance rule 'margin'"),
    (("--rule", "margin:ratio"), "--rule: rule parameter 'ratio' in 'margin:ratio' is not "
                                 "key=value"),
    (("--max-examples", "0"), "--max-examples: max_examples must be a whole number ≥ 1"),
    (("--learn-below", "x"), "--learn-below: expected a finite number or 'none'"),
    (("--learn-below", "0"), "--learn-below: learn_below must be > 0"),
    (("--max-history", "-1"), "--max-history: max_history must be ≥ 0"),
    (("--min-frames", "1"), "--min-frames: min_frames must be a whole number ≥ 2"),
    (("--min-frames", "10", "--max-frames", "5"), "max_frames must be a whole number ≥ 10"),
    (("--slope", "nan"), "--slope: expected a finite number"),
    (("--offset", "0"), "--offset: offset must be > 0"),
    (("--replacement", "newest"), "--replacement: unknown replacement policy 'newest'"),
    (("--storage", "float16"), "--storage: storage must be 'float64' or 'float32'"),
])  # fmt: skip
def test_bad_values_are_refused_naming_the_option(argv, message):
    with pytest.raises(ValueError) as info:
        _settings(*argv)
    assert message in str(info.value)


def test_options_not_given_are_read_from_the_adapters_parameters():
    params = {"band": 7, "rule": "margin:ratio=0.9", "learn_below": 0.7, "config": "paper",
              "features": "body_velocity"}  # fmt: skip
    asked = []

    def param(name):
        asked.append(name)
        return params.get(name)

    got = _settings("--features", "arms", param=param)
    assert got == {**configuration("paper"), "band": 7, "rule": "margin",
                   "rule_params": {"bound": 1.0, "ratio": 0.9}, "learn_below": 0.7,
                   "features": "arms"}  # fmt: skip
    assert "features" not in asked  # the flag wins over the parameter
    assert set(asked) == {name for _, name, _, _ in RECOGNIZER_OPTIONS} - {"features"}
    # a bad parameter is named as a parameter (ROS 1: ~name)
    with pytest.raises(ValueError, match=r"~max_examples: expected a whole number, got True"):
        _settings(param={"max_examples": True}.get)
    with pytest.raises(ValueError, match=r"~band: expected a whole number"):
        _settings(param={"band": 2.5}.get)
    assert _settings(param={"band": "none"}.get) == {"band": None}


def test_parse_setting_refuses_an_unknown_setting():
    with pytest.raises(ValueError, match="no recogniser setting is named 'colour'"):
        parse_setting("colour", "red")


def test_the_help_names_the_configurations_feature_sets_and_defaults():
    help_of = {flag: text for flag, _, _, text in RECOGNIZER_OPTIONS}
    assert all(name in help_of["--config"] for name in CONFIGURATIONS)
    assert all(name in help_of["--features"] for name in FEATURE_SETS)
    for flag, default in (("--band", DEFAULT_BAND), ("--max-examples", DEFAULT_MAX_EXAMPLES),
                          ("--max-history", DEFAULT_MAX_HISTORY),
                          ("--min-frames", DEFAULT_MIN_FRAMES),
                          ("--max-frames", DEFAULT_MAX_FRAMES), ("--slope", PAPER_SLOPE),
                          ("--offset", PAPER_OFFSET)):  # fmt: skip
        assert f"default {default:g}" in help_of[flag], flag


def test_building_the_parsers_imports_no_recogniser():
    code = ("import sys; from gesturebot.cli import build_parser; build_parser(); "
            "print(sorted(m for m in ('numba', 'gesturebot.recognition') "
            "if m in sys.modules))")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


# -- against a library's own settings -----------------------------------------------------


@pytest.fixture
def paper_library(tmp_path):
    path = tmp_path / "paper.gbl"
    with Recognizer.open(path) as rec:  # the paper's defaults
        rec.teach("wave", [[0.0] * 6, [0.1] * 6, [0.2] * 6])
    return path


def test_a_new_library_is_created_with_the_settings_asked_for(tmp_path):
    path = tmp_path / "new.gbl"
    assert check_library(path, configuration("recommended")) is None
    assert not path.exists()  # checking writes nothing
    with open_recognizer(path, _settings("--config", "recommended")):
        pass
    with Recognizer.open(path, readonly=True) as rec:
        assert rec.settings() == configuration("recommended")
    with open_recognizer(tmp_path / "partial.gbl", _settings("--max-examples", "3")):
        pass
    with Recognizer.open(tmp_path / "partial.gbl", readonly=True) as rec:
        assert rec.settings() == {**configuration("paper"), "max_examples": 3}


def test_a_library_opens_with_the_same_settings_or_with_none_asked(paper_library):
    for asked in ({}, configuration("paper"), _settings("--band", "10", "--rule", "paper")):
        assert check_library(paper_library, asked) == configuration("paper")
        with open_recognizer(paper_library, asked) as rec:
            assert rec.gestures == ("wave",)


def test_a_library_of_other_settings_is_refused_naming_each_difference(paper_library):
    before = paper_library.read_bytes()
    with pytest.raises(SettingsMismatchError) as info:
        open_recognizer(paper_library, _settings("--config", "recommended"))
    err = info.value
    assert isinstance(err, ValueError)
    # everything else as the paper's
    assert set(err.differences) == {"features", "rule", "rule_params", "count_correction",
                                    "learn_margin"}  # fmt: skip
    assert err.differences["count_correction"] == (0.0, 0.2)
    assert err.differences["learn_margin"] == (None, 0.9)
    text = str(err)
    assert "\n" not in text and str(paper_library) in text
    assert "count_correction: stored 0.0, asked 0.2" in text
    with pytest.raises(SettingsMismatchError) as info:
        open_recognizer(paper_library, _settings("--config", "jackknife"))
    assert set(info.value.differences) == {"features", "rule", "rule_params", "max_examples"}
    assert "rule: stored 'paper', asked 'jackknife'" in str(info.value)
    assert paper_library.read_bytes() == before  # refused before anything was written
    # a single setting is checked alone, and none means none
    with pytest.raises(SettingsMismatchError, match="band: stored 10, asked none"):
        check_library(paper_library, _settings("--band", "none"))
    with pytest.raises(SettingsMismatchError, match="max_history: stored 100, asked 5"):
        check_library(paper_library, _settings("--max-history", "5"))
    # a named configuration fixes every setting: paper's defaults are refused by a library
    # built with another cap, unless the cap is given too
    other = paper_library.with_name("capped.gbl")
    Recognizer.open(other, max_examples=3).close()
    with pytest.raises(SettingsMismatchError, match="max_examples: stored 3, asked 5"):
        check_library(other, _settings("--config", "paper"))
    assert check_library(other, _settings("--config", "paper", "--max-examples", "3"))


def test_setting_differences_compare_as_the_recogniser_normalises():
    stored = configuration("paper")
    assert setting_differences(stored, {"rule": "paper", "rule_params": {}}) == {}
    assert setting_differences(stored, {"learn_below": 0.7}) == {"learn_below": (None, 0.7)}


def test_an_empty_file_is_a_new_library_and_a_foreign_file_is_refused(tmp_path):
    from gesturebot.recognition import LibraryError

    empty = tmp_path / "empty.gbl"
    empty.touch()
    assert check_library(empty, configuration("recommended")) is None
    junk = tmp_path / "junk.gbl"
    junk.write_text("not a library")
    with pytest.raises(LibraryError, match="not a gesturebot library"):
        check_library(junk, {})


# -- replay ---------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    from gesturebot.sensing.rosbag import write_tf_bag
    from gesturebot.sim.takes import TEACH_AND_COMMAND, protocol_take

    frames = protocol_take(TEACH_AND_COMMAND("turn_back_and_forth", tail=6.0), seed=0).frames
    return write_tf_bag(tmp_path_factory.mktemp("bags") / "take.bag", frames)


def test_a_replay_without_a_library_builds_its_recogniser_with_the_options(bag, capsys):
    assert main(["replay", str(bag), "--answer", "turn_back_and_forth", "--json", "--quiet",
                 "--config", "recommended", "--max-examples", "2"]) == 0  # fmt: skip
    summary = json.loads(capsys.readouterr().out)
    assert summary["settings"] == {**configuration("recommended"), "max_examples": 2}
    assert summary["gestures"] == ["turn_back_and_forth"]  # taught with body_velocity features


def test_a_replay_from_a_library_of_other_settings_is_refused(bag, paper_library):
    before = paper_library.read_bytes()
    with pytest.raises(SystemExit) as info:
        main(["replay", str(bag), "--library", str(paper_library), "--quiet",
              "--features", "body_velocity"])  # fmt: skip
    text = str(info.value.code)
    assert text.startswith("gesturebot replay: ") and "\n" not in text
    assert "features: stored 'paper', asked 'body_velocity'" in text
    assert paper_library.read_bytes() == before
    with pytest.raises(SystemExit, match="--band: expected a whole number"):
        main(["replay", str(bag), "--band", "x"])


def test_a_replay_from_a_library_with_matching_options_runs(bag, paper_library, capsys):
    assert main(["replay", str(bag), "--library", str(paper_library), "--json", "--quiet",
                 "--config", "paper", "--answer", "turn_back_and_forth"]) == 0  # fmt: skip
    summary = json.loads(capsys.readouterr().out)
    assert summary["settings"] == configuration("paper")
    assert summary["gestures"][0] == "wave"
