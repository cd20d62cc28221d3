"""The collision-avoidance potential, eq. (4), the centralized expert, eq. (3), and its one-hop
restriction (the position-based controller of Tanner et al. 2003), plus the relative-state
features the perfect-state GNNs consume. Pure numpy, no transport.

With r_ij = r_i - r_j and d = |r_ij| < rho:
  paper:  U = 1/d^2 - log d^2,  -grad_{r_i} U = 2 r_ij (1/d^4 + 1/d^2)   (always repulsive)
  tanner: U = 1/d^2 + log d^2,  -grad_{r_i} U = 2 r_ij (1/d^4 - 1/d^2)   (zero at d = 1)
and U is constant (zero force) for d > rho.
"""

from __future__ import annotations

import numpy as np

from vgai_world.core.edges import EdgeList, as_edges

_SIGN = {"paper": 1.0, "tanner": -1.0}


def potential(d: np.ndarray, rho: float, kind: str = "paper") -> np.ndarray:
    """U as a function of distance d (metres), eq. (4) or the Tanner variant."""
    d = np.asarray(d, dtype=np.float64)
    dc = np.minimum(d, rho)
    return 1.0 / dc**2 - _SIGN[kind] * np.log(dc**2)


def repulsion(
    positions: np.ndarray, rho: float, kind: str = "paper",
    adj: EdgeList | np.ndarray | None = None, scale: float = 1.0
) -> np.ndarray:
    """-sum_j grad_{r_i} U(r_i, r_j) over pairs closer than rho (restricted to the links of
    ``adj``, an ``EdgeList`` or a dense (N, N) bool, if given: the force of j on i counts at i
    iff i hears j).

    Only pairs within rho contribute: over all pairs a KD-tree finds them, O(N log N + pairs);
    restricted to ``adj`` the links themselves are the candidates, O(E) with no tree.
    ``scale`` multiplies the gradient (0.1 in the published code's setting).
    """
    if adj is not None:
        return _repulsion_on(positions, as_edges(adj), rho, kind, scale)
    n = len(positions)
    out = np.zeros((n, 2))
    from scipy.spatial import cKDTree  # lazy: agent hosts import this module, not scipy
    pairs = cKDTree(positions).query_pairs(rho, output_type="ndarray")
    if len(pairs) == 0:
        return out
    i, j = pairs[:, 0], pairs[:, 1]
    rij = positions[i] - positions[j]
    d2 = np.einsum("ij,ij->i", rij, rij)
    # Coincident agents give no defined direction; treat the pair as exerting no force.
    d2 = np.where(d2 > 0, d2, np.inf)
    f = 2.0 * rij * (1.0 / d2**2 + _SIGN[kind] / d2)[:, None]
    if scale != 1.0:
        f = scale * f
    np.add.at(out, i, f)
    np.add.at(out, j, -f)
    return out


def _repulsion_on(positions: np.ndarray, edges: EdgeList, rho: float, kind: str,
                  scale: float = 1.0) -> np.ndarray:
    """``repulsion`` over the links of ``edges``: at receiver i the force of every sender j it
    hears with 0 < |r_ij| <= rho, summed per receiver in edge order."""
    i, j = edges.recv, edges.send
    rij = positions[i] - positions[j]
    d2 = np.einsum("ij,ij->i", rij, rij)
    near = (d2 <= rho * rho) & (d2 > 0)
    d2n = d2[near]
    f = 2.0 * rij[near] * (1.0 / d2n**2 + _SIGN[kind] / d2n)[:, None]
    if scale != 1.0:
        f = scale * f
    return edges.select(near).segment_sum(f)


def centralized_action(
    positions: np.ndarray, velocities: np.ndarray, rho: float, kind: str = "paper",
    scale: float = 1.0
) -> np.ndarray:
    """Eq. (3): u_i = -sum_j (v_i - v_j) - scale * sum_j grad U, over all agents
    (unsaturated)."""
    n = len(velocities)
    consensus = -(n * velocities - velocities.sum(axis=0, keepdims=True))
    return consensus + repulsion(positions, rho, kind, scale=scale)


