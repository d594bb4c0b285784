"""`gesturebot bench` runs end to end and every exact method agrees with the engine.

Only agreement and the report's shape are asserted: times are figures for people to read,
never test conditions (the suite must pass on a slow, noisy machine).
"""

from __future__ import annotations

import io
import json
import math
import subprocess
import sys

from gesturebot.experiments.bench import run_bench


def test_a_small_bench_reports_every_method_and_they_agree_on_the_nearest():
    out = io.StringIO()
    report = run_bench(sizes=(10, 60), queries=3, band=10, realistic_users=5, startup=False,
                       out=out, settle=0.01, api=((80, 1), (4, 30)))  # fmt: skip
    text = out.getvalue()
    names = {m["name"] for case in report["cases"] for m in case["methods"]}
    assert {"gesturebot engine", "gesturebot engine, float32", "gesturebot, no pruning",
            "plain kernel in a loop", "dtaidistance distance_fast loop",
            "dtaidistance distance_matrix_fast", "dtw-python"} <= names  # fmt: skip
    assert "DISAGREES" not in text
    for case in report["cases"]:
        for m in case["methods"]:
            exact_band = not m["name"].startswith("dtaidistance") or case["equal_lengths"]
            if exact_band:
                assert m["agree"] == 1.0, (case["title"], m["name"])
            assert m["median_ms"] > 0
        assert 0.0 <= case["pruned_share"] <= 1.0
        assert 0.0 < case["cells_share"] <= 1.0
    assert report["machine_limit_cells_per_s"] > 0
    assert "acceptance: 1000 templates of 100 x 6" in text
    # the public API: the same gesture as the engine on every query, and as dtaidistance
    # wherever the two bands give the deciding templates the same distances
    assert [(c["gestures"], c["examples"]) for c in report["api_cases"]] == [(80, 1), (4, 30)]
    for case in report["api_cases"]:
        names = [m["name"] for m in case["methods"]]
        assert names == ["Recognizer.classify", "engine search, the recogniser's store",
                         "dtaidistance distance_matrix_fast"]  # fmt: skip
        assert case["methods"][1]["agree"] == 1.0
        assert case["overhead"] > 0  # classify's time over the engine's, query by query
        dtai = case["methods"][2]
        assert dtai["agree"] == 1.0 or math.isnan(dtai["agree"])
    assert "classify / engine search" in text
    assert report["calibration_s"]["gestures"] == 80


def test_the_bench_command_line_writes_json(tmp_path):
    path = tmp_path / "bench.json"
    proc = subprocess.run(
        [sys.executable, "-m", "gesturebot", "bench", "--sizes", "10", "--queries", "2",
         "--users", "3", "--no-startup", "--api", "30x1", "--json", str(path)],
        capture_output=True, text=True, timeout=900,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    report = json.loads(path.read_text())
    assert [c["templates"] for c in report["cases"]][:2] == [1000, 10]
    assert "median ms/query" in proc.stdout
    assert report["api_cases"][0]["gestures"] == 30
