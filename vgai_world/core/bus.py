"""The in-process message bus: per-agent policies exchanging ``Message``s through the radio.

``run_agents(cfg, policies)`` is the distributed run without Zenoh: the same step loop
(``core.episode``) as the world process, with agent i's ``AgentPolicy.step(obs, inbox)`` called
in-process on its own observation and the inbox the radio delivered (what its neighbours sent at
t-1 over the graph of t, after loss and byte budget). Write a new controller in its per-agent
form and test it against its batched form with::

    bus = run_agents(cfg, [ctrl.agent_policy(i) for i in range(cfg.n)], seed=3)
    ref = rollout(cfg, ctrl, seed=3)        # batched form, same links

``run_batches(cfg, [agent_batch(ctrl, ids) for ids in hosts])`` is the same run with each group
of agents stepped in one call, as agent hosts step them (``core.controller.AgentBatch``);
``run_agents`` is ``run_batches`` of one ``PerAgentBatch``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from vgai_world.core.config import FlockConfig
from vgai_world.core.controller import AgentBatch, AgentPolicy, PerAgentBatch
from vgai_world.core.edge_series import EdgeSeries
from vgai_world.core.episode import Episode, ImageSource
from vgai_world.core.init import InitialState
from vgai_world.core.trajectory import Trajectory


@dataclass
class BusRun:
    """A finished in-process run of per-agent policies."""

    trajectory: Trajectory
    links: EdgeSeries
    """Per step: the graph's links with their uint8 ``LinkStatus`` codes (``Episode.links``)."""
    outboxes: list[list[np.ndarray]]
    """outboxes[t][i]: the payload agent i sent at t."""
    counters: dict[str, int]
    """The radio's counters (``RadioCounters.as_dict``)."""

    @property
    def status(self) -> np.ndarray:
        """(T, N, N) uint8 ``LinkStatus`` of every link at every step (dense view of ``links``,
        small N)."""
        return self.links.dense()


def run_agents(cfg: FlockConfig, policies: Sequence[AgentPolicy] | Mapping[int, AgentPolicy],
               seed: int | None = None, init: InitialState | None = None,
               images: ImageSource | None = None, budget_bytes: int = 0,
               name: str = "agents", fallback: str = "zero", plausibility: float = 0.0
               ) -> BusRun:
    """One episode of ``policies[i]`` (i = 0..N-1) over the radio. ``images`` renders every
    agent's camera strip into its ``AgentObs.image`` (vision policies need it); ``fallback``
    is the action of an agent the failure schedule stops ('zero' or 'hold'); ``plausibility``
    the tolerance of the world's check of state messages (``core.plausibility``; 0: off).
    Every policy is stepped every step, as agent processes are (a dropped-out agent's action
    is discarded)."""
    if len(policies) != cfg.n:
        raise ValueError(f"{len(policies)} policies for n={cfg.n} agents; give one per agent")
    batch = PerAgentBatch({i: policies[i] for i in range(cfg.n)})
    return run_batches(cfg, [batch], seed, init, images, budget_bytes, name, fallback,
                       plausibility)


def run_batches(cfg: FlockConfig, batches: Sequence[AgentBatch], seed: int | None = None,
                init: InitialState | None = None, images: ImageSource | None = None,
                budget_bytes: int = 0, name: str = "agents", fallback: str = "zero",
                plausibility: float = 0.0) -> BusRun:
    """``run_agents`` with agents stepped in groups: ``batches[h]`` steps its agents
    (``AgentBatch.ids``) in one call per step; together they must hold every agent 0..N-1 once."""
    ids = sorted(i for b in batches for i in b.ids)
    if ids != list(range(cfg.n)):
        raise ValueError(f"batches hold agents {ids[:10]}{'...' if len(ids) > 10 else ''}; "
                         f"give every agent 0..{cfg.n - 1} to exactly one")
    ep = Episode(cfg, seed, init, budget_bytes, images, fallback, plausibility)
    for b in batches:
        b.reset()
    sent: list[list[np.ndarray]] = []
    while not ep.done:
        relay, obs = ep.deliver(), ep.observe()
        u = np.empty((cfg.n, 2))
        out: list[np.ndarray] = [np.empty(0)] * cfg.n
        for b in batches:
            agents = list(b.ids)
            acts, payloads = b.step(agents, [obs.agent(i) for i in agents],
                                    [relay.inboxes[i] for i in agents])
            u[agents] = acts
            for i, payload in zip(agents, payloads, strict=True):
                out[i] = np.asarray(payload)
        for i, payload in enumerate(out):  # after every step(): nobody hears a message of t at t
            ep.submit(i, payload)
        sent.append(out)
        ep.apply(u)
    return BusRun(ep.trajectory(name), ep.links, sent, ep.radio.counters.as_dict())
