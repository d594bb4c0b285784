"""Ray clusters the project starts for itself, on loopback only.

``gesturebot sweep --ray local`` and ``gesturebot bench-ray`` start Ray on this machine. By
default Ray (2.61) gives a node the machine's network address and its servers (the GCS,
every raylet, the object manager, each worker's gRPC server) listen on the wildcard
address ``::``, open to every host that can reach the machine. Ray has one mode in which
every server binds to loopback: the local-only mode it uses by default on macOS and
Windows, chosen on Linux by ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``. Then a node's address
is 127.0.0.1 (``_node_ip_address="127.0.0.1"`` alone is not enough: Ray replaces it with
the network address). :func:`loopback_ray` turns that mode on for the cluster it starts,
with the dashboard and usage statistics off, and restores the environment afterwards.

A cluster reached by its address (``--ray ADDRESS``) is the user's explicit choice and is
joined as Ray itself would join it; nothing here applies to it (docs/sweep.md says how to
run across machines). ``tests/test_loopback.py`` reads the sockets the started processes
listen on, TCP and UDP, IPv4 and IPv6.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

__all__ = ["LOOPBACK", "RAY_LOOPBACK_ENV", "loopback_ray"]

#: The address every server of a cluster started here binds to.
LOOPBACK = "127.0.0.1"

#: Ray's local-only mode (every node on 127.0.0.1), and no usage statistics sent.
RAY_LOOPBACK_ENV = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0", "RAY_USAGE_STATS_ENABLED": "0"}


@contextmanager
def loopback_ray() -> Iterator[Any]:
    """The ``ray`` module, set so that what this process starts listens on loopback only
    (the processes Ray starts inherit the environment). Raises ImportError without Ray.
    The environment and Ray's mode are restored on exit, so a later ``--ray ADDRESS`` in
    the same process joins a real cluster as usual."""
    saved = {k: os.environ.get(k) for k in RAY_LOOPBACK_ENV}
    os.environ.update(RAY_LOOPBACK_ENV)
    try:
        import ray
        from ray._private import ray_constants
    except ImportError:
        _restore(saved)
        raise
    # read at Ray's import: set it too in case Ray was imported before the environment
    before = ray_constants.ENABLE_RAY_CLUSTER
    ray_constants.ENABLE_RAY_CLUSTER = False
    try:
        yield ray
    finally:
        ray_constants.ENABLE_RAY_CLUSTER = before
        _restore(saved)


def _restore(saved: dict[str, str | None]) -> None:
    for key, value in saved.items():
        if value is None:
            os.environ.pop(key, None)
        else:
            os.environ[key] = value
