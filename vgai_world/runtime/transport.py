"""Zenoh session helper: one place that decides modes, endpoints and scouting for every process.

Local runs (``vgai swarm``): the world opens a *router* session listening on an explicit
``tcp/127.0.0.1:PORT``; agent hosts open *client* sessions connecting to it. Multicast scouting is
off everywhere, so nothing is discovered that was not named. Multi-host and compose: run a router
(``vgai router --listen tcp/0.0.0.0:7447``, a Python session in router mode: there is no zenohd
here) and start world and agents with ``--connect tcp/<host>:7447`` (client mode). Peers do not
forward each other's traffic, so every topology here routes through exactly one router.

Access control (``vgai_world.runtime.security``, docs/RUNTIME.md "Trust model"): a router
started with ``Endpoints(acl=FILE)`` (``vgai router --acl``) authenticates every client by
username and password and applies the run's rules; a client presents its own
``credentials`` file (``--credentials``). A client whose endpoints all refuse TCP connections
for ``refused_grace`` seconds fails then (nothing listens there) instead of retrying for
``connect_timeout``; commands wait 3 s by default, ``--connect-timeout S`` for a router that
may still be starting.

TLS (``vgai_world.runtime.tls``, runs that cross machines): a router whose ``acl`` file is a
``vgai secure init --tls`` config listens on ``tls/`` endpoints only and admits a client only
with a certificate of the run's CA; a client whose ``credentials`` file holds PEM blocks (its
key, its certificate, the run CA) connects to ``tls/`` endpoints only, with that certificate.
"""

from __future__ import annotations

import argparse
import errno
import json
import logging
import re
import socket
import time
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

from vgai_world.core.config import ConfigError
from vgai_world.runtime.security import check_router_config, read_credentials
from vgai_world.runtime.tls import (
    apply_client_tls,
    check_tls_router_config,
    is_tls_credentials,
    read_tls_credentials,
    router_tls,
)
from vgai_world.runtime.tls import diagnose as diagnose_tls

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
    refused_grace: float | None = None
    """Seconds of refused TCP connections on every connect endpoint after which a client gives
    up at once (nothing listens there); None: keep retrying for ``connect_timeout``."""
    credentials: Path | None = None
    """This process's ``user:password`` file for an access-controlled router (security.py)."""
    acl: Path | None = None
    """Router only: its access-control config (``security.write_run_secrets``'s
    router/zenoh.json5: access_control and the usrpwd dictionary)."""
    shared_memory: bool = True
    """Zenoh's shared-memory transport (on by default since Zenoh 1.2): between two sessions
    of one machine that both have it, a payload of >= 3 KB
    (``transport/shared_memory/transport_optimization``) travels through /dev/shm, not TCP.
    Off (``--no-shared-memory``) where one machine stands for several (``runtime.netlab``'s
    namespaces share /dev/shm), so every byte crosses the link it would cross between
    machines; on loopback it made no measurable difference (BENCHMARKS.md)."""

    def __post_init__(self) -> None:
        """ConfigError (a ValueError) for a bad mode, a missing or malformed endpoint, a port
        outside 1..65535, a listen address this machine does not have, or an unreadable
        credentials or access-control file."""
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
        tls_client = self.credentials is not None and is_tls_credentials(self.credentials)
        if tls_client:
            read_tls_credentials(self.credentials)  # type: ignore[arg-type]
        elif self.credentials is not None:
            read_credentials(self.credentials)
        plain = [ep for ep in self.connect if not ep.startswith("tls/")]
        if tls_client and plain:
            raise ConfigError(f"--connect {plain[0]}: TLS credentials ({self.credentials}) "
                              f"connect to tls/HOST:PORT endpoints only")
        tls_eps = [ep for ep in self.connect if ep.startswith("tls/")]
        if tls_eps and not tls_client:
            raise ConfigError(f"--connect {tls_eps[0]}: a tls/ endpoint needs --credentials "
                              f"from `vgai secure init --tls` (this process's certificate)")
        if self.acl is not None:
            if self.mode != "router":
                raise ConfigError(f"--acl {self.acl}: only a router enforces access control")
            if router_tls(self.acl) is not None:
                check_tls_router_config(self.acl)
                plain = [ep for ep in self.listen if not ep.startswith("tls/")]
                if plain:
                    raise ConfigError(f"--listen {plain[0]}: --acl {self.acl} is a TLS config; "
                                      f"listen on tls/HOST:PORT endpoints only")
            else:
                check_router_config(self.acl)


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
    if proto not in ("tcp", "tls"):  # tls runs over TCP: the same address and port rules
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


