"""Wall time per named phase of a step loop: where a run's milliseconds go (``--profile``).

``PhaseTimes`` adds up ``time.perf_counter`` intervals under a name; it costs ~1 us per phase,
so the world, the renderer and the agent hosts keep one always, and a run's profile
(``vgai swarm --profile``, bench/perf/vision_speed.py) reads them at the end as milliseconds per
step. Phases of one process may nest (the renderer's ``draw`` inside the world's ``render``):
a report says which phases add up to which.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager


class PhaseTimes:
    """Seconds per phase name, in the order the phases first ran."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}

    def add(self, name: str, seconds: float) -> None:
        self.seconds[name] = self.seconds.get(name, 0.0) + seconds

    @contextmanager
    def time(self, name: str) -> Iterator[None]:
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.add(name, time.perf_counter() - t0)

    def reset(self) -> None:
        self.seconds.clear()

    def per_step_ms(self, steps: int) -> dict[str, float]:
        """Milliseconds per step of each phase over ``steps`` steps."""
        return {k: 1e3 * s / max(steps, 1) for k, s in self.seconds.items()}
