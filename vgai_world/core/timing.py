"""Wall time per named phase of a step loop: where a run's milliseconds go (``--profile``).

``PhaseTimes`` adds up ``time.perf_counter`` intervals under a name; it costs ~1 us per phase,
so the world, the renderer and the agent hosts keep one always, and a run's profile
(``vgai swarm --profile``, bench/profile_vision.py) reads them at the end as milliseconds per
step. Phases of one process may nest (the renderer's ``draw`` inside the world's ``render``):
a report says which phases add up to which.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager


class PhaseTimes:
    """Seconds and counts per phase name, in the order the phases first ran."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self.calls: dict[str, int] = {}

    def add(self, name: str, seconds: float) -> None:
        self.seconds[name] = self.seconds.get(name, 0.0) + seconds
        self.calls[name] = self.calls.get(name, 0) + 1

    @contextmanager
    def time(self, name: str) -> Iterator[None]:
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.add(name, time.perf_counter() - t0)

    def merge(self, other: PhaseTimes, prefix: str = "") -> None:
        """Add ``other``'s phases, named ``prefix + name``."""
        for name, s in other.seconds.items():
            self.seconds[prefix + name] = self.seconds.get(prefix + name, 0.0) + s
            self.calls[prefix + name] = self.calls.get(prefix + name, 0) + other.calls[name]

    def reset(self) -> None:
        self.seconds.clear()
        self.calls.clear()

    def per_step_ms(self, steps: int) -> dict[str, float]:
        """Milliseconds per step of each phase over ``steps`` steps."""
        return {k: 1e3 * s / max(steps, 1) for k, s in self.seconds.items()}
