"""Zenoh session helper: one place that decides modes, endpoints and scouting for every process.

Local runs (``vgai swarm``): the world opens a *router* session listening on an explicit
``tcp/127.0.0.1:PORT``; agent hosts open *client* sessions connecting to it. Multicast scouting is
off everywhere, so nothing is discovered that was not named. Multi-host and compose: run a router
(``vgai router --listen tcp/0.0.0.0:7447``, a Python session in router mode: there is no zenohd
here) and start world and agents with ``--connect tcp/<host>:7447`` (client mode). Peers do not
forward each other's traffic, so every topology here routes through exactly one router.
"""

from __future__ import annotations

import argparse
import errno
import json
import logging
import socket
from dataclasses import dataclass, field

import zenoh

from vgai_world.core.config import ConfigError

log = logging.getLogger(__name__)

MODES = ("router", "peer", "client")


@dataclass
class Endpoints:
    """How a process joins the Zenoh network."""

    mode: str = "client"
    """'router' (listens and routes), 'peer' or 'client' (connects to a router)."""
    listen: list[str] = field(default_factory=list)
    """Endpoints to listen on, e.g. tcp/127.0.0.1:7447."""
    connect: list[str] = field(default_factory=list)
    """Endpoints to connect to, e.g. tcp/10.0.0.2:7447."""
    connect_timeout: float = 30.0
    """Seconds a client keeps retrying its connect endpoints before giving up."""

    def __post_init__(self) -> None:
        """ConfigError (a ValueError) for a bad mode, a missing or malformed endpoint, a port
        outside 1..65535, or a listen address this machine does not have."""
        if self.mode not in MODES:
            raise ConfigError(f"zenoh mode {self.mode!r}: use one of {MODES}")
        if self.mode == "client" and not self.connect:
            raise ConfigError("client mode needs --connect tcp/HOST:PORT (the router's endpoint)")
        if self.mode == "router" and not self.listen:
            raise ConfigError("router mode needs --listen tcp/HOST:PORT")
        for ep in self.listen + self.connect:
            check_endpoint(ep)
        for ep in self.listen:
            check_listen(ep)


def check_endpoint(ep: str) -> tuple[str, str, int]:
    """(protocol, host, port) of ``tcp/HOST:PORT`` (also udp, tls, quic; IPv6 in brackets);
    ConfigError saying how to write it otherwise."""
    proto, sep, addr = ep.partition("/")
    host, colon, port = addr.split("#", 1)[0].rpartition(":")
    if not sep or proto not in ("tcp", "udp", "tls", "quic", "ws") or not colon or not host:
        raise ConfigError(f"endpoint {ep!r}: write it as tcp/HOST:PORT, e.g. tcp/127.0.0.1:7447")
    if not port.isdigit() or not 1 <= int(port) <= 65535:
        raise ConfigError(f"endpoint {ep!r}: port {port!r} is not in 1..65535")
    return proto, host.strip("[]"), int(port)


def check_listen(ep: str) -> None:
    """ConfigError if this machine cannot listen on ``ep``: an address it does not have (e.g. a
    typo, or another host's IP) or a port already in use. Only tcp endpoints are probed."""
    proto, host, port = check_endpoint(ep)
    if proto != "tcp":
        return
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except socket.gaierror as e:
        raise ConfigError(f"--listen {ep}: cannot resolve {host!r} ({e}); give an address of "
                          f"this machine, e.g. tcp/127.0.0.1:{port} or tcp/0.0.0.0:{port}"
                          ) from None
    family, _, _, _, sockaddr = infos[0]
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(sockaddr)
        except OSError as e:
            if e.errno == errno.EADDRINUSE:
                raise ConfigError(f"--listen {ep}: port {port} is already in use; pick another "
                                  f"port or stop the process that holds it") from None
            raise ConfigError(f"--listen {ep}: {host} is not an address of this machine "
                              f"({e.strerror}); use tcp/127.0.0.1:{port} (this machine only) or "
                              f"tcp/0.0.0.0:{port} (every interface)") from None


EXPRESS = False
"""express=True sends every sample in its own frame at once: ~30 us per put here against ~4 us
with Zenoh's batching, which on loopback adds no measurable latency (BENCHMARKS.md)."""


def publisher_options() -> dict:
    """Options of every runtime publisher: lossless (BLOCK when the queue is full)."""
    return dict(congestion_control=zenoh.CongestionControl.BLOCK, express=EXPRESS)


def zenoh_config(ep: Endpoints) -> zenoh.Config:
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(ep.mode))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("listen/endpoints", json.dumps(ep.listen))
    conf.insert_json5("connect/endpoints", json.dumps(ep.connect))
    if ep.connect:
        conf.insert_json5("connect/timeout_ms", json.dumps(int(ep.connect_timeout * 1000)))
        conf.insert_json5("connect/retry", json.dumps(
            {"period_init_ms": 50, "period_max_ms": 500, "period_increase_factor": 2}))
    if ep.mode == "peer":
        conf.insert_json5("scouting/gossip/enabled", "false")
    return conf


def open_session(ep: Endpoints) -> zenoh.Session:
    """Open a session (a context manager: close it when done)."""
    log.debug("zenoh %s session listen=%s connect=%s", ep.mode, ep.listen, ep.connect)
    try:
        return zenoh.open(zenoh_config(ep))
    except zenoh.ZError as e:
        first = str(e).split("  at ")[0]  # drop zenoh's Rust source location
        what = (f"cannot reach a Zenoh router at {', '.join(ep.connect)} within "
                f"{ep.connect_timeout:g} s" if ep.connect else
                f"cannot listen on {', '.join(ep.listen)}")
        raise ConnectionError(f"{what} ({first}); start the router first (vgai router / vgai "
                              f"world), check the address, and for an access-controlled router "
                              f"the --credentials file") from None


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that was free a moment ago (the OS picks it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def add_endpoint_args(parser: argparse.ArgumentParser, default_mode: str) -> None:
    g = parser.add_argument_group("zenoh")
    g.add_argument("--mode", choices=MODES, default=None,
                   help=f"session mode (default: {default_mode}; client when --connect is given "
                        f"and router when only --listen is)")
    g.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help="listen endpoint, e.g. tcp/127.0.0.1:7447 (repeatable)")
    g.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="router endpoint to connect to, e.g. tcp/host:7447 (repeatable)")


def endpoints_from_args(args: argparse.Namespace, default_mode: str) -> Endpoints:
    mode = args.mode
    if mode is None:
        mode = "client" if args.connect and not args.listen else (
            "router" if args.listen and not args.connect else default_mode)
    return Endpoints(mode=mode, listen=list(args.listen), connect=list(args.connect))
