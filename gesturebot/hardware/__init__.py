"""Real robots: the ROS 1 adapter around the robot's loop.

* :mod:`gesturebot.hardware.ros1` — the ROS 1 node (``gesturebot live --ros``): openni_tracker's
  ``/tf`` in, ``Twist`` out, :class:`~gesturebot.interaction.loop.InteractionLoop` between;
  needs rospy and the message packages (Debian's ``ros-core`` etc.; docs/hardware.md);
* :mod:`gesturebot.hardware.replay` — ``gesturebot replay BAG``: a recorded bag through the
  same loop without ROS (``rosbags``);
* :mod:`gesturebot.hardware.master` — a private ROS master (``rosmaster --core``) on
  loopback (tests, benchmarks).
* :mod:`gesturebot.hardware.settings` — the recogniser's settings on every adapter's command
  line (``--config recommended``, ``--band``, ``--rule``, …), checked against a library's own.

The loop itself and :class:`~gesturebot.interaction.loop.CommandedBase` live in
:mod:`gesturebot.interaction.loop` (numpy only). Nothing here is imported by
``import gesturebot``; ROS is imported only by ``ros1``.
"""
