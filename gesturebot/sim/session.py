"""TEMPORARY: moved to :mod:`gesturebot.sim.takes` (removed once every caller moved)."""

from .takes import Take, apply_glitch, watch  # noqa: F401