def local_action(
    positions: np.ndarray,
    velocities: np.ndarray,
    adj: EdgeList | np.ndarray,
    rho: float,
    kind: str = "paper",
    scale: float = 1.0,
) -> np.ndarray:
    """Eq. (3) restricted to one-hop neighbours: agent i sums only over the senders j it hears
    (``adj``: the delivered graph as an ``EdgeList``, or dense (N, N) bool). O(N log N + E)."""
    edges = as_edges(adj)
    deg = edges.in_degree().astype(np.float64)[:, None]
    consensus = -(deg * velocities - edges.segment_sum(velocities[edges.send]))
    return consensus + repulsion(positions, rho, kind, adj=edges, scale=scale)


def local_action_one(
    r_i: np.ndarray,
    v_i: np.ndarray,
    r_nbrs: np.ndarray,
    v_nbrs: np.ndarray,
    rho: float,
    kind: str = "paper",
    scale: float = 1.0,
) -> np.ndarray:
    """The position-based controller as agent i computes it from its neighbours' states."""
    u = -(len(v_nbrs) * v_i - v_nbrs.sum(axis=0)) if len(v_nbrs) else np.zeros(2)
    if len(r_nbrs):
        rij = r_i - r_nbrs
        d = np.sqrt(np.einsum("ij,ij->i", rij, rij))
        close = (d <= rho) & (d > 0)
        d2 = d[close] ** 2
        f = 2.0 * rij[close] * (1.0 / d2**2 + _SIGN[kind] / d2)[:, None]
        if scale != 1.0:
            f = scale * f
        u = u + f.sum(axis=0)
    return u


def relative_features(
    positions: np.ndarray, velocities: np.ndarray, adj: EdgeList | np.ndarray
) -> np.ndarray:
    """The 6 perfect-state features per agent (Tolstaya et al.): sums over neighbours j of
    v_i - v_j, r_ij/|r_ij|^4 and r_ij/|r_ij|^2, each per axis. Returns (N, 6) float64.

    ``adj``: the delivered graph (``EdgeList``, or dense (N, N) bool); O(E) work and memory.
    A coincident neighbour (r_ij = 0) contributes nothing."""
    n = len(positions)
    edges = as_edges(adj)
    i, j = edges.recv, edges.send
    rij = positions[i] - positions[j]
    d2 = np.einsum("ij,ij->i", rij, rij)
    ok = d2 > 0
    inv2 = np.divide(1.0, d2, out=np.zeros_like(d2), where=ok)
    dv = (velocities[i] - velocities[j]) * ok[:, None]
    out = np.empty((n, 6))
    out[:, 0:2] = edges.segment_sum(dv)
    out[:, 2:4] = edges.segment_sum(rij * (inv2**2)[:, None])
    out[:, 4:6] = edges.segment_sum(rij * inv2[:, None])
    return out


def relative_features_one(
    r_i: np.ndarray, v_i: np.ndarray, r_nbrs: np.ndarray, v_nbrs: np.ndarray
) -> np.ndarray:
    """The same 6 features as agent i computes them from its neighbours' states."""
    out = np.zeros(6)
    if len(r_nbrs) == 0:
        return out
    rij = r_i - r_nbrs
    d2 = np.einsum("ij,ij->i", rij, rij)
    ok = d2 > 0
    rij, d2 = rij[ok], d2[ok]
    out[0:2] = (v_i - v_nbrs[ok]).sum(axis=0)
    out[2:4] = (rij / (d2**2)[:, None]).sum(axis=0)
    out[4:6] = (rij / d2[:, None]).sum(axis=0)
    return out


class CentralizedController:
    """The expert, eq. (3): sees every agent's state (the one documented exception)."""

    name = "centralized"
    needs_images = False
    decentralized = False

    def __init__(self, rho: float, kind: str = "paper", scale: float = 1.0) -> None:
        self.rho, self.kind, self.scale = rho, kind, scale

    @classmethod
    def from_config(cls, cfg) -> CentralizedController:  # cfg: FlockConfig
        """The expert of ``cfg``'s setting (cut-off, potential and gradient scale in use)."""
        return cls(cfg.cutoff, cfg.potential_kind, cfg.grad_scale)

    def reset(self, n: int) -> None:
        pass

    def act(self, step) -> np.ndarray:  # step: StepInput
        return centralized_action(step.positions, step.velocities, self.rho, self.kind,
                                  self.scale)
