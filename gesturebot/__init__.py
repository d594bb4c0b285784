"""gesturebot: a simulation-first testbed for mobile robots that learn dynamic hand gestures.

Re-implements Hamlet, Emami and Crane, "A Gesture Recognition System for Mobile Robots
that Learns Online". Importing ``gesturebot`` is cheap and pulls in nothing beyond the
standard library; the recognition core is :mod:`gesturebot.recognition` (numpy and
numba only). See README.md and docs/ for the layout.
"""

__version__ = "0.1.0"
__all__ = ["__version__"]
