"""A dependency-free progress bar on stderr for long jobs (generation, training, evaluation)."""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable, Iterator
from typing import TypeVar

T = TypeVar("T")


class Progress:
    """``for x in Progress(items, "eval"): ...`` — redraws one stderr line at most 5 times/s."""

    def __init__(self, items: Iterable[T], label: str, total: int | None = None,
                 enabled: bool | None = None) -> None:
        self.items = items
        self.label = label
        self.total = total if total is not None else (len(items) if hasattr(items, "__len__")
                                                      else None)
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self.done = 0
        self.note = ""
        self._t0 = time.monotonic()
        self._last = 0.0
        self._printed = -1

    def __iter__(self) -> Iterator[T]:
        for item in self.items:
            yield item
            self.done += 1
            self._draw()
        self._draw(final=True)

    def set_note(self, note: str) -> None:
        self.note = note

    def advance(self, k: int = 1) -> None:
        """Count ``k`` more items done (a bar driven by completions, not by iteration)."""
        self.done += k
        self._draw()

    def finish(self) -> None:
        """Draw the final line (what the end of iteration does)."""
        self._draw(final=True)

    def _draw(self, final: bool = False) -> None:
        now = time.monotonic()
        if self.enabled and not final and now - self._last < 0.2:
            return
        self._last = now
        el = now - self._t0
        if self.total:
            frac = self.done / self.total
            bar = "#" * int(24 * frac) + "-" * (24 - int(24 * frac))
            eta = el / frac - el if frac > 0 else 0.0
            line = (f"{self.label} [{bar}] {self.done}/{self.total} {el:.0f}s "
                    f"eta {eta:.0f}s {self.note}")
        else:
            line = f"{self.label} {self.done} {el:.0f}s {self.note}"
        if self.enabled:
            sys.stderr.write("\r" + line[:120].ljust(120) + ("\n" if final else ""))
            sys.stderr.flush()
        elif self._printed != self.done and (
                final or (self.total and self.done % max(1, self.total // 10) == 0)):
            self._printed = self.done
            sys.stderr.write(line + "\n")
