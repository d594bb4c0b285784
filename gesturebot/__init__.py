"""gesturebot: a simulation-first testbed for mobile robots that learn dynamic hand gestures.

Re-implements Hamlet, Emami and Crane, "A Gesture Recognition System for Mobile Robots
that Learns Online". Importing ``gesturebot`` is cheap: it registers the gymnasium
environments when gymnasium is installed (which imports gymnasium and numpy) and pulls in
nothing else; the recognition core is :mod:`gesturebot.recognition` (numpy and numba
only). See README.md and docs/ for the layout.
"""

__version__ = "0.1.0"
__all__ = ["__version__"]


def _register_envs() -> None:
    # gymnasium 1.x has no entry-point plugins: register on import, if it is installed
    from importlib.util import find_spec

    try:
        if find_spec("gymnasium") is None:
            return
        from .envs import register_envs

        register_envs()
    except ImportError:  # installed but unimportable (or blocked): no envs, no error
        pass


_register_envs()
