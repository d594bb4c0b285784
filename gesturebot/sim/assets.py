"""Where the simulation's model files are.

The project's own models live in ``sim_assets/`` at the repository root (the package is
used from a checkout, installed editable by ``./run``); set ``GESTUREBOT_ASSETS`` to use
another folder. Models that come with PyBullet (the ground plane) are loaded from the
installed ``pybullet_data`` package, never copied.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["ASSETS", "asset_path", "assets_root", "pybullet_data_path"]

#: Asset name → file under the assets folder.
ASSETS: dict[str, str] = {
    "turtlebot2": "turtlebot2/turtlebot2.urdf",
}


def assets_root() -> Path:
    """The folder holding the project's models."""
    env = os.environ.get("GESTUREBOT_ASSETS")
    root = Path(env) if env else Path(__file__).resolve().parents[2] / "sim_assets"
    if not root.is_dir():
        raise FileNotFoundError(
            f"simulation assets not found at {root}: run from a checkout of gesturebot, "
            "or set GESTUREBOT_ASSETS to the sim_assets folder"
        )
    return root


def asset_path(name: str) -> Path:
    """Path of the model called ``name`` (one of :data:`ASSETS`)."""
    if name not in ASSETS:
        raise KeyError(f"unknown asset {name!r}; known assets: {', '.join(sorted(ASSETS))}")
    path = assets_root() / ASSETS[name]
    if not path.is_file():
        raise FileNotFoundError(f"asset {name!r} is missing: expected {path}")
    return path


def pybullet_data_path() -> str:
    """The installed pybullet_data folder (ground plane and other stock models)."""
    import pybullet_data

    return pybullet_data.getDataPath()
