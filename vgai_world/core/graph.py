"""Radio link models (disk, KNN), per-link loss, and the graph shift operator.

Convention: ``adj[i, j]`` is True iff the link (j, i) exists, i.e. agent i can hear agent j
(the paper's [S]_ij != 0 iff (j, i) in E). No self-loops. Topology (``reachable``) is a pure
function of positions; whether a message on an existing link gets through (``delivered``) is a
separate, seeded decision that depends only on (run seed, step, sender, receiver), so every
driver of the same run drops the same packets.
"""

from __future__ import annotations

import numpy as np

from vgai_world.core.config import FlockConfig


def disk_graph(positions: np.ndarray, radius: float) -> np.ndarray:
    """Agents within ``radius`` metres of each other are linked (symmetric)."""
    n = len(positions)
    adj = np.zeros((n, n), dtype=bool)
    from scipy.spatial import cKDTree  # lazy: agent hosts import this module, not scipy
    pairs = cKDTree(positions).query_pairs(radius, output_type="ndarray")
    if len(pairs):
        adj[pairs[:, 0], pairs[:, 1]] = True
        adj[pairs[:, 1], pairs[:, 0]] = True
    return adj


def knn_graph(positions: np.ndarray, k: int, symmetry: str = "none") -> np.ndarray:
    """Agent i hears its k nearest others; ``symmetry`` 'union' or 'mutual' symmetrizes."""
    n = len(positions)
    if not 1 <= k < n:
        raise ValueError(f"k_nn={k} needs 1 <= k < n={n}")
    # k + 1 because each query's own point is among its nearest; drop it (or, if coincident
    # points pushed it out of the list, drop the farthest) so every row keeps exactly k others.
    from scipy.spatial import cKDTree  # lazy: agent hosts import this module, not scipy
    _, idx = cKDTree(positions).query(positions, k=k + 1)
    keep = idx != np.arange(n)[:, None]
    keep[keep.all(axis=1), -1] = False
    adj = np.zeros((n, n), dtype=bool)
    adj[np.repeat(np.arange(n), k), idx[keep]] = True
    if symmetry == "union":
        adj = adj | adj.T
    elif symmetry == "mutual":
        adj = adj & adj.T
    elif symmetry != "none":
        raise ValueError(f"knn symmetry {symmetry!r}: use none, union or mutual")
    return adj


def reachable(positions: np.ndarray, cfg: FlockConfig) -> np.ndarray:
    """The communication graph at these positions under the configured link model."""
    if cfg.comm == "disk":
        return disk_graph(positions, cfg.radius)
    return knn_graph(positions, cfg.k_nn, cfg.knn_symmetry)


_LOSS_SALT = 0x5647_4149  # "VGAI": separates the loss stream from other uses of the seed


def delivered(adj: np.ndarray, seed: int, step: int, loss: float) -> np.ndarray:
    """Links of ``adj`` whose message at ``step`` gets through, each lost with prob. ``loss``.

    The draw for link (sender j -> receiver i) is a pure function of (seed, step, j, i): a
    counter-based hash, so it is the same in-process, in the radio process and on replay.
    """
    if loss <= 0.0:
        return adj.copy()
    n = adj.shape[0]
    recv, send = np.meshgrid(np.arange(n, dtype=np.uint64), np.arange(n, dtype=np.uint64),
                             indexing="ij")
    u = link_uniform(seed, step, send, recv)
    return adj & (u >= loss)


def link_uniform(seed: int, step: int, sender: np.ndarray | int, receiver: np.ndarray | int
                 ) -> np.ndarray:
    """Uniform [0, 1) from a splitmix64 hash of (seed, step, sender, receiver)."""
    with np.errstate(over="ignore"):
        x = np.uint64(_LOSS_SALT) ^ (np.uint64(seed) * np.uint64(0x9E3779B97F4A7C15))
        x = _mix(x + np.uint64(step))
        x = _mix(x + np.asarray(sender, dtype=np.uint64) * np.uint64(0xBF58476D1CE4E5B9))
        x = _mix(x + np.asarray(receiver, dtype=np.uint64) * np.uint64(0x94D049BB133111EB))
    return (x >> np.uint64(11)).astype(np.float64) / float(1 << 53)


def _mix(z: np.ndarray) -> np.ndarray:
    with np.errstate(over="ignore"):
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        return z ^ (z >> np.uint64(31))


def shift_operator(adj: np.ndarray, kind: str = "mean") -> np.ndarray:
    """The GSO S(t) from a (delivered) adjacency: 'adjacency' or row-normalised 'mean'."""
    s = adj.astype(np.float64)
    if kind == "adjacency":
        return s
    if kind == "mean":
        deg = s.sum(axis=1, keepdims=True)
        return np.divide(s, deg, out=np.zeros_like(s), where=deg > 0)
    raise ValueError(f"gso {kind!r}: use adjacency or mean")


def link_weight(kind: str, in_degree: int) -> float:
    """s_ij as agent i computes it locally from how many messages it received."""
    if kind == "adjacency":
        return 1.0
    return 1.0 / in_degree if in_degree > 0 else 0.0
