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
import json
import logging
import socket
from dataclasses import dataclass, field

import zenoh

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
        if self.mode not in MODES:
            raise ValueError(f"zenoh mode {self.mode!r}: use one of {MODES}")
        if self.mode == "client" and not self.connect:
            raise ValueError("client mode needs --connect tcp/HOST:PORT (the router's endpoint)")
        if self.mode == "router" and not self.listen:
            raise ValueError("router mode needs --listen tcp/HOST:PORT")
        for ep in self.listen + self.connect:
            if "/" not in ep:
                raise ValueError(f"endpoint {ep!r}: write it as tcp/HOST:PORT")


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
        raise ConnectionError(
            f"cannot open a zenoh {ep.mode} session (listen={ep.listen}, connect={ep.connect}): "
            f"{e}; is the router up and the port free?") from e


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
