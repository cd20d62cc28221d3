"""The controller interface every driver (in-process rollout, training, distributed agents) uses.

Two forms of one policy:

- ``Controller`` (batched): ``act(step) -> (N, 2)`` accelerations for the whole team at once. It
  is handed the full ``StepInput`` for speed, but a decentralized controller must only use what
  its agents may see: agent i's own state (``positions[i]``, ``velocities[i]``, as GNSS/IMU give
  them), its camera images ``images[i]``, and what arrives over its links in ``adj`` (the
  delivered radio graph at t, i's row: the edges with receiver i). The centralized expert is
  the one documented exception.
- ``AgentPolicy`` (per agent): ``step(obs, inbox) -> (action, outbox)``. ``obs`` is agent i's own
  observation at t; ``inbox`` holds the float32 messages its neighbours sent at t-1 that the radio
  delivered over the links of the graph at t; ``outbox`` is what agent i broadcasts at t. This is
  the form the distributed runtime runs over real messages.

A decentralized ``Controller`` provides ``agent_policy(i)`` returning agent i's ``AgentPolicy``,
and the two forms must produce the same actions for the same run (tested for every controller,
over the in-process message bus ``vgai_world.core.bus``). The batched form sends no messages,
but the radio's byte budget depends on their size: a controller whose agents send declares
``payload_nbytes``, the bytes of one agent's outbox per step, and the in-process rollout submits
that many bytes per agent to the radio (``outbox_nbytes``), so both forms see the same links.

A third form is how a host runs the per-agent form: ``AgentBatch.step(agents, obs, inboxes)``
steps several agents' policies in one call (one vectorized numpy/torch call over a host's
agents instead of one Python call per agent). It is an execution detail, not shared
information; its contract (``AgentBatch``) is that row k is exactly what agent
``agents[k]``'s own policy would return for ``obs[k]`` and ``inboxes[k]``. A controller offers
it as ``agent_batch(ids)``; ``agent_batch(controller, ids)`` falls back to ``PerAgentBatch``
(a loop over ``agent_policy(i)``) for a controller without one.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from vgai_world.core.edges import EdgeList, as_edges


@dataclass(frozen=True)
class StepInput:
    """What the batched controller is given at step t."""

    t: int
    positions: np.ndarray
    """(N, 2) metres."""
    velocities: np.ndarray
    """(N, 2) m/s."""
    adj: EdgeList | np.ndarray
    """The delivered graph: link j -> i iff agent i receives at t the message agent j sent at
    t-1, over the graph of positions at t, if the link delivered it. The drivers give an
    ``EdgeList`` (``core.edges``: sorted (receiver, sender) arrays, O(E)); a dense (N, N) bool
    ``adj[i, j]`` is accepted too (small N, tests). ``edges`` is the ``EdgeList`` either way.
    At t = 0 nothing has been sent yet, so every row is empty; all drivers model this the same
    way."""
    images: np.ndarray | None = None
    """(N, H, W) or (N, H, W, 3) uint8 camera strips, when the controller needs them."""

    @property
    def edges(self) -> EdgeList:
        """``adj`` as an ``EdgeList`` (converted if it was given dense)."""
        return as_edges(self.adj)


class PolicyUnavailable(RuntimeError):
    """A policy that has no action for this step, for a reason outside it (e.g. the external
    commander of ``vgai agent --controller ros2`` went silent): the agent host reports a
    policy error without a traceback, and the world applies its fallback."""


@dataclass(frozen=True)
class AgentObs:
    """Agent i's own observation at step t (world -> agent). Its sensor fields travel as the
    ``obs`` message, one array per field in ``vgai_world.runtime.protocol.OBS_FIELDS`` order:
    a new sensor is a new (optional) field here and there."""

    t: int
    agent: int
    position: np.ndarray
    """(2,) own position, as a GNSS receiver would give it."""
    velocity: np.ndarray
    """(2,) own velocity, as an IMU/GNSS would give it."""
    image: np.ndarray | None = None
    """The agent's concatenated camera strip, uint8."""


@dataclass(frozen=True)
class Message:
    """One radio message: who sent it, at which step, and its payload (a flat float32 array, or
    float64 where a state must survive dead reckoning exactly)."""

    sender: int
    t: int
    payload: np.ndarray = field(repr=False)


class Inbox(Sequence[Message]):
    """An inbox held as the arrays it was received as, read as a sequence of ``Message`` (the
    distributed runtime's form: a receiver of many neighbours need not build a ``Message`` per
    message every step). The messages are made on first access; ``payloads`` is the (M, P)
    matrix of all payloads when they share one size and dtype (else None), for controllers
    that stack them anyway (``neighbour_states``); row k is ``self[k].payload``."""

    __slots__ = ("senders", "sent", "rows", "payloads", "_msgs")

    def __init__(self, senders: Sequence[int], sent: Sequence[int],
                 rows: Sequence[np.ndarray], payloads: np.ndarray | None = None) -> None:
        if not len(senders) == len(sent) == len(rows):
            raise ValueError(f"inbox of {len(senders)} senders, {len(sent)} steps and "
                             f"{len(rows)} payloads")
        if payloads is not None and (payloads.ndim != 2 or len(payloads) != len(rows)):
            raise ValueError(f"payloads {payloads.shape}: expected ({len(rows)}, P)")
        self.senders, self.sent, self.rows, self.payloads = senders, sent, rows, payloads
        self._msgs: list[Message] | None = None

    def _list(self) -> list[Message]:
        if self._msgs is None:
            self._msgs = [Message(j, ts, p) for j, ts, p in zip(self.senders, self.sent,
                                                                 self.rows, strict=True)]
        return self._msgs

    def __len__(self) -> int:
        return len(self.rows)

    def __getitem__(self, k: int | slice) -> Message | list[Message]:  # type: ignore[override]
        return self._list()[k]

    def __iter__(self) -> Iterator[Message]:
        return iter(self._list())

    def __repr__(self) -> str:
        return f"Inbox(senders={list(self.senders)}, sent={list(self.sent)})"


