"""A Zenoh router for multi-host runs and compose (a Python session in router mode; no zenohd).

    vgai router --listen tcp/0.0.0.0:7447
    vgai secure init --run r1 --n 8 --hosts 2 --out secrets/r1          # per-run credentials
    vgai router --listen tcp/0.0.0.0:7447 --acl secrets/r1/router/zenoh.json5
    vgai world --connect tcp/ROUTER:7447 --credentials secrets/r1/world/credentials --run r1 ...
    vgai agent --connect tcp/ROUTER:7447 --credentials secrets/r1/agents-0-4/credentials ...

With ``--acl`` the router authenticates every client (user and password, ``--credentials``)
and lets each put and subscribe only where the run's access control allows
(vgai_world/runtime/security.py, docs/RUNTIME.md "Trust model"); a client without valid
credentials is refused at connect.

Across machines, over TLS with mutual authentication (vgai_world/runtime/tls.py):

    vgai secure init --tls --run r1 --n 8 --hosts 2 --out secrets/r1 --router-host 10.0.0.1
    vgai router --acl secrets/r1/router/zenoh.json5        # listens on tls/0.0.0.0:7447
    vgai agent --connect tls/10.0.0.1:7447 --credentials secrets/r1/agents-0-4/credentials ...

Every link is then encrypted, and a client is admitted only with a certificate of the run's CA,
named by its common name in the same rules.
"""

from __future__ import annotations

import argparse
import logging
import signal
import threading
from pathlib import Path

from vgai_world.core.config import ConfigError
from vgai_world.runtime.tls import router_tls
from vgai_world.runtime.transport import Endpoints, add_shared_memory_arg, open_session

log = logging.getLogger(__name__)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help="endpoint to listen on (repeatable; default tcp/0.0.0.0:7447, "
                        "tls/0.0.0.0:7447 with a `vgai secure init --tls` --acl)")
    p.add_argument("--acl", type=Path, default=None, metavar="FILE",
                   help="access control: the router/zenoh.json5 that `vgai secure init` writes "
                        "(rules per user and the user:password dictionary's path); default: "
                        "none, every client may put and subscribe anywhere")
    p.add_argument("--ready-file", type=Path, default=None, metavar="FILE",
                   help="create this file once listening (vgai swarm waits on it); removed "
                        "when the router stops")
    add_shared_memory_arg(p)


def run(args: argparse.Namespace) -> int:
    proto = "tls" if args.acl is not None and router_tls(args.acl) is not None else "tcp"
    ep = Endpoints(mode="router", listen=args.listen or [f"{proto}/0.0.0.0:7447"], acl=args.acl,
                   shared_memory=args.shared_memory)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    with open_session(ep):
        log.info("zenoh router listening on %s, %s (Ctrl-C or SIGTERM stops it)", ep.listen,
                 f"access control {args.acl}" if args.acl else "no access control")
        if args.ready_file is not None:
            try:
                args.ready_file.write_text("ready\n")
            except OSError as e:
                raise ConfigError(f"--ready-file {args.ready_file}: {e.strerror}") from None
        try:
            stop.wait()
        except KeyboardInterrupt:
            pass
        finally:
            if args.ready_file is not None:
                args.ready_file.unlink(missing_ok=True)
    return 0
