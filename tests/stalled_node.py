"""A robot node whose loop stalls once, for the stall-watch tests of both nodes.

``python tests/stalled_node.py SECONDS live --ros2 ...`` runs ``gesturebot live ...`` in
this process, exactly as ``python -m gesturebot`` would, with one fault injected: the first
tick that comes at least 1 s into a behaviour, while the base is moving, stalls for
``SECONDS`` s before it does its work (a slow component inside the tick, as a slow disk
or a recogniser stuck on a huge library would be). The recogniser itself is called only
at the end of a command, while the base is still, so the stall is placed where the watch
has something to stop.

It prints ``stalled-node: stall from T`` and ``stalled-node: stall until T`` (``T`` on
``time.monotonic()``, the clock every process on the machine shares) so that the test can
tell which commands arrived while the tick was stalled.
"""

from __future__ import annotations

import os
import sys
import time

import pytest

from gesturebot.cli import main
from gesturebot.interaction.loop import InteractionLoop

#: ``python STALLED_NODE SECONDS live ...``: the node with one tick stalled
STALLED_NODE = os.path.abspath(__file__)


def _inject(seconds: float) -> None:
    step = InteractionLoop.step
    state: dict[str, float | bool] = {"done": False}

    def stalling_step(self, now, frames=()):
        if not (self.busy and self.driver.moving):
            state.pop("since", None)  # 1 s into one behaviour, not across two
        elif not state["done"]:
            state.setdefault("since", time.monotonic())
            if time.monotonic() - float(state["since"]) >= 1.0:
                state["done"] = True
                print(f"stalled-node: stall from {time.monotonic():.6f}", flush=True)
                time.sleep(seconds)
                print(f"stalled-node: stall until {time.monotonic():.6f}", flush=True)
        return step(self, now, frames)

    InteractionLoop.step = stalling_step


def stall_times(lines, timeout: float) -> tuple[float, float]:
    """When the stalled node's tick stalled and when the stall ended (its own lines)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        marks = {
            ln.split()[-2]: float(ln.split()[-1])
            for ln in list(lines)
            if ln.startswith("stalled-node: stall")
        }
        if "until" in marks:
            return marks["from"], marks["until"]
        time.sleep(0.05)
    pytest.fail("the node's tick never stalled:\n" + "".join(lines))


def check_stall(twists, stall: tuple[float, float], cancelled: dict | None, lines) -> None:
    """What a stalled tick must do to the base (both nodes' tests): it was
    moving before the stall; a zero Twist arrives while the tick is still stalled; from
    then on only zeros, through the end of the stalled tick and after; the behaviour is
    cancelled and the node reports the stall."""
    start, end = stall
    log = "".join(lines)
    assert any(t < start and abs(w) > 0.3 for t, _, w in twists), f"not moving before\n{log}"
    zeros = [t for t, v, w in twists if start < t < end and v == 0.0 and w == 0.0]
    assert zeros, f"no zero Twist while the tick stalled ({start:.3f}–{end:.3f})\n{log}"
    after = [(t, v, w) for t, v, w in twists if t >= zeros[0]]
    moving = [(round(t - start, 3), v, w) for t, v, w in after if v != 0.0 or w != 0.0]
    assert not moving, f"non-zero commands after the watch stopped the base: {moving}\n{log}"
    assert any(t > end for t, _, _ in twists), "nothing sent after the stall"
    # the rest of the stalled tick may end the behaviour itself (its odometry went stale
    # while the tick stalled); either way it is cancelled, and the node says why
    assert cancelled is not None, log
    assert "the loop stalled for" in log and "the watch stopped the base" in log, log


if __name__ == "__main__":
    _inject(float(sys.argv[1]))
    sys.exit(main(sys.argv[2:]))
