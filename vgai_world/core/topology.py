"""Topologies: who can hear whom by geometry alone. A topology turns the agents' positions
into the flock's communication graph (an ``EdgeList``), before any impairment of the radio
(path loss, medium, delay: ``links.impairments``) decides what gets through. The built-in ones
are the disk (``DISK``: every pair within ``FlockConfig.radius``) and the K nearest neighbours
(``KNN``), both built with a KD-tree (O(N log N + E)).

``TOPOLOGIES`` holds one ``Topology`` per name that ``FlockConfig.comm`` may take;
``register_topology`` adds one (tests/world/test_topologies.py registers a toy ring from a module
of its own), ``graph.reachable_edges`` builds the configured one, and ``FlockConfig.validate``
refuses any other name. A leaf: the flock's graph (``graph``), the config and the link models
(the medium's hearing range) all build on it without importing each other, so a builder takes
the ``FlockConfig`` without this module importing it.

Convention: the edge (receiver i, sender j) exists iff i can hear j. No self-loops.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from vgai_world.core.edges import EdgeList
from vgai_world.core.fields import ConfigError

DISK = "disk"
"""The disk topology's name (``FlockConfig.comm``): agents within ``radius`` metres."""
KNN = "knn"
"""The KNN topology's name (``FlockConfig.comm``): each agent hears its ``k_nn`` nearest."""


@dataclass(frozen=True)
class Topology:
    """One topology: its name (a value of ``FlockConfig.comm``) and how to build its graph."""

    name: str
    build: Callable[[np.ndarray, Any], EdgeList]
    """(positions (N, 2), the ``FlockConfig``) -> the graph at those positions. A pure
    function of its inputs: every driver builds the same graph from the same positions."""
    doc: str
    """One line for help texts and docs."""
    reads: tuple[str, ...] = ()
    """The ``FlockConfig`` fields ``build`` reads besides ``n`` (its parameters)."""
    check: Callable[[Any], None] | None = None
    """Raises ``ConfigError`` for a ``FlockConfig`` this topology cannot build (run by
    ``FlockConfig.validate`` when ``comm`` names it); None: every valid config is fine."""
    degree: Callable[[Any, float], float] | None = None
    """(config, margin) -> links per agent to plan memory for (``runtime_config``); None:
    N - 1, the most there can be."""

    def expected_degree(self, cfg: Any, margin: float) -> float:
        """Links per agent a run of ``cfg`` should plan memory for (at most N - 1)."""
        return float(cfg.n - 1) if self.degree is None else self.degree(cfg, margin)


TOPOLOGIES: dict[str, Topology] = {}
"""Every topology ``FlockConfig.comm`` may name, in the order they were registered."""


def register_topology(topology: Topology) -> Topology:
    """Add (or replace) a topology; its name is then a valid ``FlockConfig.comm``."""
    TOPOLOGIES[topology.name] = topology
    return topology


def unregister_topology(name: str) -> None:
    """Remove a topology (a test's toy one)."""
    TOPOLOGIES.pop(name, None)


def topology(name: str) -> Topology:
    """The topology called ``name``; a one-line ConfigError naming the registered ones."""
    try:
        return TOPOLOGIES[name]
    except (KeyError, TypeError):
        raise ConfigError(f"comm={name!r}: unknown topology; use one of "
                          f"{tuple(TOPOLOGIES)}") from None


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


def _disk(positions: np.ndarray, cfg: Any) -> EdgeList:
    return disk_edges(positions, cfg.radius)


def _knn(positions: np.ndarray, cfg: Any) -> EdgeList:
    if cfg.published:
        # The published code keeps the neighbours strictly closer than the K-th nearest other
        # (its threshold is the (K+1)-th smallest distance of a row that holds the agent's own
        # zero), i.e. the K - 1 nearest, then symmetrizes with sign(A + A^T).
        return knn_edges(positions, cfg.k_nn - 1, "union")
    return knn_edges(positions, cfg.k_nn, cfg.knn_symmetry)


def _check_knn(cfg: Any) -> None:
    if cfg.k_nn >= cfg.n:
        raise ConfigError(f"k_nn={cfg.k_nn} with n={cfg.n}: an agent has only "
                          f"n-1={cfg.n - 1} others; pass --k-nn below {cfg.n}")
    if cfg.published and cfg.k_nn < 2:
        raise ConfigError(f"k_nn={cfg.k_nn} with dynamics=published-code: its KNN rule "
                          f"links the k_nn - 1 nearest, so pass --k-nn 2 or more")


def _disk_degree(cfg: Any, margin: float) -> float:
    # the initial disc's density times pi R^2, times a margin (a converging flock contracts)
    density = cfg.n / (math.pi * cfg.disc_radius**2)
    return float(min(cfg.n - 1, margin * density * math.pi * cfg.radius**2))


def _knn_degree(cfg: Any, margin: float) -> float:
    k = cfg.k_nn * (2 if cfg.knn_symmetry == "union" else 1)
    return float(min(cfg.n - 1, k))


register_topology(Topology(DISK, _disk, "every pair within radius R metres hears each other",
                           reads=("radius",), degree=_disk_degree))
register_topology(Topology(KNN, _knn, "each agent hears its K_NN nearest others",
                           reads=("k_nn", "knn_symmetry", "dynamics"), check=_check_knn,
                           degree=_knn_degree))