CONNECT_TIMEOUT_S = 30.0
"""How long a command's client keeps trying to reach its router by default."""
REFUSED_GRACE_S = 3.0
"""How long a command's client waits out refused connections by default (nothing listens:
a typo'd port, a router not started); ``--connect-timeout`` raises both."""


EXPRESS = False
"""express=True sends every sample in its own frame at once: ~30 us per put here against ~4 us
with Zenoh's batching, which on loopback adds no measurable latency (BENCHMARKS.md)."""


def publisher_options() -> dict:
    """Options of every runtime publisher: lossless (BLOCK when the queue is full)."""
    return dict(congestion_control=zenoh.CongestionControl.BLOCK, express=EXPRESS)


def zenoh_config(ep: Endpoints) -> zenoh.Config:
    """The session config of ``ep``: on top of the router's access-control file, if any."""
    conf = zenoh.Config.from_file(str(ep.acl)) if ep.acl is not None else zenoh.Config()
    conf.insert_json5("mode", json.dumps(ep.mode))
    conf.insert_json5("scouting/multicast/enabled", "false")
    if not ep.shared_memory:
        conf.insert_json5("transport/shared_memory/enabled", "false")
    conf.insert_json5("listen/endpoints", json.dumps(ep.listen))
    conf.insert_json5("connect/endpoints", json.dumps(ep.connect))
    if ep.connect:
        conf.insert_json5("connect/timeout_ms", json.dumps(int(ep.connect_timeout * 1000)))
        conf.insert_json5("connect/retry", json.dumps(
            {"period_init_ms": 50, "period_max_ms": 500, "period_increase_factor": 2}))
    if ep.mode in ("router", "peer") and ep.acl is None:
        # no run's file to bound message sizes: the per-agent bounds of every run
        from vgai_world.runtime.edge_limits import router_limits

        limits = router_limits("*")
        conf.insert_json5("low_pass_filter", json.dumps(limits["low_pass_filter"]))
        conf.insert_json5("transport/link/rx/max_message_size",
                          json.dumps(limits["transport"]["link"]["rx"]["max_message_size"]))
    if ep.mode == "peer":
        conf.insert_json5("scouting/gossip/enabled", "false")
    if ep.credentials is not None and is_tls_credentials(ep.credentials):
        apply_client_tls(conf, read_tls_credentials(ep.credentials))
    elif ep.credentials is not None:
        user, password = read_credentials(ep.credentials)
        conf.insert_json5("transport/auth/usrpwd/user", json.dumps(user))
        conf.insert_json5("transport/auth/usrpwd/password", json.dumps(password))
    return conf


_RUST_LOCATION = re.compile(r"\s+at\s+\S+\.rs:\d+\.?")


def zenoh_reason(e: Exception) -> str:
    """Zenoh's error message without its Rust source locations."""
    return _RUST_LOCATION.sub("", str(e)).strip()


def nothing_listens(ep: Endpoints) -> str | None:
    """Which endpoint refused every TCP connection for ``ep.refused_grace`` seconds, when all of
    ``ep.connect`` did (then nothing listens there: retrying cannot help); None as soon as one
    accepts, or one fails otherwise (unknown host, no route: a router may still come up)."""
    if ep.refused_grace is None or not ep.connect:
        return None
    targets = []
    for e in ep.connect:
        proto, host, port = check_endpoint(e)
        if proto not in ("tcp", "tls"):  # a TCP probe tells for tls/ too
            return None
        targets.append((e, host, port))
    t_end = time.monotonic() + ep.refused_grace
    while True:
        for _, host, port in targets:
            try:
                socket.create_connection((host, port), timeout=1.0).close()
                return None
            except ConnectionRefusedError:
                continue
            except OSError:
                return None
        if time.monotonic() >= t_end:
            return ", ".join(e for e, _, _ in targets)
        time.sleep(0.1)  # the router may be starting: probe again until the grace is over


