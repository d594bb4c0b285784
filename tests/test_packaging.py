"""The package as a user installs it: a light core, a cached kernel, a CLI, clean code."""

from __future__ import annotations

import ast
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CORE = ROOT / "gesturebot" / "recognition"

BLOCKER = """
import importlib.abc, sys
BLOCKED = {blocked!r}
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ImportError(f"{{name}} is made unimportable by the test")
sys.meta_path.insert(0, Block())
"""


def run_python(code: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=600,
        env={**os.environ, **(env or {})}, cwd=ROOT,
    )  # fmt: skip


def test_the_recognition_core_works_with_pybullet_and_gymnasium_unimportable():
    blocked = ["pybullet", "pybullet_data", "gymnasium", "gym", "rospy", "yaml", "matplotlib",
               "scipy", "dtw", "dtaidistance"]  # fmt: skip
    code = (
        BLOCKER.format(blocked=blocked)
        + """
import json
import numpy as np
from gesturebot.recognition import Recognizer, GestureLibrary, dtw_distance
from gesturebot.synthetic import perform
rng = np.random.default_rng(0)
rec = Recognizer()
rec.teach("circle", perform("rotate_in_circle", rng))
r = rec.recognize(perform("rotate_in_circle", rng))
try:
    import pybullet
    raise SystemExit("pybullet was importable")
except ImportError:
    pass
top = sorted({m.split(".")[0] for m in sys.modules
              if m.split(".")[0] not in sys.stdlib_module_names and not m.startswith("_")})
print(json.dumps({"accepted": r.accepted, "modules": top}))
"""
    )
    proc = run_python(code)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["accepted"]
    # numba brings llvmlite (and cython_runtime when present); nothing else third-party
    assert set(out["modules"]) <= {"gesturebot", "numpy", "numba", "llvmlite", "cython_runtime"}


def test_the_core_source_imports_only_numpy_numba_and_the_standard_library():
    allowed = set(sys.stdlib_module_names) | {"numpy", "numba"}
    for source in CORE.rglob("*.py"):
        tree = ast.parse(source.read_text(), str(source))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module or ""]
            else:
                continue
            for name in names:
                assert name.split(".")[0] in allowed, f"{source.name} imports {name}"


def test_importing_gesturebot_is_cheap():
    """It registers the gymnasium envs (importing gymnasium, and with it numpy), nothing
    more: no numba, no PyBullet, none of the project's heavier parts."""
    code = ("import sys, json, gesturebot, gymnasium\n"
            "print(json.dumps({m: m in sys.modules for m in ('numba', 'pybullet', "
            "'gesturebot.recognition', 'gesturebot.sim', 'gesturebot.envs.gesturebot_env')})"
            " + ' ' + str('gesturebot/GestureBot-v0' in gymnasium.registry))")  # fmt: skip
    proc = run_python(code)
    assert proc.returncode == 0, proc.stderr
    loaded, registered = proc.stdout.strip().rsplit(" ", 1)
    assert not any(json.loads(loaded).values()) and registered == "True"


CACHE_PROBE = """
import json, numpy as np
from gesturebot.recognition import Recognizer, dtw_distance
from gesturebot.recognition import engine
from gesturebot.recognition.dtw import dtw_kernel
from gesturebot.recognition.kernels import boxes, geometry, search_range
dtw_distance(np.zeros((5, 3)), np.ones((7, 3)), 2)
rec = Recognizer(pruning=True)
rec.teach("a", np.cumsum(np.ones((20, 6)), axis=0) * 0.01)
rec.classify(np.cumsum(np.ones((25, 6)), axis=0) * 0.01)
kernels = [dtw_kernel, search_range, geometry, boxes]
print(json.dumps({"hits": sum(sum(k.stats.cache_hits.values()) for k in kernels),
                  "misses": sum(sum(k.stats.cache_misses.values()) for k in kernels)}))
"""


def test_a_second_process_loads_the_compiled_kernel_from_the_cache(tmp_path):
    env = {"NUMBA_CACHE_DIR": str(tmp_path / "numba-cache")}
    first = run_python(CACHE_PROBE, env)
    second = run_python(CACHE_PROBE, env)
    assert first.returncode == 0 and second.returncode == 0, first.stderr + second.stderr
    a = json.loads(first.stdout.strip().splitlines()[-1])
    b = json.loads(second.stdout.strip().splitlines()[-1])
    assert a["misses"] >= 1  # the first compiles into the empty cache
    assert b == {"hits": 4, "misses": 0}  # the second compiles nothing
    assert any((tmp_path / "numba-cache").rglob("*.nbi"))


