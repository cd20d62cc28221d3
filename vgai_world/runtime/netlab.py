"""Several hosts on one Linux machine: network namespaces joined only through a Zenoh router.

A ``NetLab`` builds a star of network namespaces: one for the router and one per host (the
world, each agent host, a recorder), each host joined to the router's namespace by its own veth
pair on its own /24, addresses created here and nowhere else::

    host k  10.B.k.2/24  <-- veth -->  10.B.k.1/24  router namespace (no IP forwarding)

A host's only route is its link to the router namespace, and the router namespace does not
forward IP between links (a fresh namespace has ``net.ipv4.ip_forward = 0``), so hosts cannot
reach each other: every byte between world and agents crosses the Zenoh router, as it would
between machines. Each namespace has its own loopback; nothing here touches the machine's own
interfaces or addresses. ``link_bytes`` reads the veth counters, i.e. what crossed each host's
"network"; ``capture`` records the frames themselves (what a wiretap on those links would see).

Needs root (CAP_NET_ADMIN) and iproute2's ``ip``; ``unavailable()`` says why a machine cannot.
Used by ``tests/runtime/test_multihost.py`` and ``bench/perf/multihost.py``.
"""

from __future__ import annotations

import logging
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from vgai_world.runtime.processes import stop_all

log = logging.getLogger(__name__)

ROUTER_PORT = 7447

_CAPTURE = """
import signal, socket, struct, sys
s = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(0x0003))  # ETH_P_ALL
s.settimeout(0.2)
stop = []
signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
with open(sys.argv[1], "wb") as out:
    open(sys.argv[2], "w").close()  # capturing from here on
    while not stop:
        try:
            frame = s.recv(1 << 18)
        except (TimeoutError, InterruptedError):
            continue
        out.write(struct.pack(">I", len(frame)) + frame)
        out.flush()
"""


def read_capture(path: Path) -> list[bytes]:
    """The frames ``NetLab.capture`` recorded in ``path``."""
    data, frames, i = Path(path).read_bytes(), [], 0
    while i + 4 <= len(data):
        n = int.from_bytes(data[i:i + 4], "big")
        frames.append(data[i + 4:i + 4 + n])
        i += 4 + n
    return frames


def unavailable() -> str | None:
    """Why network namespaces cannot be built here, or None if they can."""
    if shutil.which("ip") is None:
        return "iproute2's `ip` is not installed"
    if os.geteuid() != 0:
        return "network namespaces need root (CAP_NET_ADMIN)"
    probe = f"vgai-probe-{os.getpid()}"
    r = subprocess.run(["ip", "netns", "add", probe], capture_output=True, text=True)
    if r.returncode != 0:
        return f"`ip netns add` failed: {r.stderr.strip()}"
    subprocess.run(["ip", "netns", "del", probe], capture_output=True)
    return None


@dataclass(frozen=True)
class LabHost:
    """One host of a lab: its namespace, its address, and the router's address on its link."""

    name: str
    netns: str
    address: str
    router_address: str
    veth: str
    """The host's end of its link (inside ``netns``)."""

    @property
    def router_endpoint(self) -> str:
        """The Zenoh endpoint this host connects to."""
        return f"tcp/{self.router_address}:{ROUTER_PORT}"


