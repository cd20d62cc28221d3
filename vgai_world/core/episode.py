"""The one step loop every driver runs: physics, radio and the episode's record; no transport.

Per step t = 0..T-1 a driver calls, in this order (docs/RUNTIME.md, "Step protocol"):

1. ``deliver()``: the radio relays the outboxes of t-1 over the graph of positions at t (link
   model, seeded loss, byte budget) and returns the ``Relay`` of t: every receiver's inbox and
   every link's status. At t = 0 every inbox is empty.
2. ``observe()``: the team's ``Observation`` at t (own positions, velocities and, when the
   episode has an image source, the camera strips rendered at r(t)); ``Observation.agent(i)`` is
   agent i's share of it.
3. ``submit(i, payload)`` for every outbox of t (delivered at t+1, or later with link delays),
   then ``apply(u)``: the actions are saturated and applied, the physics advances to t+1. An
   agent the failure schedule (``FlockConfig.link_model.failures``) says does not act at t gets
   the episode's fallback action instead ('zero', or 'hold' its last applied one), in every
   driver alike.

With ``plausibility`` > 0 (``core.plausibility``), ``deliver()`` first checks every outbox of
t-1 submitted by ``submit`` against its sender's true state at t-1 (r, v and the action the
episode applied) and has the radio drop the implausible ones; the batched rollout's shared
stand-in (``submit_all``) is no agent's claim and is not checked.

The in-process rollout (``core.rollout``), the in-process message bus (``core.bus``) and the
world process (``runtime.world_node``) are adapters around this class: they only differ in where
actions and outboxes come from, so link effects agree between them by construction.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from vgai_world.core.config import FlockConfig
from vgai_world.core.controller import AgentObs
from vgai_world.core.cost import velocity_spread
from vgai_world.core.edge_series import EdgeSeries
from vgai_world.core.init import InitialState, sample_initial_state
from vgai_world.core.physics import SwarmPhysics, saturate
from vgai_world.core.plausibility import implausible
from vgai_world.core.radio import Radio, Relay
from vgai_world.core.trajectory import Trajectory

ImageSource = Callable[[np.ndarray], np.ndarray]
"""Renders (N, H, W[, 3]) uint8 camera strips from (N, 2) positions."""


@dataclass(frozen=True)
class Observation:
    """What the world observes for the team at step t; row i is agent i's own observation."""

    t: int
    positions: np.ndarray
    """(N, 2) metres, r(t)."""
    velocities: np.ndarray
    """(N, 2) m/s, v(t)."""
    images: np.ndarray | None = None
    """(N, H, W[, 3]) uint8 camera strips at r(t), or None when nothing is rendered."""

    def agent(self, i: int) -> AgentObs:
        """Agent i's observation: its own row of every field."""
        return AgentObs(self.t, i, self.positions[i], self.velocities[i],
                        None if self.images is None else self.images[i])