@runtime_checkable
class AgentPolicy(Protocol):
    """Per-agent form of a decentralized controller; no transport in it."""

    def reset(self) -> None: ...

    def step(self, obs: AgentObs, inbox: list[Message]) -> tuple[np.ndarray, np.ndarray]:
        """Return (action (2,) float64, outgoing payload (M,) float32 or float64). ``inbox`` is
        a list, or an ``Inbox`` (the distributed runtime's): read it as a sequence."""
        ...


@runtime_checkable
class AgentBatch(Protocol):
    """Per-agent policies of agents ``ids`` (a host's), stepped together; no transport in it.

    Contract of ``step(agents, obs, inboxes) -> (actions, outboxes)``:

    - ``agents``: distinct ids of ``ids``, in any order; ``obs[k]`` and ``inboxes[k]`` are agent
      ``agents[k]``'s observation and delivered inbox for its next step (agents may be at
      different steps t: a host catching up), and each agent in the call steps exactly once.
    - Row k (``actions[k]``, (2,) float64; ``outboxes[k]``, its payload) depends only on
      ``obs[k]``, ``inboxes[k]`` and agent ``agents[k]``'s own earlier steps (its recurrent
      state), never on which other agents are in the call, their order or their inputs: it is
      what the agent's ``AgentPolicy.step(obs[k], inboxes[k])`` returns, up to float rounding of
      another summation order. Batching preserves decentralization: it adds no information.
    - Composition does not change a row at all (bit for bit: a host groups agents by what
      arrived together, which depends on timing, and a run must not), so ``vgai replay
      --check``, which compares exactly, holds whichever way a host grouped its agents (tested).
    - ``atomic`` True: a step that raises changes no agent's state, so the caller can step the
      same agents one by one to find the one whose step fails (the host does: only that agent
      reports ``policy_error``). False (``PerAgentBatch``): the caller steps it one agent per
      call.
    - ``outboxes`` is a (K, P) array (row k is agent ``agents[k]``'s payload) or K payloads.
    """

    ids: Sequence[int]
    atomic: bool

    def reset(self) -> None: ...

    def step(self, agents: Sequence[int], obs: Sequence[AgentObs],
             inboxes: Sequence[Sequence[Message]]
             ) -> tuple[np.ndarray, np.ndarray | Sequence[np.ndarray]]:
        """(actions (K, 2) float64, outboxes): see the class docstring."""
        ...


class PerAgentBatch:
    """``AgentBatch`` of per-agent policies, one ``step`` each (any controller; the fallback
    where a controller has no vectorized ``agent_batch``)."""

    def __init__(self, policies: Mapping[int, AgentPolicy]) -> None:
        self.policies = dict(policies)
        self.ids = sorted(self.policies)

    atomic = False
    """One agent's exception leaves the agents stepped before it stepped: a caller that must
    isolate failures steps this batch one agent per call (the host does)."""

    def reset(self) -> None:
        for p in self.policies.values():
            p.reset()

    def step(self, agents: Sequence[int], obs: Sequence[AgentObs],
             inboxes: Sequence[Sequence[Message]]) -> tuple[np.ndarray, list[np.ndarray]]:
        u = np.empty((len(agents), 2))
        out = []
        for k, (i, o, box) in enumerate(zip(agents, obs, inboxes, strict=True)):
            u[k], payload = self.policies[i].step(o, box)
            out.append(payload)
        return u, out


def agent_batch(controller: object, ids: Sequence[int]) -> AgentBatch:
    """The controller's vectorized ``agent_batch(ids)`` if it has one (and it is not None),
    else ``PerAgentBatch`` of its ``agent_policy(i)``."""
    make = getattr(controller, "agent_batch", None)
    batch = make(list(ids)) if make is not None else None
    if batch is not None:
        return batch
    return PerAgentBatch({i: controller.agent_policy(i) for i in ids})  # type: ignore[attr-defined]


@runtime_checkable
class Controller(Protocol):
    """Batched form: one call per step for the whole team."""

    name: str
    needs_images: bool
    decentralized: bool

    def reset(self, n: int) -> None: ...

    def act(self, step: StepInput) -> np.ndarray:
        """(N, 2) accelerations before saturation."""
        ...


def outbox_nbytes(controller: Controller) -> int:
    """Bytes one agent of ``controller`` broadcasts per step: its optional ``payload_nbytes``
    (the size of its per-agent form's outbox), else 0 (it sends nothing)."""
    return int(getattr(controller, "payload_nbytes", 0))