def open_session(ep: Endpoints) -> zenoh.Session:
    """Open a session (a context manager: close it when done); ConnectionError with the reason
    and the fix when it cannot connect or listen."""
    log.debug("zenoh %s session listen=%s connect=%s%s", ep.mode, ep.listen, ep.connect,
              " (authenticated)" if ep.credentials is not None else "")
    tls = ep.credentials is not None and is_tls_credentials(ep.credentials)
    hint = ("start the router first (vgai router / vgai world) and check the address" +
            ("; check that --credentials is this run's (the router refuses a certificate its "
             "run's CA did not sign) and that the endpoint's host is one of the router "
             "certificate's names (vgai secure init --tls --router-host)" if tls else
             "; check that --credentials is this run's (a wrong password is refused at connect)"
             if ep.credentials is not None else
             "; an access-controlled router (vgai swarm, vgai router --acl) needs --credentials"))
    refused = nothing_listens(ep)
    if refused is not None:
        raise ConnectionError(f"nothing listens on {refused} (connection refused for "
                              f"{ep.refused_grace:g} s); {hint}")
    try:
        return zenoh.open(zenoh_config(ep))
    except zenoh.ZError as e:
        what = (f"cannot reach a Zenoh router at {', '.join(ep.connect)} within "
                f"{ep.connect_timeout:g} s" if ep.connect else
                f"cannot listen on {', '.join(ep.listen)}")
        if tls and ep.credentials is not None:  # a handshake's verdict beats Zenoh's Timeout
            why = diagnose_tls([check_endpoint(e) for e in ep.connect], ep.credentials)
            if why is not None:
                raise ConnectionError(f"{what}: {why}") from None
        raise ConnectionError(f"{what} ({zenoh_reason(e)}); {hint}") from None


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
    g.add_argument("--connect-timeout", type=float, default=None, metavar="SECONDS",
                   help="seconds to keep trying to reach the router, refused connections "
                        "included (a router still starting); default: 30, but a refused "
                        f"connection (nothing listens) fails after {REFUSED_GRACE_S:g} s")
    g.add_argument("--credentials", type=Path, default=None, metavar="FILE",
                   help="this process's credentials for an access-controlled router, written "
                        "by `vgai secure init` / `vgai swarm` (mode 0600): a USER:PASSWORD "
                        "line, or with `--tls` its key, certificate and the run CA (PEM; "
                        "then --connect tls/HOST:PORT)")
    add_shared_memory_arg(g)


def add_shared_memory_arg(g) -> None:
    """``--shared-memory/--no-shared-memory`` (``Endpoints.shared_memory``)."""
    g.add_argument("--shared-memory", action=argparse.BooleanOptionalAction, default=True,
                   help="Zenoh's shared-memory transport to sessions on this machine (default "
                        "on: payloads >= 3 KB bypass TCP); --no-shared-memory when namespaces "
                        "on one machine stand for several machines (every byte then crosses "
                        "the link)")


def endpoints_from_args(args: argparse.Namespace, default_mode: str) -> Endpoints:
    """The Endpoints of a command's ``--mode/--listen/--connect/--connect-timeout/
    --credentials`` (``add_endpoint_args``)."""
    mode = args.mode
    if mode is None:
        mode = "client" if args.connect and not args.listen else (
            "router" if args.listen and not args.connect else default_mode)
    timeout, grace = CONNECT_TIMEOUT_S, REFUSED_GRACE_S
    if args.connect_timeout is not None:  # asked for: wait that long whatever the failure
        if not args.connect_timeout > 0:
            raise ConfigError(f"--connect-timeout {args.connect_timeout:g}: give a positive "
                              f"number of seconds")
        timeout = grace = args.connect_timeout
    return Endpoints(mode=mode, listen=list(args.listen), connect=list(args.connect),
                     connect_timeout=timeout, refused_grace=grace,
                     credentials=args.credentials,
                     shared_memory=getattr(args, "shared_memory", True))
