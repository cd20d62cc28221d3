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

Link models (``FlockConfig.link_model``, ``core.links``; all off by default): per step the radio
calls ``LinkModel.fates`` once for the frames of t-1 (path loss, shared medium, failures,
delays), applies the byte budget to the frames that got through (``fates.through``), pushes the
survivors into its ``DelayLine`` with their per-link delays, and builds every inbox from the
line's arrivals at t (late ones included: ``Message.t`` is the step it was sent at, so a
receiver's age of a message is t - ``Message.t``). ``Relay.heard`` (who is in whose inbox at t)
is the delivered graph; ``Relay.status`` the fate of each link's frame of t-1. With every model
off this is exactly the original radio (tested: same statuses, inboxes and counters).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vgai_world.core.config import FlockConfig
from vgai_world.core.controller import Message
from vgai_world.core.graph import delivered, link_uniform, reachable
from vgai_world.core.links.codes import LinkStatus
from vgai_world.core.links.delay import DelayLine
from vgai_world.core.links.model import LinkModel

_BUDGET_SALT = 0x4255_4447  # "BUDG": a priority stream independent of the loss draws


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
    """Messages handed to an inbox (late arrivals included)."""
    dropped_loss: int = 0
    """Lost on the channel: ``--loss`` or the path-loss PER draw (``LOST``)."""
    dropped_budget: int = 0
    """Over the receiver's byte budget (``OVER_BUDGET``)."""
    dropped_collided: int = 0
    """Collided on the shared medium (``COLLIDED``)."""
    sender_down: int = 0
    """Links whose sender's radio was off by the failure schedule (``SENDER_DOWN``)."""
    receiver_down: int = 0
    """Links whose receiver's radio was off by the failure schedule (``RECEIVER_DOWN``)."""
    in_flight: int = 0
    """Frames that got through with a delay d > 1 step (``IN_FLIGHT``), counted when sent on."""
    delivered_late: int = 0
    """Messages handed to an inbox older than one step (age t - sent_t > 1)."""
    dropped_stale: int = 0
    """Late frames the 'newest' inbox policy dropped: a newer one from that sender was given."""

    def as_dict(self) -> dict[str, int]:
        return {f: getattr(self, f) for f in self.__dataclass_fields__}


@dataclass
class Relay:
    """The radio's output at step t."""

    t: int
    inboxes: list[list[Message]]
    """inboxes[i]: messages delivered to i at t, senders ascending (then sent step ascending
    under the 'all' inbox policy); ``Message.t`` is the step each was sent at."""
    status: np.ndarray
    """(N, N) uint8 ``LinkStatus``; status[i, j] is the fate of j's message of t-1 towards i."""
    reach: np.ndarray = field(repr=False)
    """(N, N) bool links of the graph at t (delivered or not)."""
    heard: np.ndarray | None = field(default=None, repr=False)
    """(N, N) bool: heard[i, j] iff a message of j is in i's inbox at t, whatever its age;
    None: the same as status == DELIVERED (no delays)."""

    @property
    def delivered(self) -> np.ndarray:
        """(N, N) bool: adj[i, j] iff i received a message from j at t (the delivered graph)."""
        return self.status == LinkStatus.DELIVERED if self.heard is None else self.heard


class Radio:
    """Holds the outboxes of step t-1 and relays them over the graph at t, through the link
    models of ``cfg.link_model``."""

    def __init__(self, cfg: FlockConfig, seed: int, budget_bytes: int = 0) -> None:
        if budget_bytes < 0:
            raise ValueError(f"budget_bytes={budget_bytes}: use 0 (unlimited) or a positive size")
        self.cfg, self.seed, self.budget = cfg, seed, budget_bytes
        self.n = cfg.n
        self.links = cfg.link_model
        self.model = LinkModel(self.links, self.n, cfg.ts)
        self.line: DelayLine[Message] = DelayLine(self.n, self.links.delay.inbox)
        self.counters = RadioCounters()
        self._queued: dict[int, Message] = {}

    def reset(self) -> None:
        self.counters = RadioCounters()
        self._queued.clear()
        self.line.reset()

    def acting(self, t: int) -> np.ndarray:
        """(N,) bool: whose action of step t the world applies (False: dropped out, the world
        applies the fallback), by the failure schedule."""
        return self.model.schedule.acting(t)

    def submit(self, sender: int, t: int, payload: np.ndarray) -> bool:
        """Queue ``sender``'s outbox of step t for delivery at t+1; False if it already sent
        one at t (the first one stands). Whether it goes on the air (failure schedule) is
        decided at the relay (``SENDER_DOWN``)."""
        if not 0 <= sender < self.n:
            raise ValueError(f"sender {sender} outside 0..{self.n - 1}")
        if sender in self._queued:
            return False
        self._queued[sender] = Message(sender, t, np.asarray(payload).reshape(-1))
        self.counters.sent += 1
        return True

    def relay(self, t: int, positions: np.ndarray) -> Relay:
        """Deliver the messages of t-1 (those submitted since the previous call) over the
        graph of ``positions`` (at t), and any delayed ones due at t."""
        pending = {s: m for s, m in self._queued.items() if m.t == t - 1}
        self._queued = {}
        reach, passed = step_graph(self.cfg, positions, t, self.seed)
        n = self.n
        sent = np.zeros(n, dtype=bool)
        sizes = np.zeros(n, dtype=np.int64)
        for j, m in pending.items():
            sent[j], sizes[j] = True, m.payload.nbytes
        fates = self.model.fates(positions, t, self.seed, sizes, reach, sent, passed)
        status = fates.status
        through = fates.through
        if self.budget > 0:
            for i in np.flatnonzero(through.any(axis=1)):
                self._within_budget(t, int(i), np.flatnonzero(through[i]), pending, status)
            through = (status == LinkStatus.DELIVERED) | (status == LinkStatus.IN_FLIGHT)
        stale0 = self.line.dropped_stale
        self.line.push(t - 1, pending, fates.delay, through)
        arrivals = self.line.pop(t)
        inboxes = [[a.item for a in arr] for arr in arrivals]
        heard = np.zeros((n, n), dtype=bool)
        late = 0
        for i, arr in enumerate(arrivals):
            for a in arr:
                heard[i, a.sender] = True
                late += a.age > 1
        c = self.counters
        c.delivered += sum(len(b) for b in inboxes)
        c.delivered_late += late
        c.dropped_stale += self.line.dropped_stale - stale0
        counts = np.bincount(status.ravel(), minlength=len(LinkStatus))
        c.dropped_loss += int(counts[LinkStatus.LOST])
        c.dropped_budget += int(counts[LinkStatus.OVER_BUDGET])
        c.dropped_collided += int(counts[LinkStatus.COLLIDED])
        c.sender_down += int(counts[LinkStatus.SENDER_DOWN])
        c.receiver_down += int(counts[LinkStatus.RECEIVER_DOWN])
        c.in_flight += int(counts[LinkStatus.IN_FLIGHT])
        return Relay(t, inboxes, status, reach, heard)

    def _within_budget(self, t: int, i: int, senders: np.ndarray, pending: dict[int, Message],
                       status: np.ndarray) -> None:
        """Mark the frames towards i that do not fit i's byte budget ``OVER_BUDGET``."""
        prio = link_uniform(self.seed ^ _BUDGET_SALT, t, senders, i)
        used = 0
        for j in senders[np.argsort(prio, kind="stable")]:
            size = pending[int(j)].payload.nbytes
            if used + size <= self.budget:
                used += size
            else:
                status[i, j] = LinkStatus.OVER_BUDGET