def test_the_demo_command_prints_decisions_and_the_papers_tables():
    proc = subprocess.run(
        [sys.executable, "-m", "gesturebot", "demo", "--users", "2", "--seed", "3"],
        capture_output=True, text=True, timeout=600, cwd=ROOT,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert out.count("command ") == 32  # 2 users x 16 commands
    assert "Table I" in out and "Table II" in out and "Fig. 4" in out
    again = subprocess.run(
        [sys.executable, "-m", "gesturebot", "demo", "--users", "2", "--seed", "3"],
        capture_output=True, text=True, timeout=600, cwd=ROOT,
    )  # fmt: skip
    assert again.stdout == out  # seeded: replays exactly


def test_the_demo_warmup_compiles_what_the_study_uses_and_nothing_else(tmp_path):
    """``gesturebot warmup --job demo`` (what ``./run demo`` runs) compiles the reference
    kernel, which robot-sized libraries use, and none of the batch engine."""
    cache = tmp_path / "cache"
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    cmd = [sys.executable, "-m", "gesturebot", "warmup", "--job"]
    warm = subprocess.run([*cmd, "demo"], capture_output=True, text=True, timeout=900,
                          cwd=ROOT, env=env)  # fmt: skip
    assert warm.returncode == 0, warm.stderr
    assert "reference kernel" in warm.stdout and "engine" not in warm.stdout
    assert any(cache.rglob("*dtw_kernel*.nbi"))
    assert not any(cache.rglob("*search_range*")) and not any(cache.rglob("*_visit*"))
    bad = subprocess.run([*cmd, "every"], capture_output=True, text=True, timeout=900,
                         cwd=ROOT, env=env)  # fmt: skip
    assert bad.returncode == 2 and "--job" in bad.stderr


def test_warmup_fills_the_cache_so_the_first_answer_compiles_nothing(tmp_path):
    env = {"NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    warm = subprocess.run(
        [sys.executable, "-m", "gesturebot", "warmup"], capture_output=True, text=True,
        timeout=900, cwd=ROOT, env={**os.environ, **env},
    )  # fmt: skip
    assert warm.returncode == 0, warm.stderr
    assert "kernels ready" in warm.stdout
    after = run_python(CACHE_PROBE, env)
    assert after.returncode == 0, after.stderr
    assert json.loads(after.stdout.strip().splitlines()[-1])["misses"] == 0


def test_the_cli_refuses_bad_arguments():
    proc = subprocess.run(
        [sys.executable, "-m", "gesturebot", "demo", "--users", "0"],
        capture_output=True, text=True, timeout=600, cwd=ROOT,
    )  # fmt: skip
    assert proc.returncode == 2 and "--users" in proc.stderr


@pytest.mark.parametrize("args", [["check"], ["format", "--check"]])
def test_the_code_passes_ruff(args):
    # ruff comes with the test extra, beside this interpreter
    ruff = str(Path(sys.executable).parent / "ruff")
    if not Path(ruff).exists():
        ruff = shutil.which("ruff") or ruff
    proc = subprocess.run([ruff, *args, "."], capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_the_readme_example_runs(tmp_path):
    readme = (ROOT / "README.md").read_text()
    blocks = [b.split("```", 1)[0] for b in readme.split("```python\n")[1:]]
    assert blocks, "README.md has a python example"
    for code in blocks:
        proc = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, timeout=600,
            cwd=tmp_path,
        )  # fmt: skip
        assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "robot_memory.db").exists()


@pytest.mark.parametrize("package", ["sensing", "interaction"])
def test_sensing_and_interaction_need_only_numpy(package):
    """They run on the robot too (the ROS adapter), so they may not pull in the simulator.
    (rosbags is imported lazily, inside the bag functions only.)"""
    allowed = set(sys.stdlib_module_names) | {"numpy", "rosbags"}
    for source in (ROOT / "gesturebot" / package).rglob("*.py"):
        tree = ast.parse(source.read_text(), str(source))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level > 0:
                # relative imports stay inside the numpy-only parts of gesturebot
                assert (node.module or "").split(".")[0] in {
                    "",
                    "skeleton",
                    "base",
                    "source",
                    "features",
                    "recording",
                    "openni",
                    "importers",
                    "takefolder",
                    "rosbag",
                    "markers",
                    "poses",
                    "controller",
                    "behaviours",
                    "loop",
                    "sensing",
                }
                continue
            elif isinstance(node, ast.ImportFrom):
                names = [node.module or ""]
            else:
                continue
            for name in names:
                assert name.split(".")[0] in allowed, f"{source.name} imports {name}"


DTW_PROBE = """
import json
from gesturebot.recognition.engine import _dtw_signatures, warm_inner
from gesturebot.recognition.kernels import inner_kernels
warm_inner(("float64",), "visit")  # compiles the loop and, as it needs them, its DTWs
k = inner_kernels()
print(json.dumps({"compiled": [[str(s) for s in k[n].signatures] for n in ("lanes", "columns")],
                  "warmed": [[str(tuple(s))] for _, s in _dtw_signatures("float64")]}))
"""


def test_the_warmup_compiles_the_search_loops_dtws_with_the_loops_own_types(tmp_path):
    """``gesturebot warmup`` compiles the two DTWs of the search's inner loop in its first
    process while the second compiles the loop: only if the types are the loop's does the
    loop find them in the cache instead of compiling them again."""
    proc = run_python(DTW_PROBE, {"NUMBA_CACHE_DIR": str(tmp_path / "cache")})
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    assert got["compiled"] == got["warmed"]
