"""``EdgeSeries``: one graph per step of an episode, stored as concatenated edge arrays.

Layout (what trajectories, the step loop's record and the saved files hold instead of
(T, N, N) matrices): step t's edges are entries ``ptr[t]:ptr[t + 1]`` of ``recv`` and ``send``
(int32, each step's slice sorted by (recv, send) and duplicate-free as ``core.edges.EdgeList``
requires: edge e is the link send[e] -> recv[e], i.e. dense ``adj[t, recv[e], send[e]]``), and
of ``values`` when the series carries one value per edge (e.g. uint8 ``LinkStatus`` codes;
pairs that are not edges then read ``fill``, 0 = NO_LINK). ``ptr`` is (T + 1,) int64 with
``ptr[0] = 0``. Memory: 8 bytes per edge (9 with uint8 values) instead of N^2 per step.

``to_arrays(prefix)`` / ``from_arrays(prefix, arrays, n)`` are the npz form: keys
``<prefix>_ptr``, ``<prefix>_recv``, ``<prefix>_send`` [, ``<prefix>_values``].
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from vgai_world.core.edges import EdgeList

_ID = np.int32
"""Stored id dtype (N < 2**31)."""


class EdgeSeries:
    """Per-step edge lists on ``n`` agents, appended step by step (see the module docstring)."""

    def __init__(self, n: int, values_dtype: np.dtype | type | None = None,
                 fill: int | float = 0) -> None:
        if n >= 2**31:
            raise ValueError(f"n={n}: edge series store int32 ids (n < 2**31)")
        self.n = int(n)
        self.values_dtype = None if values_dtype is None else np.dtype(values_dtype)
        self.fill = fill
        self._chunks: list[tuple[np.ndarray, np.ndarray, np.ndarray | None]] = []
        self._flat: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None] | None = None

    # ----------------------------------------------------------------------------- building

    def append(self, edges: EdgeList, values: np.ndarray | None = None) -> None:
        """Add the next step's graph (and its per-edge values, if the series has them)."""
        if edges.n != self.n:
            raise ValueError(f"a graph on {edges.n} agents in a series on {self.n}")
        if (values is None) != (self.values_dtype is None):
            raise ValueError("per-edge values: give them iff the series was made with a dtype")
        v = None if values is None else np.asarray(values, dtype=self.values_dtype)
        if v is not None and v.shape != (len(edges),):
            raise ValueError(f"values of shape {v.shape} for {len(edges)} edges")
        self._chunks.append((edges.recv.astype(_ID), edges.send.astype(_ID), v))
        self._flat = None

    @classmethod
    def from_dense(cls, adj: np.ndarray, values: np.ndarray | None = None,
                   fill: int | float = 0) -> EdgeSeries:
        """From (T, N, N) bool graphs, optionally with (T, N, N) values (their non-``fill``
        entries off the graph are dropped)."""
        adj = np.asarray(adj, dtype=bool)
        out = cls(adj.shape[-1], None if values is None else np.asarray(values).dtype, fill)
        for t in range(len(adj)):
            e = EdgeList.from_dense(adj[t])
            out.append(e, None if values is None else e.lookup(values[t]))
        return out

    # ----------------------------------------------------------------------------- reading

    def _arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        if self._flat is None:
            sizes = [len(r) for r, _, _ in self._chunks]
            ptr = np.zeros(len(sizes) + 1, dtype=np.int64)
            np.cumsum(sizes, out=ptr[1:])
            def cat(xs: list[np.ndarray], dt: np.dtype | type) -> np.ndarray:
                return np.concatenate(xs) if xs else np.zeros(0, dt)

            recv = cat([c[0] for c in self._chunks], _ID)
            send = cat([c[1] for c in self._chunks], _ID)
            vals = None if self.values_dtype is None else cat([c[2] for c in self._chunks],
                                                               self.values_dtype)
            self._flat = (ptr, recv, send, vals)
            self._chunks = [(recv[a:b], send[a:b], None if vals is None else vals[a:b])
                            for a, b in zip(ptr[:-1], ptr[1:], strict=True)]
        return self._flat

    @property
    def ptr(self) -> np.ndarray:
        """(T + 1,) int64 offsets of each step's edges."""
        return self._arrays()[0]

    def __len__(self) -> int:
        """Steps T."""
        return len(self._chunks)

    def counts(self) -> np.ndarray:
        """(T,) edges per step."""
        return np.diff(self.ptr)

    @property
    def total(self) -> int:
        """Edges over all steps."""
        return int(self.ptr[-1])

    @property
    def nbytes(self) -> int:
        ptr, recv, send, vals = self._arrays()
        return ptr.nbytes + recv.nbytes + send.nbytes + (0 if vals is None else vals.nbytes)

    def edges(self, t: int) -> EdgeList:
        """Step t's graph."""
        r, s, _ = self._chunks[t]
        return EdgeList(self.n, r.astype(np.int64), s.astype(np.int64))

    @property
    def flat_values(self) -> np.ndarray:
        """(total,) every step's per-edge values, concatenated in step order."""
        vals = self._arrays()[3]
        if vals is None:
            raise ValueError("this edge series carries no per-edge values")
        return vals

    def values(self, t: int) -> np.ndarray:
        """Step t's (E_t,) per-edge values."""
        v = self._chunks[t][2]
        if v is None:
            raise ValueError("this edge series carries no per-edge values")
        return v

    def __getitem__(self, t: int) -> EdgeList:
        return self.edges(t)

    def head(self, steps: int) -> EdgeSeries:
        """The first ``steps`` steps (a copy of the references, not the arrays)."""
        out = EdgeSeries(self.n, self.values_dtype, self.fill)
        out._chunks = list(self._chunks[:steps])
        return out

    def graphs(self) -> EdgeSeries:
        """The same graphs without their per-edge values (shares the arrays)."""
        out = EdgeSeries(self.n)
        out._chunks = [(r, s, None) for r, s, _ in self._chunks]
        return out

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, EdgeSeries) or other.n != self.n or len(other) != len(self):
            return False
        a, b = self._arrays(), other._arrays()
        return all((x is None and y is None) or (x is not None and y is not None
                                                 and np.array_equal(x, y))
                   for x, y in zip(a, b, strict=True))

    __hash__ = None  # type: ignore[assignment]

    def dense(self) -> np.ndarray:
        """(T, N, N): bool graphs, or the per-edge values with ``fill`` elsewhere. O(T N^2)
        memory: small N and tests only."""
        t_len, n = len(self), self.n
        ptr, recv, send, vals = self._arrays()
        step = np.repeat(np.arange(t_len), np.diff(ptr))
        if vals is None:
            out = np.zeros((t_len, n, n), dtype=bool)
            out[step, recv, send] = True
        else:
            out = np.full((t_len, n, n), self.fill, dtype=self.values_dtype)
            out[step, recv, send] = vals
        return out

    # ---------------------------------------------------------------------------- npz form

    def to_arrays(self, prefix: str) -> dict[str, np.ndarray]:
        ptr, recv, send, vals = self._arrays()
        out = {f"{prefix}_ptr": ptr, f"{prefix}_recv": recv, f"{prefix}_send": send}
        if vals is not None:
            out[f"{prefix}_values"] = vals
        return out

    @classmethod
    def from_arrays(cls, prefix: str, arrays: Mapping[str, np.ndarray], n: int,
                    fill: int | float = 0) -> EdgeSeries:
        """Inverse of ``to_arrays``; checks the layout (offsets, id range, per-step order)."""
        try:
            ptr = np.asarray(arrays[f"{prefix}_ptr"], dtype=np.int64)
            recv = np.asarray(arrays[f"{prefix}_recv"]).astype(_ID)
            send = np.asarray(arrays[f"{prefix}_send"]).astype(_ID)
        except KeyError as e:
            raise ValueError(f"edge series {prefix!r}: missing array {e}") from None
        key = f"{prefix}_values"
        vals = np.asarray(arrays[key]) if key in arrays else None
        e = len(recv)
        if (ptr.ndim != 1 or len(ptr) < 1 or ptr[0] != 0 or ptr[-1] != e
                or (np.diff(ptr) < 0).any() or len(send) != e
                or (vals is not None and len(vals) != e)):
            raise ValueError(f"edge series {prefix!r}: offsets and edge arrays do not match")
        if e and (min(recv.min(), send.min()) < 0 or max(recv.max(), send.max()) >= n):
            raise ValueError(f"edge series {prefix!r}: agent ids outside 0..{n - 1}")
        keys = recv.astype(np.int64) * n + send
        step_start = np.zeros(e, dtype=bool)
        step_start[ptr[:-1][ptr[:-1] < e]] = True
        if e > 1 and not ((np.diff(keys) > 0) | step_start[1:]).all():
            raise ValueError(f"edge series {prefix!r}: a step's edges are not sorted by "
                             "(recv, send) without duplicates")
        if e and (recv == send).any():
            raise ValueError(f"edge series {prefix!r}: self-loops")
        out = cls(n, None if vals is None else vals.dtype, fill)
        out._chunks = [(recv[a:b], send[a:b], None if vals is None else vals[a:b])
                       for a, b in zip(ptr[:-1], ptr[1:], strict=True)]
        out._flat = (ptr, recv, send, vals)
        return out
