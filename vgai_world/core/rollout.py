"""The in-process driver: roll a controller out on the MuJoCo physics and keep the trajectory.

Timing per step t = 0..T-1 (the same contract as the distributed runtime, docs/RUNTIME.md):
1. graph at t from positions at t; links delivered by the seeded loss model (none at t = 0);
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
from vgai_world.core.controller import Controller, StepInput
from vgai_world.core.cost import trajectory_cost, velocity_spread
from vgai_world.core.graph import delivered, reachable
from vgai_world.core.init import InitialState, sample_initial_state
from vgai_world.core.physics import SwarmPhysics, saturate

log = logging.getLogger(__name__)

ImageSource = Callable[[np.ndarray], np.ndarray]
"""Renders (N, H, W[, 3]) uint8 camera strips from (N, 2) positions."""


@dataclass
class Trajectory:
    """One episode: states t = 0..T, actions and delivered graphs t = 0..T-1."""

    positions: np.ndarray  # (T+1, N, 2)
    velocities: np.ndarray  # (T+1, N, 2)
    actions: np.ndarray  # (T, N, 2) saturated, as applied
    adj: np.ndarray  # (T, N, N) bool, delivered links at each step
    reach: np.ndarray  # (T, N, N) bool, links that existed (delivered or dropped)
    seed: int
    controller: str
    images: np.ndarray | None = None  # (T, N, H, W[, 3]) uint8 if kept

    @property
    def cost(self) -> float:
        return trajectory_cost(self.velocities)

    @property
    def final_spread(self) -> float:
        """RMS velocity deviation from the flock mean at the last state, m/s."""
        return float(np.sqrt(velocity_spread(self.velocities[-1])))

    def save(self, path: Path, cfg: FlockConfig) -> None:
        """Compressed npz; the resolved config rides along as JSON."""
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = dict(
            positions=self.positions,
            velocities=self.velocities,
            actions=self.actions,
            adj=np.packbits(self.adj, axis=-1),
            reach=np.packbits(self.reach, axis=-1),
            meta=np.array(json.dumps(
                {"seed": self.seed, "controller": self.controller, "config": cfg.to_dict()})),
        )
        if self.images is not None:
            arrays["images"] = self.images
        np.savez_compressed(path, **arrays)

    @classmethod
    def load(cls, path: Path) -> tuple[Trajectory, FlockConfig]:
        with np.load(path) as z:
            meta = json.loads(str(z["meta"]))
            n = z["positions"].shape[1]
            traj = cls(
                positions=z["positions"],
                velocities=z["velocities"],
                actions=z["actions"],
                adj=np.unpackbits(z["adj"], axis=-1, count=n).astype(bool),
                reach=np.unpackbits(z["reach"], axis=-1, count=n).astype(bool),
                seed=meta["seed"],
                controller=meta["controller"],
                images=z["images"] if "images" in z.files else None,
            )
        return traj, FlockConfig.from_dict(meta["config"])


def step_graph(cfg: FlockConfig, positions: np.ndarray, t: int, seed: int
               ) -> tuple[np.ndarray, np.ndarray]:
    """(reachable, delivered) links at step t; nothing is delivered at t = 0."""
    reach = reachable(positions, cfg)
    if t == 0:
        return reach, np.zeros_like(reach)
    return reach, delivered(reach, seed, t, cfg.loss)


def rollout(
    cfg: FlockConfig,
    controller: Controller,
    seed: int | None = None,
    init: InitialState | None = None,
    images: ImageSource | None = None,
    keep_images: bool = False,
    action_hook: Callable[[int, StepInput, np.ndarray], np.ndarray] | None = None,
) -> Trajectory:
    """Run one episode. ``action_hook(t, step, u)`` may replace the applied action (DAgger
    mixing uses it); it sees the controller's unsaturated action."""
    seed = cfg.seed if seed is None else seed
    init = init if init is not None else sample_initial_state(cfg, seed)
    if controller.needs_images and images is None:
        raise ValueError(f"controller {controller.name!r} needs camera images; pass images=")
    phys = SwarmPhysics(cfg.n, cfg.ts)
    phys.set_state(init.positions, init.velocities)
    controller.reset(cfg.n)
    T, n = cfg.steps, cfg.n
    pos = np.empty((T + 1, n, 2))
    vel = np.empty((T + 1, n, 2))
    act = np.empty((T, n, 2))
    adj_all = np.empty((T, n, n), dtype=bool)
    reach_all = np.empty((T, n, n), dtype=bool)
    kept: list[np.ndarray] = []
    pos[0], vel[0] = phys.positions, phys.velocities
    for t in range(T):
        reach, adj = step_graph(cfg, pos[t], t, seed)
        img = images(pos[t]) if images is not None and (
            controller.needs_images or keep_images) else None
        if keep_images and img is not None:
            kept.append(img)
        step = StepInput(t, pos[t], vel[t], adj, img if controller.needs_images else None)
        u = controller.act(step)
        if action_hook is not None:
            u = action_hook(t, step, u)
        act[t] = phys.step(saturate(u))
        pos[t + 1], vel[t + 1] = phys.positions, phys.velocities
        adj_all[t], reach_all[t] = adj, reach
    return Trajectory(pos, vel, act, adj_all, reach_all, seed, controller.name,
                      np.stack(kept) if kept else None)
