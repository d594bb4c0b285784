"""The notebooks in notebooks/: stored without outputs, executed with small settings, and
each one's stated result (its last cell's ``RESULT {json}`` line) checked."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NB_DIR = ROOT / "notebooks"
NAMES = ["01_dtw_vs_euclidean", "02_thresholds", "03_user_study", "04_environment"]
FULL = "1" if os.environ.get("GESTUREBOT_FULL") == "1" else "0"


def test_the_four_notebooks_are_there():
    assert sorted(p.stem for p in NB_DIR.glob("*.ipynb")) == NAMES


@pytest.mark.parametrize("name", NAMES)
def test_notebooks_are_stored_without_outputs(name):
    book = json.loads((NB_DIR / f"{name}.ipynb").read_text())
    for k, cell in enumerate(book["cells"]):
        if cell["cell_type"] == "code":
            assert cell["outputs"] == [], f"{name}: cell {k} has stored outputs"
            assert cell["execution_count"] is None, f"{name}: cell {k} has an execution count"
    assert book["cells"][-1]["cell_type"] == "code" and "RESULT" in "".join(
        book["cells"][-1]["source"]
    )


def _execute(name: str, out: Path, monkeypatch) -> tuple[dict, object]:
    import nbformat
    from nbclient import NotebookClient

    monkeypatch.setenv("GESTUREBOT_NOTEBOOK_OUT", str(out))
    monkeypatch.setenv("GESTUREBOT_FULL", FULL)  # small settings unless asked
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    book = nbformat.read(NB_DIR / f"{name}.ipynb", as_version=4)
    NotebookClient(book, timeout=600, kernel_name="python3",
                   resources={"metadata": {"path": str(NB_DIR)}}).execute()  # fmt: skip
    text = "".join(o.get("text", "") for o in book.cells[-1].outputs if o.output_type == "stream")
    line = next(x for x in text.splitlines() if x.startswith("RESULT "))
    return json.loads(line[len("RESULT ") :]), book


def _png_ok(path: Path) -> None:
    """Pillow reads it as a PNG of a useful size that is not blank."""
    from PIL import Image

    with Image.open(path) as im:
        assert im.format == "PNG", path
        width, height = im.size
        colours = im.convert("RGB").getcolors(maxcolors=1 << 20)
    assert width >= 400 and height >= 250, (path, width, height)
    assert colours is None or len(colours) > 8, f"{path} is blank"


def _checked(name, tmp_path, monkeypatch):
    result, book = _execute(name, tmp_path, monkeypatch)
    for fig in result["figures"]:
        _png_ok(tmp_path / fig)
    errors = [o for c in book.cells if c.cell_type == "code" for o in c.outputs
              if o.output_type == "error"]  # fmt: skip
    assert not errors
    return result


def test_01_fig1_distances_to_two_decimals(tmp_path, monkeypatch):
    r = _checked("01_dtw_vs_euclidean", tmp_path, monkeypatch)
    assert r["euclidean"] == 24.54 and r["dtw"] == 2.00 and r["dtw_band10"] == 2.00


def test_02_intra_class_distance_grows_with_movement_and_the_line_separates(tmp_path, monkeypatch):
    r = _checked("02_thresholds", tmp_path, monkeypatch)
    assert r["templates"] >= 50
    assert r["fit_slope"] > 0 and r["correlation"] > 0.3  # the paper's finding
    assert r["intra_below_paper_line"] >= 0.85
    assert r["inter_below_paper_line_paper_four"] <= 0.1  # the paper's four stay apart
    assert r["inter_below_paper_line"] <= r["intra_below_paper_line"] - 0.5


def test_03_reduced_study_has_no_false_positive(tmp_path, monkeypatch):
    r = _checked("03_user_study", tmp_path, monkeypatch)
    assert r["users"] == (10 if FULL == "1" else 4) and r["commands"] == 16 * r["users"]
    assert r["false_positive"] == 0.0
    assert r["true_positive"] >= 0.8
    # the structure of the paper's Table II: every gesture's own cost is under the threshold
    # and under every cross-class cost (the paper: 0.61 at most against 1.04 at least; the
    # fitted novices' nearest pair, move_right and the circle, is 1.02–1.13 at seeds 0–2 —
    # docs/users.md — so a cross-class mean of the notebook's four users may dip under 1)
    assert r["intra_max"] < 1.0 and r["intra_max"] < r["inter_min"]
    assert r["fig4_last"] < r["fig4_first"]


def test_04_scripted_agent_beats_random(tmp_path, monkeypatch):
    r = _checked("04_environment", tmp_path, monkeypatch)
    assert r["scripted_mean"] > 0 > r["random_mean"]
    assert r["episode_steps"] > 100
