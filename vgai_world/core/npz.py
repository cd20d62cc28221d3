"""``save_npz``: a compressed ``.npz`` that ``np.load`` reads, written at deflate level 1.

``np.savez_compressed`` deflates at zlib's default level 6, which on the large, high-entropy
arrays of a big swarm (edge ids, float64 states: a 10,000-agent, 100-step trajectory has
~250 MB of them) takes minutes; level 1 is ~5x faster for files a few percent larger. The
layout is exactly numpy's (a ZIP of ``<key>.npy`` members), so readers are unchanged.
"""

from __future__ import annotations

import zipfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np


def save_npz(path: Path | str, arrays: Mapping[str, np.ndarray], level: int = 1) -> None:
    """Write ``arrays`` to ``path`` as a deflate-compressed npz (``np.load`` reads it)."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED,
                         compresslevel=level) as zf:
        for key, value in arrays.items():
            with zf.open(f"{key}.npy", "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(value), allow_pickle=False)
