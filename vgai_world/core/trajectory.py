"""One episode's record (``Trajectory``): states, actions and graphs, with its cost, and its
npz file format. A leaf of ``core``: the step loop (``core.episode``) builds one and the
in-process driver (``core.rollout``) returns it, and neither needs the other for it."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vgai_world.core.config import FlockConfig
from vgai_world.core.cost import trajectory_cost, velocity_spread
from vgai_world.core.edge_series import EdgeSeries
from vgai_world.core.npz import save_npz

__all__ = ["TRAJECTORY_FORMAT", "Trajectory"]


TRAJECTORY_FORMAT = 2
"""Version of ``Trajectory.save``'s npz layout. 1 (no ``format`` key): ``adj`` and ``reach``
as bit-packed (T, N, ceil(N/8)) dense matrices; 2: the same graphs as edge series (keys
``heard_*`` and ``graph_*``, ``core.edge_series``), O(edges) instead of O(T N^2). ``load``
reads both."""


@dataclass
class Trajectory:
    """One episode: states t = 0..T, actions and graphs t = 0..T-1 (graphs as
    ``EdgeSeries``, O(edges); ``adj`` / ``reach`` are their dense views for small N)."""

    positions: np.ndarray  # (T+1, N, 2)
    velocities: np.ndarray  # (T+1, N, 2)
    actions: np.ndarray  # (T, N, 2) saturated, as applied
    heard: EdgeSeries
    """Per step: the delivered links (i had j's message in its inbox at t)."""
    graph: EdgeSeries
    """Per step: the links that existed (delivered or dropped)."""
    seed: int
    controller: str
    images: np.ndarray | None = None  # (T, N, H, W[, 3]) uint8 if kept
    cost_from: int = 1
    """First state the cost charges (``FlockConfig.cost_from``: 1 paper, 0 published code)."""

    @property
    def adj(self) -> np.ndarray:
        """(T, N, N) bool delivered links at each step (dense view of ``heard``: small N)."""
        return self.heard.dense()

    @property
    def reach(self) -> np.ndarray:
        """(T, N, N) bool links that existed at each step (dense view of ``graph``: small N)."""
        return self.graph.dense()

    @property
    def cost(self) -> float:
        return trajectory_cost(self.velocities, self.cost_from)

    @property
    def final_spread(self) -> float:
        """RMS velocity deviation from the flock mean at the last state, m/s."""
        return float(np.sqrt(velocity_spread(self.velocities[-1])))

    def save(self, path: Path, cfg: FlockConfig) -> None:
        """Compressed npz (layout ``TRAJECTORY_FORMAT``, deflate level 1: ``core.npz``); the
        resolved config rides along as JSON."""
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = dict(
            format=np.array(TRAJECTORY_FORMAT),
            positions=self.positions,
            velocities=self.velocities,
            actions=self.actions,
            **self.heard.to_arrays("heard"),
            **self.graph.to_arrays("graph"),
            meta=np.array(json.dumps(
                {"seed": self.seed, "controller": self.controller, "config": cfg.to_dict()})),
        )
        if self.images is not None:
            arrays["images"] = self.images
        save_npz(path, arrays)

    @classmethod
    def load(cls, path: Path) -> tuple[Trajectory, FlockConfig]:
        """Read a file of either layout (``TRAJECTORY_FORMAT``); ValueError for a newer one."""
        with np.load(path) as z:
            meta = json.loads(str(z["meta"]))
            n = z["positions"].shape[1]
            version = int(z["format"]) if "format" in z.files else 1
            if version == 1:
                heard = EdgeSeries.from_dense(np.unpackbits(z["adj"], axis=-1, count=n))
                graph = EdgeSeries.from_dense(np.unpackbits(z["reach"], axis=-1, count=n))
            elif version == 2:
                heard = EdgeSeries.from_arrays("heard", z, n)
                graph = EdgeSeries.from_arrays("graph", z, n)
            else:
                raise ValueError(f"{path}: trajectory format {version}; this vgai reads formats "
                                 f"1 and {TRAJECTORY_FORMAT} (a newer vgai wrote it)")
            traj = cls(
                positions=z["positions"],
                velocities=z["velocities"],
                actions=z["actions"],
                heard=heard,
                graph=graph,
                seed=meta["seed"],
                controller=meta["controller"],
                images=z["images"] if "images" in z.files else None,
            )
        cfg = FlockConfig.from_dict(meta["config"])
        traj.cost_from = cfg.cost_from
        return traj, cfg
