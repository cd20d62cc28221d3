"""How many threads a part of the step may use: the renderer's drawing threads and the in-process
CNN's row chunks (one per core, so that a step's two heavy halves each use every core)."""

from __future__ import annotations

import os

MAX_WORKER_THREADS = 4
"""Default cap: past it the per-call set-up, not the cores, is what is left (BENCHMARKS.md)."""


def cores() -> int:
    """CPUs this process may run on (its affinity set; the CPU count where that is unknown)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def worker_threads(var: str, default: int | None = None) -> int:
    """``$var`` if set (an integer >= 1), else ``default``, else one thread per core, at most
    ``MAX_WORKER_THREADS``; ValueError, naming the variable, for anything else."""
    raw = os.environ.get(var, "").strip()
    if raw:
        try:
            n = int(raw)
        except ValueError:
            n = 0
        if n < 1:
            raise ValueError(f"{var}={raw!r}: give an integer >= 1 (1: the calling thread "
                             f"only)")
        return n
    if default is not None:
        return default
    return max(1, min(cores(), MAX_WORKER_THREADS))
