"""Who can hear whom by geometry alone: the disk and KNN graphs of a set of positions, as
``EdgeList`` s built with a KD-tree (O(N log N + E)). A leaf: the flock's graph
(``graph.reachable_edges``) and the link models (the medium's hearing range) both build on it
without importing each other.

Convention: the edge (receiver i, sender j) exists iff i can hear j. No self-loops.
"""

from __future__ import annotations

import numpy as np

from vgai_world.core.edges import EdgeList


def disk_edges(positions: np.ndarray, radius: float) -> EdgeList:
    """Agents within ``radius`` metres of each other are linked (symmetric), by a KD-tree:
    O(N log N + E)."""
    n = len(positions)
    from scipy.spatial import cKDTree  # lazy: agent hosts import this module, not scipy
    pairs = cKDTree(positions).query_pairs(radius, output_type="ndarray")
    if not len(pairs):
        return EdgeList.empty(n)
    i, j = pairs[:, 0].astype(np.int64), pairs[:, 1].astype(np.int64)
    return EdgeList.from_keys(n, np.sort(np.concatenate([i * n + j, j * n + i])))


def knn_edges(positions: np.ndarray, k: int, symmetry: str = "none") -> EdgeList:
    """Agent i hears its k nearest others; ``symmetry`` 'union' or 'mutual' symmetrizes."""
    n = len(positions)
    if not 1 <= k < n:
        raise ValueError(f"k_nn={k} needs 1 <= k < n={n}")
    if symmetry not in ("none", "union", "mutual"):
        raise ValueError(f"knn symmetry {symmetry!r}: use none, union or mutual")
    # k + 1 because each query's own point is among its nearest; drop it (or, if coincident
    # points pushed it out of the list, drop the farthest) so every row keeps exactly k others.
    from scipy.spatial import cKDTree  # lazy: agent hosts import this module, not scipy
    _, idx = cKDTree(positions).query(positions, k=k + 1)
    keep = idx != np.arange(n)[:, None]
    keep[keep.all(axis=1), -1] = False
    recv = np.repeat(np.arange(n, dtype=np.int64), k)
    send = idx[keep].astype(np.int64)
    # each row's k senders are distinct, so the keys are unique: sort them by (recv, send)
    edges = EdgeList.from_keys(n, np.sort(recv * n + send))
    if symmetry == "union":
        return edges.union(edges.transpose())
    if symmetry == "mutual":
        return edges.intersection(edges.transpose())
    return edges
