"""What a process tree listens on: the sockets its processes actually hold, not the
addresses they advertise.

:class:`ListenWatch` samples, in a thread, every TCP socket in the LISTEN state and every
UDP socket not connected to a peer (TCP and UDP, IPv4 and IPv6, read with psutil from
``/proc/net/{tcp,tcp6,udp,udp6}`` and each process's descriptors) held by a process of the
tree under ``root`` (its descendants, found afresh at each sample). :func:`outside_loopback`
keeps the ones outside 127.0.0.0/8 and ::1; the wildcards 0.0.0.0 and :: are outside, and
an IPv4-mapped address (``::ffff:127.0.0.1``) is judged by the IPv4 address it carries.

One exception is narrow and named: Cyclone DDS (the ROS 2 node's and the ROS 2 tests'
middleware) binds every unicast receive socket to the wildcard, whatever its configuration
says (its ``ddsi_udp.c``: ``bind_to_any`` for ``DDSI_TRAN_QOS_RECV_UC``). Such a socket is
let through by the suite's watch (tests/conftest.py): in a network namespace whose one
interface is loopback, where ``./run tests`` runs the suite (docs/sweep.md), the wildcard
reaches nothing else; elsewhere the watch lists them as a note.
"""

from __future__ import annotations

import contextlib
import ipaddress
import os
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import psutil

__all__ = ["ListenWatch", "Listening", "loopback_only_namespace", "outside_loopback"]


@dataclass(frozen=True)
class Listening:
    """One listening socket: the process, its protocol, its local address and port."""

    pid: int
    name: str
    proto: str  # "tcp" or "udp"
    ip: str
    port: int
    dds: bool  # the process has Cyclone DDS's library loaded

    def __str__(self) -> str:
        host = f"[{self.ip}]" if ":" in self.ip else self.ip
        return f"{self.name} (pid {self.pid}) {self.proto} {host}:{self.port}"


def is_loopback(ip: str) -> bool:
    """Whether ``ip`` (IPv4 or IPv6, a zone id allowed) is a loopback address."""
    addr = ipaddress.ip_address(ip.split("%")[0])
    mapped = getattr(addr, "ipv4_mapped", None)
    return (mapped or addr).is_loopback


def loopback_only_namespace() -> bool:
    """Whether this process's network namespace has no interface but loopback."""
    return set(psutil.net_if_addrs()) <= {"lo"}


def _tree(root: int) -> dict[int, str]:
    try:
        top = psutil.Process(root)
        procs = [top, *top.children(recursive=True)]
    except psutil.Error:
        return {}
    names = {}
    for p in procs:
        try:
            names[p.pid] = p.name()
        except psutil.Error:
            continue
    return names


def _has_dds(pid: int, cache: dict[int, bool]) -> bool:
    """Whether ``pid`` has Cyclone DDS's library loaded (only a yes is cached: a process
    may load it later)."""
    if cache.get(pid):
        return True
    try:
        with open(f"/proc/{pid}/maps") as f:
            found = "libddsc" in f.read()
    except OSError:
        return False
    if found:
        cache[pid] = True
    return found


def listening(root: int, dds_cache: dict[int, bool] | None = None) -> set[Listening]:
    """The sockets the tree under ``root`` listens on now."""
    names = _tree(root)
    cache = {} if dds_cache is None else dds_cache
    found = set()
    for c in psutil.net_connections(kind="inet"):
        if c.pid not in names or not c.laddr:
            continue
        tcp = c.type == socket.SOCK_STREAM
        if (tcp and c.status != psutil.CONN_LISTEN) or (not tcp and c.raddr):
            continue  # a client's connection, not a server's socket
        found.add(
            Listening(
                c.pid,
                names[c.pid],
                "tcp" if tcp else "udp",
                c.laddr.ip,
                c.laddr.port,
                _has_dds(c.pid, cache),
            )
        )
    return found


def outside_loopback(seen: set[Listening], *, allow_dds_wildcard: bool = False) -> list[str]:
    """The sockets of ``seen`` not on loopback, as lines; Cyclone DDS's wildcard UDP
    sockets are let through with ``allow_dds_wildcard`` (see the module)."""
    out = []
    for s in sorted(seen, key=str):
        if is_loopback(s.ip):
            continue
        wildcard = ipaddress.ip_address(s.ip.split("%")[0]).is_unspecified
        if allow_dds_wildcard and s.dds and s.proto == "udp" and wildcard:
            continue
        out.append(str(s))
    return out


class ListenWatch:
    """Samples what the tree under ``root`` (default: this process) listens on, every
    ``period`` s, from ``__enter__`` to ``__exit__``; :attr:`seen` is the union, and
    :attr:`first` tells, per socket, what ``label()`` said when it was first seen (the
    suite's watch: the test then running). A socket must stay open for about a period to
    be seen: a server's does."""

    def __init__(
        self, root: int | None = None, period: float = 0.1, label: Callable[[], str] | None = None
    ) -> None:
        self.root = os.getpid() if root is None else root
        self.period = period
        self.label = label
        self.seen: set[Listening] = set()
        self.first: dict[Listening, str] = {}
        self.samples = 0
        self._stop = threading.Event()
        self._dds: dict[int, bool] = {}
        self._thread = threading.Thread(target=self._run, daemon=True, name="listen-watch")

    def sample(self) -> None:
        now = listening(self.root, self._dds)
        if self.label is not None:
            for s in now - self.seen:
                self.first[s] = self.label()
        self.seen |= now
        self.samples += 1

    def _run(self) -> None:
        while not self._stop.is_set():
            with contextlib.suppress(Exception):  # a process gone mid-read: seen next time
                self.sample()
            self._stop.wait(self.period)

    def __enter__(self) -> ListenWatch:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(5)
        deadline = time.monotonic() + 1.0
        while self.samples == 0 and time.monotonic() < deadline:  # at least one sample
            self.sample()
