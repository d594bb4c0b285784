"""Experiments: what the project measures, built on the layers below.

The top of the house (see docs/architecture.md): scenarios (YAML) and the simulated user
study (``gesturebot run``), its report, recogniser sweeps, the soak, online-learning
drift, the users table, the library's kill and writers tests, the demo and the benchmarks.
Every experiment that runs the robot's loop runs
:class:`~gesturebot.interaction.loop.InteractionLoop`, the class the ROS node runs.
Nothing below imports this package.
"""
