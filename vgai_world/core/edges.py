"""``EdgeList``: a directed graph of the radio as sorted edge arrays (CSR), never (N, N).

Contract (every per-step graph of the core: the link model's graph, the delivered graph, the
links a receiver heard):

- ``n`` agents with ids 0..n-1; ``recv`` and ``send`` are (E,) int64 arrays and edge e is the
  link ``send[e] -> recv[e]``: receiver i = recv[e] hears sender j = send[e], i.e. the dense
  adjacency's ``adj[i, j]`` (the paper's [S]_ij != 0 iff (j, i) in E).
- No self-loops, no duplicates, sorted by (recv, send) ascending. That is the order in which
  ``np.nonzero(adj)`` lists the dense matrix's entries (row-major), so a per-edge array lines
  up with ``dense[adj]`` and ``EdgeList.from_dense(adj).lookup(m) == m[adj]``; the edges of
  receiver i are the CSR slice ``indptr[i]:indptr[i + 1]``.
- Per-edge values (weights, ``LinkStatus`` codes, delays) are plain (E,) arrays kept beside an
  ``EdgeList`` in its edge order; ``scatter`` turns them into a dense matrix for small N.

Memory is O(E) (16 bytes per edge) instead of O(N^2): at N = 10,000 with the disk model's ~16
neighbours per agent an edge list is 2.5 MB where a dense bool matrix is 100 MB.
"""

from __future__ import annotations

import numpy as np


