"""The flock's communication graph (its topology: disk, KNN, ...), per-link loss, and the graph
shift operator.

Convention: ``adj[i, j]`` is True iff the link (j, i) exists, i.e. agent i can hear agent j
(the paper's [S]_ij != 0 iff (j, i) in E). No self-loops. Graphs are built and held as
``EdgeList`` s (``core.edges``: sorted (receiver, sender) arrays, O(E) memory, KD-tree
construction); the ``*_graph`` / ``reachable`` / ``delivered`` / ``shift_operator`` functions
are their dense (N, N) forms for small N and tests. The topology (``reachable``: the builder
``FlockConfig.comm`` names in ``topology.TOPOLOGIES``) is a pure function of positions; whether
a message on an existing link gets through (``delivered``) is a separate, seeded decision that
depends only on (run seed, step, sender, receiver), so every driver of the same run drops the
same packets.
"""

from __future__ import annotations

import numpy as np

from vgai_world.core.config import FlockConfig
from vgai_world.core.edges import EdgeList
from vgai_world.core.hashing import link_uniform
from vgai_world.core.topology import disk_edges, knn_edges, topology

__all__ = ["delivered", "delivered_mask", "disk_edges", "disk_graph", "knn_edges", "knn_graph",
           "link_uniform", "link_weight", "reachable", "reachable_edges", "shift_operator",
           "shift_weights"]


def reachable_edges(positions: np.ndarray, cfg: FlockConfig) -> EdgeList:
    """The communication graph at these positions under the configured topology
    (``cfg.comm``, looked up in ``topology.TOPOLOGIES``)."""
    return topology(cfg.comm).build(positions, cfg)


def disk_graph(positions: np.ndarray, radius: float) -> np.ndarray:
    """Dense (N, N) form of ``disk_edges`` (small N)."""
    return disk_edges(positions, radius).dense()


def knn_graph(positions: np.ndarray, k: int, symmetry: str = "none") -> np.ndarray:
    """Dense (N, N) form of ``knn_edges`` (small N)."""
    return knn_edges(positions, k, symmetry).dense()


def reachable(positions: np.ndarray, cfg: FlockConfig) -> np.ndarray:
    """Dense (N, N) form of ``reachable_edges`` (small N)."""
    return reachable_edges(positions, cfg).dense()


def delivered_mask(edges: EdgeList, seed: int, step: int, loss: float) -> np.ndarray:
    """(E,) bool: which links of ``edges`` get their message through at ``step``, each lost
    with prob. ``loss``.

    The draw for link (sender j -> receiver i) is a pure function of (seed, step, j, i): a
    counter-based hash, so it is the same in-process, in the radio process and on replay, and
    the same whether the graph is held as edges or as a dense matrix.
    """
    if loss <= 0.0:
        return np.ones(len(edges), dtype=bool)
    u = link_uniform(seed, step, edges.send.astype(np.uint64), edges.recv.astype(np.uint64))
    return u >= loss


def delivered(adj: np.ndarray, seed: int, step: int, loss: float) -> np.ndarray:
    """Dense form of ``delivered_mask``: the links of ``adj`` whose message gets through."""
    edges = EdgeList.from_dense(adj)
    out = np.zeros_like(np.asarray(adj, dtype=bool))
    out[edges.recv, edges.send] = delivered_mask(edges, seed, step, loss)
    return out


def shift_weights(edges: EdgeList, kind: str = "mean") -> np.ndarray:
    """(E,) float64 s_ij of the GSO S(t) at each edge of a (delivered) graph: 'adjacency' (1)
    or row-normalised 'mean' (1 / |N_i|); the sparse form of ``shift_operator``, the same
    numbers (``edges.scatter(shift_weights(edges)) == shift_operator(edges.dense())``)."""
    if kind == "adjacency":
        return np.ones(len(edges))
    if kind == "mean":
        return 1.0 / edges.in_degree().astype(np.float64)[edges.recv]
    raise ValueError(f"gso {kind!r}: use adjacency or mean")


def shift_operator(adj: np.ndarray, kind: str = "mean") -> np.ndarray:
    """The dense (N, N) GSO S(t) from a (delivered) adjacency: 'adjacency' or row-normalised
    'mean' (small N; ``shift_weights`` is the sparse form)."""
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
