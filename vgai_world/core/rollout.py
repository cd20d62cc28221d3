"""The in-process driver: roll a controller out on the MuJoCo physics and keep the trajectory.

Timing per step t = 0..T-1 is the step loop's (``core.episode``, the same code as the
distributed runtime, docs/RUNTIME.md):
1. the radio's graph at t from positions at t; links delivered by the seeded loss model and the
   byte budget (none at t = 0);
2. images at t rendered if the controller needs them;
3. u(t) = saturate(controller.act(...)); physics advances to t+1.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vgai_world.core.config import FlockConfig
from vgai_world.core.controller import Controller, StepInput, outbox_nbytes
from vgai_world.core.cost import trajectory_cost, velocity_spread
from vgai_world.core.edge_series import EdgeSeries
from vgai_world.core.episode import Episode, ImageSource
from vgai_world.core.init import InitialState
from vgai_world.core.npz import save_npz

log = logging.getLogger(__name__)

__all__ = ["TRAJECTORY_FORMAT", "ImageSource", "Trajectory", "rollout"]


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


def rollout(
    cfg: FlockConfig,
    controller: Controller,
    seed: int | None = None,
    init: InitialState | None = None,
    images: ImageSource | None = None,
    keep_images: bool = False,
    action_hook: Callable[[int, StepInput, np.ndarray], np.ndarray] | None = None,
    budget_bytes: int = 0,
    fallback: str = "zero",
) -> Trajectory:
    """Run one episode of the batched ``controller`` on the step loop (``core.episode``).

    ``action_hook(t, step, u)`` may replace the applied action (DAgger mixing uses it); it sees
    the controller's unsaturated action. ``budget_bytes`` is the radio's per-receiver byte
    budget (``RuntimeConfig.budget_bytes``): every agent submits ``outbox_nbytes(controller)``
    bytes per step, so the links match a run of the per-agent form. ``fallback`` ('zero' or
    'hold') is the action of an agent the failure schedule stops (``RuntimeConfig.fallback``).

    Link delays (``cfg.link_model.delay``): the batched form only sees *who* it heard at t
    (``StepInput.adj``, an ``EdgeList``, late arrivals included), not how old the message is;
    a controller whose messages carry state must run in its per-agent form
    (``core.bus.run_agents``) to see the delayed contents."""
    if controller.needs_images and images is None:
        raise ValueError(f"controller {controller.name!r} needs camera images; pass images=")
    render = controller.needs_images or keep_images
    ep = Episode(cfg, seed, init, budget_bytes, images if render else None, fallback)
    controller.reset(cfg.n)
    # the batched form sends no messages: a placeholder of the per-agent size stands for them
    placeholder = np.zeros(outbox_nbytes(controller), np.uint8)
    kept: list[np.ndarray] = []
    while not ep.done:
        relay, obs = ep.deliver(), ep.observe()
        if keep_images and obs.images is not None:
            kept.append(obs.images)
        step = StepInput(obs.t, obs.positions, obs.velocities, relay.received,
                         obs.images if controller.needs_images else None)
        u = controller.act(step)
        if action_hook is not None:
            u = action_hook(obs.t, step, u)
        ep.submit_all(placeholder)
        ep.apply(u)
    return ep.trajectory(controller.name, np.stack(kept) if kept else None)