class EdgeList:
    """Sorted, duplicate-free edges ``send -> recv`` of a graph on ``n`` agents (see module)."""

    __slots__ = ("n", "recv", "send", "_indptr")

    def __init__(self, n: int, recv: np.ndarray, send: np.ndarray) -> None:
        """Wrap arrays that already follow the contract (sorted, unique, no self-loops); use
        ``from_pairs`` for arbitrary pairs."""
        self.n = int(n)
        self.recv = np.asarray(recv, dtype=np.int64)
        self.send = np.asarray(send, dtype=np.int64)
        if self.recv.shape != self.send.shape or self.recv.ndim != 1:
            raise ValueError(f"recv {self.recv.shape} and send {self.send.shape}: need equal "
                             "(E,) arrays")
        self._indptr: np.ndarray | None = None

    # ------------------------------------------------------------------------- constructors

    @classmethod
    def empty(cls, n: int) -> EdgeList:
        z = np.zeros(0, dtype=np.int64)
        return cls(n, z, z)

    @classmethod
    def from_keys(cls, n: int, keys: np.ndarray) -> EdgeList:
        """From sorted unique keys ``recv * n + send``."""
        keys = np.asarray(keys, dtype=np.int64)
        return cls(n, keys // n, keys % n) if n else cls.empty(0)

    @classmethod
    def from_pairs(cls, n: int, recv: np.ndarray, send: np.ndarray) -> EdgeList:
        """Any (recv, send) pairs: sorted, duplicates and self-loops dropped."""
        recv = np.asarray(recv, dtype=np.int64).reshape(-1)
        send = np.asarray(send, dtype=np.int64).reshape(-1)
        ok = recv != send
        return cls.from_keys(n, np.unique(recv[ok] * n + send[ok]))

    @classmethod
    def from_dense(cls, adj: np.ndarray) -> EdgeList:
        """The nonzero off-diagonal entries of an (n, n) matrix (``adj[i, j]``: i hears j)."""
        adj = np.asarray(adj)
        if adj.ndim != 2 or adj.shape[0] != adj.shape[1]:
            raise ValueError(f"adjacency of shape {adj.shape}: need (n, n)")
        recv, send = np.nonzero(adj)
        ok = recv != send
        return cls(adj.shape[0], recv[ok], send[ok])

    # ----------------------------------------------------------------------------- queries

    def __len__(self) -> int:
        return len(self.recv)

    def __repr__(self) -> str:
        return f"EdgeList(n={self.n}, edges={len(self)})"

    def __eq__(self, other: object) -> bool:
        return (isinstance(other, EdgeList) and self.n == other.n
                and np.array_equal(self.recv, other.recv) and np.array_equal(self.send, other.send))

    __hash__ = None  # type: ignore[assignment]  # mutable arrays inside

    @property
    def keys(self) -> np.ndarray:
        """(E,) int64 ``recv * n + send``, ascending (the sort key of the contract)."""
        return self.recv * self.n + self.send

    @property
    def indptr(self) -> np.ndarray:
        """(n + 1,) int64 CSR row pointer: receiver i's edges are ``indptr[i]:indptr[i + 1]``."""
        if self._indptr is None:
            self._indptr = np.searchsorted(self.recv, np.arange(self.n + 1), side="left")
        return self._indptr

    def in_degree(self) -> np.ndarray:
        """(n,) int64 |N_i|: how many senders receiver i hears."""
        return np.bincount(self.recv, minlength=self.n)

    def out_degree(self) -> np.ndarray:
        """(n,) int64: how many receivers hear sender j."""
        return np.bincount(self.send, minlength=self.n)

    def index_of(self, recv: np.ndarray, send: np.ndarray) -> np.ndarray:
        """Position of each link ``send -> recv`` in this list, -1 where there is none."""
        q = np.asarray(recv, dtype=np.int64) * self.n + np.asarray(send, dtype=np.int64)
        keys = self.keys
        pos = np.searchsorted(keys, q)
        hit = pos < len(keys)
        hit[hit] = keys[pos[hit]] == q[hit]
        return np.where(hit, pos, -1)

    def contains(self, recv: np.ndarray, send: np.ndarray) -> np.ndarray:
        """Bool per query: is ``send -> recv`` an edge (dense ``adj[recv, send]``)?"""
        return self.index_of(recv, send) >= 0

    def lookup(self, dense: np.ndarray) -> np.ndarray:
        """(E,) ``dense[recv, send]`` of an (n, n) matrix, in edge order."""
        return np.asarray(dense)[self.recv, self.send]

    # -------------------------------------------------------------------------- operations

    def select(self, mask: np.ndarray) -> EdgeList:
        """The edges where the (E,) bool ``mask`` holds (order kept, so still sorted)."""
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != self.recv.shape:
            raise ValueError(f"mask of shape {mask.shape} for {len(self)} edges")
        return EdgeList(self.n, self.recv[mask], self.send[mask])

    def transpose(self) -> EdgeList:
        """Every link reversed (dense ``adj.T``)."""
        return EdgeList.from_keys(self.n, np.sort(self.send * self.n + self.recv))

    def union(self, other: EdgeList) -> EdgeList:
        """Dense ``a | b``."""
        self._same_n(other)
        return EdgeList.from_keys(self.n, np.union1d(self.keys, other.keys))

    def intersection(self, other: EdgeList) -> EdgeList:
        """Dense ``a & b``."""
        self._same_n(other)
        return EdgeList.from_keys(self.n, np.intersect1d(self.keys, other.keys,
                                                         assume_unique=True))

    def _same_n(self, other: EdgeList) -> None:
        if other.n != self.n:
            raise ValueError(f"graphs on {self.n} and {other.n} agents")

    # ------------------------------------------------------------------------------- dense

    def dense(self) -> np.ndarray:
        """(n, n) bool adjacency, ``adj[i, j]`` iff i hears j. O(n^2) memory: small n only."""
        adj = np.zeros((self.n, self.n), dtype=bool)
        adj[self.recv, self.send] = True
        return adj

    def scatter(self, values: np.ndarray, fill: float | int = 0,
                dtype: np.dtype | type | None = None) -> np.ndarray:
        """(n, n) matrix with per-edge ``values`` at the edges and ``fill`` elsewhere (small n)."""
        values = np.asarray(values)
        out = np.full((self.n, self.n), fill, dtype=dtype or values.dtype)
        out[self.recv, self.send] = values
        return out

    def segment_sum(self, values: np.ndarray) -> np.ndarray:
        """(n, ...) per-receiver sums of per-edge ``values`` (E, ...): sum over i's senders."""
        values = np.asarray(values, dtype=np.float64)
        flat = values.reshape(len(values), int(np.prod(values.shape[1:], dtype=np.int64)))
        out = np.empty((self.n, flat.shape[1]))
        for c in range(flat.shape[1]):  # bincount: a sequential sum in edge order, fast
            out[:, c] = np.bincount(self.recv, weights=flat[:, c], minlength=self.n)
        return out.reshape(self.n, *values.shape[1:])


def inbox_edges(counts: np.ndarray | list[int]) -> EdgeList:
    """K receivers' inboxes as one graph on K + E nodes: receivers 0..K-1, then node K + e for
    message e of the inboxes concatenated in receiver order (``counts[k]`` messages of
    receiver k), with the edge K + e -> k for each of receiver k's messages.

    What an agent host has is messages, not the team: with each message's sender state (or
    registers) at its node, the team formulas of the in-process rollout (``expert.local_action``,
    ``relative_features``, a GSO) run on this graph unchanged, and receiver k's row sums over
    exactly its own inbox, in inbox order (no node is shared, so no row sees another's)."""
    counts = np.asarray(counts, dtype=np.int64)
    k, e = len(counts), int(counts.sum())
    return EdgeList(k + e, np.repeat(np.arange(k), counts), k + np.arange(e))


def as_edges(adj: EdgeList | np.ndarray) -> EdgeList:
    """An ``EdgeList`` as is; a dense (n, n) adjacency converted (small n)."""
    return adj if isinstance(adj, EdgeList) else EdgeList.from_dense(adj)
