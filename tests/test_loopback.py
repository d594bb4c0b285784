"""What the project starts for itself listens on loopback only.

Each entry point that starts a cluster, a server or a node runs here as a user runs it,
its own process; :class:`tests.sockets.ListenWatch` reads the sockets that process and
everything it starts actually listen on (TCP and UDP, IPv4 and IPv6), and any address
outside 127.0.0.0/8 and ::1 fails the test, the wildcards 0.0.0.0 and :: included. The
whole suite is watched the same way (tests/conftest.py).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest

from tests.sockets import ListenWatch, is_loopback, outside_loopback

SCENARIO = """
name: tiny
users: {preset: novice, count: 1}
world: {behaviours: false, render: false}
protocol:
  teach: [move_right, wave]
  commands_each: 1
  everyday: [scratch_head]
  everyday_each: 1
"""


def _watched(cmd: list[str], timeout: float = 600, env=None) -> tuple[str, ListenWatch]:
    """``cmd`` run to its end under a :class:`ListenWatch` of its process tree."""
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env
    )
    with ListenWatch(proc.pid) as watch:
        try:
            out, _ = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            raise
    assert proc.returncode == 0, out
    return out, watch


def test_the_addresses_are_judged_as_a_firewall_would():
    assert is_loopback("127.0.0.1") and is_loopback("127.1.2.3") and is_loopback("::1")
    assert is_loopback("::ffff:127.0.0.1")  # IPv4-mapped, as gRPC's sockets show it
    for outside in ("0.0.0.0", "::", "192.0.2.2", "fd00::2", "::ffff:192.0.2.2", "10.0.0.1"):
        assert not is_loopback(outside), outside


@pytest.fixture(scope="module")
def scenario_file(tmp_path_factory):
    pytest.importorskip("ray", reason="the Ray entry points need the sweep extra (ray)")
    path = tmp_path_factory.mktemp("loopback") / "tiny.yaml"
    path.write_text(SCENARIO)
    return path


def test_sweep_on_a_local_ray_instance_listens_on_loopback_only(scenario_file, tmp_path):
    """``gesturebot sweep --ray local``: the GCS, the raylet, the object manager, every
    worker and the driver's own gRPC server, on 127.0.0.1."""
    out, watch = _watched(
        [
            sys.executable,
            "-m",
            "gesturebot",
            "sweep",
            str(scenario_file),
            "--ray",
            "local",
            "--no-named",
            "--out",
            str(tmp_path),
        ]
    )
    names = {s.name for s in watch.seen}
    assert "gcs_server" in names and "raylet" in names, (names, out)  # Ray was watched
    assert not outside_loopback(watch.seen), "\n".join(outside_loopback(watch.seen))
    assert (tmp_path / "sweep.json").exists()


def test_bench_ray_starts_a_two_node_cluster_on_loopback_only(scenario_file):
    """``gesturebot bench-ray``: a cluster of 1 node, then 2 (``ray.cluster_utils``),
    every node's servers on 127.0.0.1."""
    out, watch = _watched(
        [
            sys.executable,
            "-m",
            "gesturebot",
            "bench-ray",
            "--users",
            "1",
            "--nodes",
            "1,2",
            "--scenario",
            str(scenario_file),
        ]
    )
    raylets = {s.pid for s in watch.seen if s.name == "raylet"}
    assert len(raylets) >= 2, (watch.seen, out)  # both nodes were watched
    assert "2 node(s)" in out, out
    assert not outside_loopback(watch.seen), "\n".join(outside_loopback(watch.seen))


def test_the_loopback_mode_is_undone_after_a_local_cluster(monkeypatch):
    """After a local cluster, Ray's mode and the environment are as they were, so that a
    later ``--ray ADDRESS`` in the same process (the user's explicit choice) joins a real
    cluster as Ray would."""
    ray = pytest.importorskip("ray")
    from ray._private import ray_constants

    from gesturebot.experiments.raylocal import RAY_LOOPBACK_ENV, loopback_ray

    for key in RAY_LOOPBACK_ENV:
        monkeypatch.delenv(key, raising=False)
    before = ray_constants.ENABLE_RAY_CLUSTER
    with loopback_ray() as r:
        assert r is ray and ray_constants.ENABLE_RAY_CLUSTER is False
        assert os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] == "0"
    assert before == ray_constants.ENABLE_RAY_CLUSTER
    assert not any(k in os.environ for k in RAY_LOOPBACK_ENV)


def test_the_ros_master_listens_on_loopback_only():
    """``RosCore`` (the tests' and ``bench-ros``' master: ``rosmaster --core``)."""
    from gesturebot.hardware.ros1 import missing_ros

    why = missing_ros()
    if why is not None:
        if os.environ.get("GESTUREBOT_REQUIRE_ROS") == "1":
            pytest.fail(f"GESTUREBOT_REQUIRE_ROS=1 but ROS cannot be used: {why}")
        pytest.skip(why)
    from gesturebot.hardware.master import RosCore

    with RosCore() as core, ListenWatch(core._proc.pid) as watch:
        time.sleep(1.0)
    assert any(s.proto == "tcp" for s in watch.seen), watch.seen  # the master was watched
    assert not outside_loopback(watch.seen), "\n".join(outside_loopback(watch.seen))
