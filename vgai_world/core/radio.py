"""The emulated radio: pure relay logic, no transport. Every driver steps it (``core.episode``):
the in-process rollout, the in-process message bus and the world process, which hosts it over
Zenoh; so loss, byte budget and any later link effect agree in all of them by construction.

Once per step t the radio takes the outboxes the agents sent at t-1 and delivers, to each
receiver i, the message of every sender j with a link j -> i in the graph of positions at t
(``step_graph``: the core's disk/KNN model and its seeded per-link loss),
then applies receiver i's byte budget. Every decision is a pure function of (run seed, t, j, i),
so the in-process rollout, the distributed run and a replay drop the same packets.

Budget: with ``budget_bytes > 0``, receiver i accepts at most that many payload bytes per
step. Candidate messages are admitted in a seeded per-(t, j, i) priority order, and a message that
does not fit is dropped (``LinkStatus.OVER_BUDGET``); smaller later ones may still fit.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from vgai_world.core.config import FlockConfig
from vgai_world.core.controller import Message
from vgai_world.core.graph import delivered, link_uniform, reachable

_BUDGET_SALT = 0x4255_4447  # "BUDG": a priority stream independent of the loss draws


class LinkStatus(IntEnum):
    """What happened at step t to the message sender j sent at t-1 towards receiver i (the
    codes of the ``links`` wire message, docs/RUNTIME.md)."""

    NO_LINK = 0
    """j is not a neighbour of i in the graph at t (or i == j)."""
    DELIVERED = 1
    LOST = 2
    """The seeded loss model dropped it."""
    OVER_BUDGET = 3
    """i's per-step byte budget was full."""
    SILENT = 4
    """The link was up but j sent nothing at t-1 (t = 0, a late or dead agent)."""


def step_graph(cfg: FlockConfig, positions: np.ndarray, t: int, seed: int
               ) -> tuple[np.ndarray, np.ndarray]:
    """(reachable, passed) links at step t: the link model's graph of ``positions`` and the
    links the seeded loss lets through; nothing passes at t = 0 (nothing was sent at t-1)."""
    reach = reachable(positions, cfg)
    if t == 0:
        return reach, np.zeros_like(reach)
    return reach, delivered(reach, seed, t, cfg.loss)


@dataclass
class RadioCounters:
    """Totals over a run (message counts are per link: one broadcast heard by 3 counts 3)."""

    sent: int = 0
    """Outbox messages the radio accepted (one per agent per step at most)."""
    delivered: int = 0
    dropped_loss: int = 0
    dropped_budget: int = 0

    def as_dict(self) -> dict[str, int]:
        return dict(sent=self.sent, delivered=self.delivered, dropped_loss=self.dropped_loss,
                    dropped_budget=self.dropped_budget)


@dataclass
class Relay:
    """The radio's output at step t."""

    t: int
    inboxes: list[list[Message]]
    """inboxes[i]: messages delivered to i, senders ascending."""
    status: np.ndarray
    """(N, N) uint8 ``LinkStatus``; status[i, j] is the fate of j's message towards i."""
    reach: np.ndarray = field(repr=False)
    """(N, N) bool links of the graph at t (delivered or not)."""

    @property
    def delivered(self) -> np.ndarray:
        """(N, N) bool: adj[i, j] iff i received j's message at t."""
        return self.status == LinkStatus.DELIVERED


class Radio:
    """Holds the outboxes of step t-1 and relays them over the graph at t."""

    def __init__(self, cfg: FlockConfig, seed: int, budget_bytes: int = 0) -> None:
        if budget_bytes < 0:
            raise ValueError(f"budget_bytes={budget_bytes}: use 0 (unlimited) or a positive size")
        self.cfg, self.seed, self.budget = cfg, seed, budget_bytes
        self.n = cfg.n
        self.counters = RadioCounters()
        self._queued: dict[int, Message] = {}

    def reset(self) -> None:
        self.counters = RadioCounters()
        self._queued.clear()

    def submit(self, sender: int, t: int, payload: np.ndarray) -> bool:
        """Queue ``sender``'s outbox of step t for delivery at t+1; False if it already sent
        one at t (the first one stands)."""
        if not 0 <= sender < self.n:
            raise ValueError(f"sender {sender} outside 0..{self.n - 1}")
        if sender in self._queued:
            return False
        self._queued[sender] = Message(sender, t, np.asarray(payload).reshape(-1))
        self.counters.sent += 1
        return True

    def relay(self, t: int, positions: np.ndarray) -> Relay:
        """Deliver the messages of t-1 (those submitted since the previous call) over the
        graph of ``positions`` (at t)."""
        pending = {s: m for s, m in self._queued.items() if m.t == t - 1}
        self._queued = {}
        reach, passed = step_graph(self.cfg, positions, t, self.seed)
        n = self.n
        status = np.full((n, n), LinkStatus.NO_LINK, dtype=np.uint8)
        status[reach] = LinkStatus.SILENT
        has_msg = np.zeros(n, dtype=bool)
        if pending:
            has_msg[list(pending)] = True
        lost = reach & ~passed & has_msg[None, :]
        status[lost] = LinkStatus.LOST
        ok = passed & has_msg[None, :]
        inboxes: list[list[Message]] = [[] for _ in range(n)]
        for i in range(n):
            senders = np.flatnonzero(ok[i])
            if self.budget > 0 and len(senders):
                senders = self._within_budget(t, i, senders, pending, status)
            for j in senders:
                inboxes[i].append(pending[int(j)])
                status[i, j] = LinkStatus.DELIVERED
        self.counters.delivered += int((status == LinkStatus.DELIVERED).sum())
        self.counters.dropped_loss += int(lost.sum())
        self.counters.dropped_budget += int((status == LinkStatus.OVER_BUDGET).sum())
        return Relay(t, inboxes, status, reach)

    def _within_budget(self, t: int, i: int, senders: np.ndarray, pending: dict[int, Message],
                       status: np.ndarray) -> np.ndarray:
        prio = link_uniform(self.seed ^ _BUDGET_SALT, t, senders, i)
        used, keep = 0, []
        for j in senders[np.argsort(prio, kind="stable")]:
            size = pending[int(j)].payload.nbytes
            if used + size <= self.budget:
                used += size
                keep.append(int(j))
            else:
                status[i, j] = LinkStatus.OVER_BUDGET
        return np.array(sorted(keep), dtype=int)
