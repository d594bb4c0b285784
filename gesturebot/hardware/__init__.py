"""Real robots: the interaction loop against hardware, and the ROS 1 adapter.

* :mod:`gesturebot.hardware.loop` — :class:`LiveLoop` and :class:`CommandedBase`: the loop a
  robot runs (frames in, velocity commands out, watchdogs), numpy only;
* :mod:`gesturebot.hardware.ros1` — the ROS 1 node (``gesturebot live --ros``): needs rospy
  and the message packages (Debian's ``ros-core`` etc.; docs/hardware.md);
* :mod:`gesturebot.hardware.replay` — ``gesturebot replay BAG``: a recorded bag through the
  loop without ROS (``rosbags``);
* :mod:`gesturebot.hardware.master` — a private ``roscore`` on loopback (tests, benchmarks);
* :mod:`gesturebot.hardware.bench` — ``gesturebot bench-ros``: the node's CPU use.

Nothing here is imported by ``import gesturebot``; ROS is imported only by ``ros1``.
"""

from .loop import CommandedBase, LiveLoop, LoopConfig, path_blocked

__all__ = ["CommandedBase", "LiveLoop", "LoopConfig", "path_blocked"]
