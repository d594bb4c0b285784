"""The world's tools: the benchmark command and the picture."""

from __future__ import annotations

import numpy as np
import pytest

from gesturebot.cli import main
from gesturebot.experiments.bench_world import run_case
from gesturebot.sim.picture import colorize_depth


def read_png(path):
    """Read a PNG with Pillow (not the project's code): (H, W, 3) uint8; it must not be
    blank (a picture of one colour)."""
    from PIL import Image

    with Image.open(path) as im:
        assert im.format == "PNG"
        img = np.asarray(im.convert("RGB"))
    assert img.shape[0] >= 100 and img.shape[1] >= 100, img.shape
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 8, f"{path} is blank"
    return img


def test_colorize_depth_marks_missing_readings_black():
    rgb = colorize_depth(np.array([[0.0, 0.5, 4.5]]))
    assert rgb[0, 0].tolist() == [0, 0, 0]
    assert rgb[0, 1].tolist() != rgb[0, 2].tolist()


def test_picture_command_writes_the_scene_and_the_depth_view(tmp_path, capsys):
    out = tmp_path / "world.png"
    assert main(["picture", "--out", str(out)]) == 0
    img = read_png(out)
    assert img.shape[1] > 900 and img.shape[0] > 300  # two panels side by side
    depth_view = img[:, img.shape[1] // 2 :]
    # skeleton joints are drawn in green (tracked) over the depth image
    green = (depth_view[..., 1] > 200) & (depth_view[..., 0] < 80) & (depth_view[..., 2] < 100)
    assert green.sum() > 50
    assert "wrote" in capsys.readouterr().out


def test_world_bench_reports_speed_and_frames():
    result = run_case("occlusion 160x120", 0.5)
    assert result.simulated == 0.5 and result.wall > 0 and result.speed > 0
    assert result.frames > 0  # the user was tracked: the scene is what it claims


def test_bench_world_command_prints_every_case(capsys):
    assert main(["bench-world", "--seconds", "0.2", "--repeats", "1"]) == 0
    out = capsys.readouterr().out
    for case in ("occlusion 160x120", "images 160x120", "images 320x240", "no occlusion"):
        assert case in out
    assert "sim s / wall s" in out


def test_bench_world_gives_the_cores_back():
    import os

    before = os.sched_getaffinity(0)
    main(["bench-world", "--seconds", "0.1", "--repeats", "1"])
    assert os.sched_getaffinity(0) == before


def test_the_simulation_guide_example_runs(capsys):
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "simulation.md").read_text()
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    exec(compile(code, "docs/simulation.md", "exec"), {})
    out = capsys.readouterr().out
    assert "Odometry(" in out
    assert len(out.splitlines()) > 10  # tracked frames were printed


def test_users_table_command_prints_the_table_beside_the_papers(capsys):
    assert main(["users-table", "--users", "1", "--probes", "1", "--no-render"]) == 0
    out = capsys.readouterr().out
    assert "[0.48]" in out and "intra-class" in out and "inter-class" in out
    with pytest.raises(SystemExit, match="unknown preset"):
        main(["users-table", "--preset", "sleepy"])


def test_gesture_pictures_are_written(tmp_path):
    from gesturebot.sim.picture import gesture_pictures

    strip, plot = gesture_pictures(tmp_path / "g.png", tmp_path / "t.png")
    tiles = read_png(strip)
    assert tiles.shape[0] > tiles.shape[1] * 0.6  # four rows of five tiles
    img = read_png(plot)
    assert (img != 255).any(axis=2).mean() > 0.02  # lines were drawn


def test_the_users_guide_example_runs(capsys):
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "users.md").read_text()
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    exec(compile(code, "docs/users.md", "exec"), {})
    assert capsys.readouterr().out.strip().splitlines()[-1] == "wave"
