"""The graph shift operator S(t) as a sparse matrix: one radio exchange, eq. (6), in O(E).

``sparse_shift(edges, kind)`` turns a step's delivered graph (``vgai_world.core.edges.EdgeList``:
edge e is the link send[e] -> recv[e], sorted by (recv, send)) into a torch sparse CSR (N, N)
float32 matrix with s_ij = ``graph.shift_weights`` (1, or 1 / |N_i| for the 'mean' GSO) at
[recv, send]; ``S @ x`` is then received_i = sum_{j in N_i} s_ij x_j for every agent, with no
(N, N) array anywhere. The CSR rows are the edge list's receiver slices, so the matrix is built
without sorting or copying beyond the dtype casts. Same numbers as the dense
``torch.from_numpy(shift_operator(adj)).float() @ x`` up to float32 summation order.
"""

from __future__ import annotations

import warnings

import numpy as np
import torch

from vgai_world.core.edges import EdgeList
from vgai_world.core.graph import shift_weights


def sparse_shift(edges: EdgeList, kind: str = "mean") -> torch.Tensor:
    """(N, N) float32 sparse CSR S(t) of the delivered graph ``edges`` ('mean' or
    'adjacency')."""
    w = torch.from_numpy(shift_weights(edges, kind).astype(np.float32))
    with warnings.catch_warnings():  # "sparse CSR support is in beta": we use only S @ x
        warnings.filterwarnings("ignore", message="Sparse CSR tensor support is in beta")
        return torch.sparse_csr_tensor(torch.from_numpy(edges.indptr),
                                       torch.from_numpy(edges.send), w, (edges.n, edges.n),
                                       check_invariants=False)


def shift(s: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """S x for a sparse (or dense) S (N, N) and x (N, F); an empty F stays empty."""
    if x.shape[-1] == 0:
        return torch.zeros(s.shape[0], 0, dtype=x.dtype)
    return s @ x
