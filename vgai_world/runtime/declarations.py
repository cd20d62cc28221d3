"""The end of a process's Zenoh declarations (subscribers, publishers, queryables, liveliness
tokens): ``undeclare_all``, which every ``__exit__`` of the runtime uses."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any


def undeclare_all(decls: Iterable[Any]) -> None:
    """Undeclare each of ``decls`` (None entries skipped), in the order given. One whose
    session is already closed has nothing left to undeclare: its error is ignored, so the
    others still go."""
    for d in decls:
        if d is None:
            continue
        try:
            d.undeclare()
        except Exception:  # noqa: BLE001 - a closed session raises; nothing is left to undo
            pass


__all__ = ["undeclare_all"]
