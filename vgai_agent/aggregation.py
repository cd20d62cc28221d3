"""Robust neighbour aggregation for the GNN controllers (issue 32): a coordinate-wise trimmed
sum in place of the plain sum over a receiver's neighbours.

A GNN agent sums what its neighbours sent: the perfect-state features (sums over neighbours of
v_i - v_j, r_ij/|r_ij|^4, r_ij/|r_ij|^2; ``core.expert.relative_features``) and the registers
it folds with eq. (6). One liar's term enters that sum unbounded (a claimed neighbour 5 cm
away contributes 1/0.05^3 = 8000 to r_ij/|r_ij|^4). ``trimmed_sum(values, indptr, trim)``
drops, per receiver and per coordinate, the ``trim`` largest and ``trim`` smallest terms and
returns |N_i| times the mean of the rest, so its scale is the sum's, the one the network was
trained on; a receiver with at most 2 ``trim`` neighbours takes |N_i| times their median. Up
to ``trim`` liars per neighbourhood then move the aggregate by at most the spread of the
honest terms, not by what they claim. ``trim = 0`` is the plain sum, and the controllers
keep their original code path for it (every shipped number unchanged).
"""

from __future__ import annotations

import numpy as np


def trimmed_sum(values: np.ndarray, indptr: np.ndarray, trim: int) -> np.ndarray:
    """(K, F) robust sums of the (E, F) per-edge ``values`` over the K segments
    ``values[indptr[k]:indptr[k + 1]]`` (a receiver's neighbours; see the module docstring).
    ``trim`` 0 is the plain per-segment sum."""
    values = np.asarray(values, dtype=np.float64)
    indptr = np.asarray(indptr, dtype=np.int64)
    if values.ndim != 2 or len(values) != indptr[-1]:
        raise ValueError(f"values {values.shape} for segments ending at {int(indptr[-1])}: "
                         f"give (E, F) values, E = indptr[-1]")
    if trim < 0:
        raise ValueError(f"trim={trim}: give 0 (the plain sum) or how many extreme terms to "
                         f"drop at each end, e.g. 1")
    k, (e, f) = len(indptr) - 1, values.shape
    counts = np.diff(indptr)
    if trim == 0 or e == 0:
        seg = np.repeat(np.arange(k), counts)
        return np.stack([np.bincount(seg, weights=values[:, c], minlength=k)
                         for c in range(f)], axis=1) if f else np.zeros((k, 0))
    seg = np.repeat(np.arange(k), counts)
    # one receiver's terms in a row of a (K, max |N_i|, F) block, each column sorted at once
    # (NaN pads sort last, as they would in a per-column sort; a GRNN has 402 columns)
    padded = np.full((k, int(counts.max()), f), np.nan)
    padded[seg, np.arange(e) - indptr[seg]] = values
    padded.sort(axis=1)
    rank, n = np.arange(padded.shape[1])[None, :], counts[:, None]
    keep = np.where(n > 2 * trim, (rank >= trim) & (rank < n - trim),
                    (rank == (n - 1) // 2) | (rank == n // 2)) & (rank < n)  # else the median
    kept = keep.sum(axis=1).astype(np.float64)
    scale = np.divide(counts, kept, out=np.zeros(k), where=kept > 0)
    return np.where(keep[:, :, None], padded, 0.0).sum(axis=1) * scale[:, None]


def relative_terms(rij: np.ndarray, dv: np.ndarray) -> np.ndarray:
    """(E, 6) per-neighbour terms of the 6 perfect-state features from each link's r_i - r_j
    and v_i - v_j ((E, 2) each): [v_i - v_j, r_ij/|r_ij|^4, r_ij/|r_ij|^2], a coincident
    neighbour contributing zeros, as ``core.expert.relative_features`` sums them."""
    d2 = np.einsum("ij,ij->i", rij, rij)
    ok = d2 > 0
    inv2 = np.divide(1.0, d2, out=np.zeros_like(d2), where=ok)
    return np.concatenate([dv * ok[:, None], rij * (inv2**2)[:, None], rij * inv2[:, None]],
                          axis=1)
