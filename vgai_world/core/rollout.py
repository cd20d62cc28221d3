"""The in-process driver: roll a controller out on the MuJoCo physics and keep the trajectory.

Timing per step t = 0..T-1 is the step loop's (``core.episode``, the same code as the
distributed runtime, docs/RUNTIME.md):
1. the radio's graph at t from positions at t; links delivered by the seeded loss model and the
   byte budget (none at t = 0);
2. images at t rendered if the controller needs them;
3. u(t) = saturate(controller.act(...)); physics advances to t+1.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

import numpy as np

from vgai_world.core.config import FlockConfig
from vgai_world.core.controller import Controller, StepInput, outbox_nbytes
from vgai_world.core.episode import Episode, ImageSource
from vgai_world.core.init import InitialState
from vgai_world.core.trajectory import TRAJECTORY_FORMAT, Trajectory

log = logging.getLogger(__name__)

__all__ = ["TRAJECTORY_FORMAT", "ImageSource", "Trajectory", "rollout"]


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
