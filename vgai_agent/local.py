"""The position-based controller (Tanner et al. 2003): eq. (3) over one-hop neighbours only."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from vgai_agent.neighbour_state import (
    STATE_LEN,
    dead_reckon,
    encode_state,
    neighbour_states,
    stack_inboxes,
)
from vgai_world.core.constants import U_MAX
from vgai_world.core.controller import AgentObs, Message, StepInput
from vgai_world.core.dynamics import saturate
from vgai_world.core.edges import inbox_edges
from vgai_world.core.expert import local_action, local_action_one


class LocalController:
    """Batched form: agent i sums over the links adj[i, :] of the delivered graph at t."""

    name = "local"
    needs_images = False
    decentralized = True
    payload_nbytes = STATE_LEN * 8
    """Each agent broadcasts its float64 [r, v, u_applied]."""

    def __init__(self, rho: float, kind: str = "paper", ts: float = 0.01, scale: float = 1.0,
                 gain: float = 1.0, u_limit: float = U_MAX) -> None:
        self.rho, self.kind, self.ts = rho, kind, ts
        self.scale, self.gain, self.u_limit = scale, gain, u_limit

    @classmethod
    def from_config(cls, cfg) -> LocalController:  # cfg: FlockConfig
        """The controller in ``cfg``'s setting: its cut-off, potential and gradient scale, and
        the plant's gain and saturation for the per-agent form's dead reckoning."""
        return cls(cfg.cutoff, cfg.potential_kind, cfg.ts, cfg.grad_scale, cfg.u_gain,
                   cfg.u_limit)

    def reset(self, n: int) -> None:
        pass

    def act(self, step: StepInput) -> np.ndarray:
        return local_action(step.positions, step.velocities, step.adj, self.rho, self.kind,
                            self.scale)

    def agent_policy(self, i: int) -> LocalAgent:
        return LocalAgent(self.rho, self.kind, self.ts, self.scale, self.gain, self.u_limit)

    def agent_batch(self, ids: Sequence[int]) -> LocalBatch:
        """Agents ``ids`` in one vectorized call (``AgentBatch``; an agent host's form)."""
        return LocalBatch(ids, self.rho, self.kind, self.ts, self.scale, self.gain,
                          self.u_limit)


class LocalAgent:
    """Per-agent form: neighbours' current states from their dead-reckoned messages."""

    def __init__(self, rho: float, kind: str = "paper", ts: float = 0.01, scale: float = 1.0,
                 gain: float = 1.0, u_limit: float = U_MAX) -> None:
        self.rho, self.kind, self.ts = rho, kind, ts
        self.scale, self.gain, self.u_limit = scale, gain, u_limit

    def reset(self) -> None:
        pass

    def step(self, obs: AgentObs, inbox: list[Message]) -> tuple[np.ndarray, np.ndarray]:
        r_n, v_n = neighbour_states(inbox, self.ts, self.gain)
        u = local_action_one(obs.position, obs.velocity, r_n, v_n, self.rho, self.kind,
                             self.scale)
        # Broadcast the action actually applied, so receivers dead-reckon exactly.
        u = saturate(u, self.u_limit)
        return u, encode_state(obs.position, obs.velocity, u)


class LocalBatch:
    """``AgentBatch`` of ``LocalAgent`` s: the batched form's own formula (``local_action``) on
    the graph of the agents' inboxes (``edges.inbox_edges``), each neighbour's state
    dead-reckoned from its message exactly as ``LocalAgent`` does. Stateless, row-independent
    (every sum is one receiver's, in inbox order), atomic."""

    atomic = True

    def __init__(self, ids: Sequence[int], rho: float, kind: str = "paper", ts: float = 0.01,
                 scale: float = 1.0, gain: float = 1.0, u_limit: float = U_MAX) -> None:
        self.ids = sorted(ids)
        self.rho, self.kind, self.ts = rho, kind, ts
        self.scale, self.gain, self.u_limit = scale, gain, u_limit

    def reset(self) -> None:
        pass

    def step(self, agents: Sequence[int], obs: Sequence[AgentObs],
             inboxes: Sequence[Sequence[Message]]) -> tuple[np.ndarray, np.ndarray]:
        k = len(agents)
        counts, rows = stack_inboxes(inboxes, STATE_LEN)
        r_n, v_n = dead_reckon(rows, self.ts, self.gain)
        r = np.array([o.position for o in obs], dtype=np.float64).reshape(k, 2)
        v = np.array([o.velocity for o in obs], dtype=np.float64).reshape(k, 2)
        u = local_action(np.concatenate([r, r_n]), np.concatenate([v, v_n]),
                         inbox_edges(counts), self.rho, self.kind, self.scale)[:k]
        # as LocalAgent: broadcast the action actually applied, for exact dead reckoning
        u = saturate(u, self.u_limit)
        return u, np.concatenate([r, v, u], axis=1)
