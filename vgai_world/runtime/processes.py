"""Stopping child processes cleanly: SIGTERM first (so a recorder finishes its file), SIGKILL
only after a grace period. Used by ``vgai swarm`` and the multi-process test harnesses."""

from __future__ import annotations

import logging
import subprocess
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