class NetLab:
    """A router namespace and one namespace per host name; a context manager that removes the
    namespaces (and with them their links) and stops every process it started, pass or fail.

    ``block`` picks the 10.B.0.0/16 the links use (one /24 per host); namespaces are named
    ``<prefix>-<name>``, so two labs with different prefixes and blocks can coexist."""

    def __init__(self, hosts: Sequence[str], prefix: str | None = None, block: int | None = None
                 ) -> None:
        if len(set(hosts)) != len(hosts) or "router" in hosts:
            raise ValueError(f"host names {list(hosts)}: distinct, and not 'router'")
        if len(hosts) > 250:
            raise ValueError(f"{len(hosts)} hosts: one /24 each, at most 250")
        self.prefix = prefix or f"vgai{os.getpid()}"
        self.block = block if block is not None else 100 + os.getpid() % 150
        self.router_ns = f"{self.prefix}-router"
        self.hosts = {h: LabHost(h, f"{self.prefix}-{h}", f"10.{self.block}.{k}.2",
                                 f"10.{self.block}.{k}.1", f"veth{k}h")
                      for k, h in enumerate(hosts, start=1)}
        self._procs: list[subprocess.Popen] = []
        self._made: list[str] = []

    # ------------------------------------------------------------------------- lifecycle
    def __enter__(self) -> NetLab:
        try:
            self._netns(self.router_ns)
            for k, h in enumerate(self.hosts.values(), start=1):
                self._netns(h.netns)
                r_end = f"veth{k}r"
                # create both ends in the router namespace, then move the host's end: no
                # interface ever appears in the machine's own namespace under a clashing name
                self._ip(self.router_ns, "link", "add", r_end, "type", "veth", "peer", "name",
                         h.veth)
                self._ip(self.router_ns, "link", "set", h.veth, "netns", h.netns)
                self._ip(self.router_ns, "addr", "add", f"{h.router_address}/24", "dev", r_end)
                self._ip(h.netns, "addr", "add", f"{h.address}/24", "dev", h.veth)
                self._ip(self.router_ns, "link", "set", r_end, "up")
                self._ip(h.netns, "link", "set", h.veth, "up")
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        stop_all(self._procs)
        self._procs.clear()
        for ns in reversed(self._made):
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)
        self._made.clear()

    # ------------------------------------------------------------------------- use
    @property
    def router_listen(self) -> list[str]:
        """The router's listen endpoints: one per link, on its own address there."""
        return [f"tcp/{h.router_address}:{ROUTER_PORT}" for h in self.hosts.values()]

    def popen(self, where: str, argv: Sequence[str], **kwargs) -> subprocess.Popen:
        """Start ``argv`` inside host ``where``'s namespace (or 'router'); stopped at close."""
        ns = self.router_ns if where == "router" else self.hosts[where].netns
        p = subprocess.Popen(["ip", "netns", "exec", ns, *argv], **kwargs)
        self._procs.append(p)
        return p

    def run(self, where: str, argv: Sequence[str], **kwargs) -> subprocess.CompletedProcess:
        ns = self.router_ns if where == "router" else self.hosts[where].netns
        return subprocess.run(["ip", "netns", "exec", ns, *argv], **kwargs)

    def capture(self, where: str, path: Path, timeout: float = 30.0) -> subprocess.Popen:
        """Record every frame on every interface of ``where``'s namespace (a host, or
        'router': every link) into ``path`` until stopped (``terminate``; the lab's close does
        it), as a wiretap would: each frame a 4-byte big-endian length, then its bytes
        (``read_capture``). An AF_PACKET socket in a Python process (root, as the lab; no
        tcpdump needed). Returns once it is capturing."""
        ready = Path(f"{path}.ready")
        ready.unlink(missing_ok=True)
        p = self.popen(where, [sys.executable, "-c", _CAPTURE, str(path), str(ready)])
        t_end = time.monotonic() + timeout
        while not ready.exists():
            if p.poll() is not None or time.monotonic() > t_end:
                raise RuntimeError(f"capture in {where}: not capturing (exit {p.poll()})")
            time.sleep(0.05)  # until its socket is open
        ready.unlink()
        return p

    def link_bytes(self, host: str) -> tuple[int, int]:
        """(bytes sent, bytes received) by ``host`` on its link to the router so far."""
        h = self.hosts[host]
        stats = Path("/sys/class/net") / h.veth / "statistics"
        out = self.run(host, ["cat", str(stats / "tx_bytes"), str(stats / "rx_bytes")],
                       capture_output=True, text=True, check=True).stdout.split()
        return int(out[0]), int(out[1])

    # ------------------------------------------------------------------------- internals
    def _netns(self, name: str) -> None:
        r = subprocess.run(["ip", "netns", "add", name], capture_output=True, text=True)
        if r.returncode != 0:
            raise RuntimeError(f"ip netns add {name}: {r.stderr.strip()} (a lab with prefix "
                               f"{self.prefix!r} left over? `ip netns del {name}`)")
        self._made.append(name)
        self._ip(name, "link", "set", "lo", "up")

    @staticmethod
    def _ip(ns: str, *args: str) -> None:
        r = subprocess.run(["ip", "-n", ns, *args], capture_output=True, text=True)
        if r.returncode != 0:
            raise RuntimeError(f"ip -n {ns} {' '.join(args)}: {r.stderr.strip()}")
