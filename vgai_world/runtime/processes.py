"""Stopping child processes cleanly: SIGTERM first (so a recorder finishes its file), SIGKILL
only after a grace period. Used by ``vgai swarm`` and the multi-process test harnesses."""

from __future__ import annotations

import subprocess
from collections.abc import Iterable


def stop_all(procs: Iterable[subprocess.Popen], grace: float = 5.0) -> None:
    """Terminate every process still running, wait up to ``grace`` s each, then kill."""
    procs = list(procs)
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(timeout=grace)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
