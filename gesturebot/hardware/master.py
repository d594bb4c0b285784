"""A private ROS master on loopback, for tests and benchmarks.

``with RosCore() as core:`` starts a ROS master (``rosmaster --core``, what ``roscore``
runs) on a free port of 127.0.0.1 with its logs in a temporary ROS_HOME, waits until it
answers, and stops it on exit; ``core.env`` is the environment a child node needs to find
it (``ROS_IP=127.0.0.1``: rospy's servers then bind to loopback). Nothing is left running,
and a robot's own master on 11311 is never touched.

``roscore`` would also start ``rosout``, the C++ log aggregator, whose XML-RPC server
(xmlrpcpp) binds the wildcard address 0.0.0.0 whatever ``ROS_IP`` says; nothing here reads
``/rosout_agg``, so the master runs alone and everything it starts listens on loopback
(tests/test_loopback.py).
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import tempfile
import time
import xmlrpc.client

__all__ = ["RosCore", "free_port"]


def free_port() -> int:
    """A TCP port of 127.0.0.1 that nothing listens on now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class RosCore:
    """``rosmaster --core -p PORT`` on loopback (see the module docstring)."""

    def __init__(self, port: int | None = None, timeout: float = 30.0) -> None:
        self.port = port or free_port()
        self.uri = f"http://127.0.0.1:{self.port}"
        self.timeout = timeout
        self._proc: subprocess.Popen | None = None
        self._home: str | None = None

    @property
    def env(self) -> dict[str, str]:
        """os.environ with this master's ROS_MASTER_URI, ROS_IP and ROS_HOME."""
        env = dict(os.environ)
        env.update(ROS_MASTER_URI=self.uri, ROS_IP="127.0.0.1",
                   ROS_HOME=self._home or tempfile.gettempdir())  # fmt: skip
        env.pop("ROS_HOSTNAME", None)
        return env

    def online(self) -> bool:
        try:
            code, _, _ = xmlrpc.client.ServerProxy(self.uri).getSystemState("/gesturebot")
            return code == 1
        except OSError:
            return False

    def __enter__(self) -> RosCore:
        exe = shutil.which("rosmaster")
        if exe is None:
            raise RuntimeError("rosmaster not found: apt-get install ros-core (docs/hardware.md)")
        self._home = tempfile.mkdtemp(prefix="gesturebot-roshome-")
        self._proc = subprocess.Popen([exe, "--core", "-p", str(self.port)], env=self.env,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT,
                                      start_new_session=True)  # fmt: skip
        deadline = time.monotonic() + self.timeout
        while not self.online():
            if self._proc.poll() is not None:
                raise RuntimeError(f"rosmaster exited with {self._proc.returncode}")
            if time.monotonic() > deadline:
                self.__exit__(None, None, None)
                raise RuntimeError(f"rosmaster did not answer on {self.uri} in {self.timeout} s")
            time.sleep(0.1)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._proc is not None and self._proc.poll() is None:
            os.killpg(self._proc.pid, signal.SIGINT)
            try:
                self._proc.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(self._proc.pid, signal.SIGKILL)
                self._proc.wait()
        self._proc = None
        if self._home is not None:
            shutil.rmtree(self._home, ignore_errors=True)
            self._home = None
