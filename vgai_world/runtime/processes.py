"""Stopping child processes cleanly: SIGTERM first (so a recorder finishes its file), SIGKILL
only after a grace period. Used by ``vgai swarm`` and the multi-process test harnesses."""

from __future__ import annotations

import logging
import signal
import subprocess
import threading
from collections.abc import Iterable

log = logging.getLogger(__name__)


def stop_all(procs: Iterable[subprocess.Popen], grace: float = 5.0, wait_first: float = 0.0
             ) -> list[int]:
    """Give every process ``wait_first`` s to exit by itself, then SIGTERM those still
    running, wait up to ``grace`` s each, then SIGKILL; returns their exit statuses."""
    procs = list(procs)
    for p in procs:
        if wait_first > 0:
            try:
                p.wait(timeout=wait_first)
            except subprocess.TimeoutExpired:
                log.warning("process %s still running after %g s; sending SIGTERM",
                            " ".join(map(str, p.args))[:120], wait_first)
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(timeout=grace)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
    return [p.returncode for p in procs]


def catch_stop_signals(stop: threading.Event) -> None:
    """From now on SIGTERM and SIGINT set ``stop`` instead of ending the process (main thread
    only): what is left to do (finishing a file, closing a session) is not cut short."""
    for s in (signal.SIGTERM, signal.SIGINT):
        signal.signal(s, lambda *_: stop.set())


def hold(seconds: float, stop: threading.Event) -> None:
    """--exit-delay: wait up to ``seconds``, or until ``stop`` is set (a stop signal)."""
    if seconds > 0 and not stop.is_set():
        log.info("run over; waiting up to %g s to be stopped (--exit-delay)", seconds)
        stop.wait(seconds)


EXIT_DELAY_HELP = ("once the run is over, stay up this long or until SIGTERM / SIGINT before "
                   "exiting (status unchanged), so that under `docker compose up "
                   "--exit-code-from world` the world exits first and decides the run's status "
                   "(default 0)")
"""Help of the --exit-delay flag of `vgai agent` and `vgai record`."""
