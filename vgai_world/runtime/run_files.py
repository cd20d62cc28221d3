"""The link file a world writes to its ``--out`` next to ``trajectory.npz`` (``Trajectory.save``)
and ``summary.json``: ``links.npz``, its format versions and its reader (``load_links``)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vgai_world.core.edge_series import EdgeSeries
from vgai_world.core.links.codes import LinkStatus

LINKS_FORMAT = 2
"""Version of ``links.npz``. 1 (no ``format`` key): ``status`` as a dense (T, N, N) uint8 array;
2: the same codes as an edge series (``core.edge_series``: keys ``status_ptr``,
``status_recv``, ``status_send``, ``status_values``; pairs off each step's graph are NO_LINK).
Both: ``fallback`` (T, N) bool, ``step_times``, ``relay_times``, ``obs_times``, ``wait_times``
(T,) s [, ``lateness`` (T, N) uint32]. ``load_links`` reads both."""


@dataclass
class LinksFile:
    """A world's ``links.npz``, either format (``load_links``)."""

    links: EdgeSeries
    """Per step: the graph's links with their ``LinkStatus`` codes."""
    arrays: dict[str, np.ndarray]
    """Every other array of the file (``fallback``, the times, ``lateness``)."""

    @property
    def status(self) -> np.ndarray:
        """(T, N, N) uint8 ``LinkStatus`` (dense view, small N)."""
        return self.links.dense()

    def __getitem__(self, key: str) -> np.ndarray:
        return self.status if key == "status" else self.arrays[key]


def load_links(path: Path) -> LinksFile:
    """Read a ``links.npz`` of format 1 or 2; ValueError for a newer format."""
    with np.load(path) as z:
        version = int(z["format"]) if "format" in z.files else 1
        fallback = z["fallback"]
        n = fallback.shape[1]
        if version == 1:
            status = z["status"]
            links = EdgeSeries.from_dense(status != LinkStatus.NO_LINK, status)
        elif version == LINKS_FORMAT:
            links = EdgeSeries.from_arrays("status", z, n)
        else:
            raise ValueError(f"{path}: links.npz format {version}; this vgai reads formats 1 "
                             f"and {LINKS_FORMAT} (a newer vgai wrote it)")
        rest = {k: z[k] for k in z.files if k != "format" and not k.startswith("status")}
    return LinksFile(links, rest)
