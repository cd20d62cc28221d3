"""A Zenoh router for multi-host runs and compose (a Python session in router mode; no zenohd).

    vgai router --listen tcp/0.0.0.0:7447
    vgai world --connect tcp/ROUTER:7447 --run r1 ... ; vgai agent --connect tcp/ROUTER:7447 ...
"""

from __future__ import annotations

import argparse
import logging
import signal
import threading

from vgai_world.runtime.transport import Endpoints, open_session

log = logging.getLogger(__name__)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help="endpoint to listen on (repeatable; default tcp/0.0.0.0:7447)")


def run(args: argparse.Namespace) -> int:
    ep = Endpoints(mode="router", listen=args.listen or ["tcp/0.0.0.0:7447"])
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    with open_session(ep):
        log.info("zenoh router listening on %s (Ctrl-C or SIGTERM stops it)", ep.listen)
        try:
            stop.wait()
        except KeyboardInterrupt:
            pass
    return 0