class Episode:
    """One episode's step loop; see the module docstring for the call order."""

    def __init__(self, cfg: FlockConfig, seed: int | None = None,
                 init: InitialState | None = None, budget_bytes: int = 0,
                 images: ImageSource | None = None, fallback: str = "zero",
                 plausibility: float = 0.0) -> None:
        if fallback not in ("zero", "hold"):
            raise ValueError(f"fallback={fallback!r}: use 'zero' or 'hold'")
        if not plausibility >= 0:
            raise ValueError(f"plausibility={plausibility!r}: give 0 (off) or a tolerance > 0")
        self.plausibility = float(plausibility)
        """Tolerance of the plausibility check of state messages (0: off; module docstring)."""
        self.cfg = cfg
        self.fallback_mode = fallback
        """Action of an agent that does not act: 'zero' or 'hold' (its last applied action)."""
        self.seed = cfg.seed if seed is None else seed
        init = init if init is not None else sample_initial_state(cfg, self.seed)
        self.images = images
        self.radio = Radio(cfg, self.seed, budget_bytes)
        self.phys = SwarmPhysics(cfg.n, cfg.ts)
        self.phys.set_state(init.positions, init.velocities)
        T, n = cfg.steps, cfg.n
        self.positions = np.empty((T + 1, n, 2))
        self.velocities = np.empty((T + 1, n, 2))
        self.actions = np.empty((T, n, 2))
        """(T, N, 2) saturated actions, as applied."""
        self.links = EdgeSeries(n, np.uint8)
        """Per step t: the graph at t (``Relay.links``) with every link's ``LinkStatus`` code
        (``Relay.codes``) as its values; pairs off the graph are NO_LINK."""
        self.received = EdgeSeries(n)
        """Per step t: the delivered graph, i's inbox at t held a message of j (any age)."""
        self.fallback = np.zeros((T, n), bool)
        """(T, N) bool: the driver marked agent i's action at t as a fallback."""
        self.cost = 0.0
        """Eq. (2) so far, grown by one state per applied step: the spread of v(1..t) summed
        (v(0..t-1) where ``cfg.cost_from`` is 0)."""
        self.positions[0], self.velocities[0] = self.phys.positions, self.phys.velocities
        self.t = 0
        self._relay: Relay | None = None
        self._obs: Observation | None = None

    @property
    def done(self) -> bool:
        return self.t >= self.cfg.steps

    def deliver(self) -> Relay:
        """The radio's output at t (once per step, before ``submit`` and ``apply``)."""
        if self._relay is None:
            if self.plausibility > 0 and self.t > 0:
                self._screen(self.t - 1)
            self._relay = self.radio.relay(self.t, self.positions[self.t])
        return self._relay

    def _screen(self, t: int) -> None:
        """Have the radio drop the outboxes of t that misstate their sender's state at t."""
        senders, payloads = self.radio.own_outboxes(t)
        if len(senders):
            bad = implausible(payloads, self.positions[t][senders],
                              self.velocities[t][senders], self.actions[t][senders],
                              self.plausibility)
            self.radio.reject(t, senders[bad])

    def observe(self) -> Observation:
        """The team's observation at t; images are rendered once per step, if at all."""
        if self._obs is None:
            t = self.t
            img = self.images(self.positions[t]) if self.images is not None else None
            self._obs = Observation(t, self.positions[t], self.velocities[t], img)
        return self._obs

    def submit(self, sender: int, payload: np.ndarray) -> bool:
        """Queue ``sender``'s outbox of t for delivery at t+1; False for a second one."""
        return self.radio.submit(sender, self.t, payload)

    def submit_all(self, payload: np.ndarray) -> None:
        """Queue the same outbox of t for every agent that has not submitted one (the batched
        rollout's placeholder): ``submit(i, payload)`` for each of them, in O(1) calls."""
        self.radio.submit_all(self.t, payload)

    def fallback_action(self, u: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """``u`` with ``rows`` (N,) bool replaced by the fallback: zero, or with 'hold' the
        agent's last applied action (zero at t = 0)."""
        u = np.array(u, dtype=np.float64, copy=True)
        if self.fallback_mode == "hold" and self.t > 0:
            u[rows] = self.actions[self.t - 1][rows]
        else:
            u[rows] = 0.0
        return u

    def apply(self, u: np.ndarray, fallback: np.ndarray | None = None) -> np.ndarray:
        """Saturate and apply the (N, 2) actions of t, advance to t+1; returns what was applied.
        ``fallback`` (N,) bool only marks which rows the driver filled in itself; rows of agents
        that do not act at t (failure schedule) are replaced by ``fallback_action`` and marked."""
        t = self.t
        if self.done:
            raise RuntimeError(f"episode over: all {self.cfg.steps} steps applied")
        relay = self.deliver()
        mark = np.zeros(self.cfg.n, bool) if fallback is None else np.asarray(fallback, bool)
        if self.cfg.link_model.failures.enabled:
            down = ~self.radio.acting(t)
            if down.any():
                u, mark = self.fallback_action(u, down), mark | down
        # Saturate the command at u_limit (U_MAX / u_gain), so the acceleration the plant
        # applies, u_gain * u, is the one limited to +-U_MAX (docs/CORE.md, "Two settings").
        applied = saturate(u, self.cfg.u_limit)
        self.actions[t] = applied
        self.phys.step(self.cfg.u_gain * applied)
        self.positions[t + 1], self.velocities[t + 1] = self.phys.positions, self.phys.velocities
        self.cost += float(velocity_spread(self.velocities[t + self.cfg.cost_from]))
        self.links.append(relay.links, relay.codes)
        self.received.append(relay.received)
        self.fallback[t] = mark
        self.t, self._relay, self._obs = t + 1, None, None
        return applied

    @property
    def status(self) -> np.ndarray:
        """(t, N, N) uint8 ``LinkStatus`` of every link at every step so far (dense view of
        ``links``: small N and tests only)."""
        return self.links.dense()

    @property
    def reach(self) -> np.ndarray:
        """(t, N, N) bool graphs so far (dense view of ``links``, small N)."""
        return self.links.graphs().dense()

    @property
    def heard(self) -> np.ndarray:
        """(t, N, N) bool: heard[t, i, j] iff i's inbox at t held a message of j (any age);
        dense view of ``received`` (small N)."""
        return self.received.dense()

    def trajectory(self, controller: str, images: np.ndarray | None = None) -> Trajectory:
        """The episode so far as a ``Trajectory`` (``heard`` = links actually heard, late
        arrivals included; ``graph`` = the links that existed)."""

        T = self.t
        return Trajectory(self.positions[:T + 1], self.velocities[:T + 1], self.actions[:T],
                          self.received.head(T), self.links.head(T).graphs(), self.seed,
                          controller, images, self.cfg.cost_from)

