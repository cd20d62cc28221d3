"""The emulated radio: pure relay logic, no transport. Every driver steps it (``core.episode``):
the in-process rollout, the in-process message bus and the world process, which hosts it over
Zenoh; so loss, byte budget and any later link effect agree in all of them by construction.

Once per step t the radio takes the outboxes the agents sent at t-1 and delivers, to each
receiver i, the message of every sender j with a link j -> i in the graph of positions at t
(``step_graph``: the core's disk/KNN model and its seeded per-link loss),
then applies receiver i's byte budget. Every decision is a pure function of (run seed, t, j, i),
so the in-process rollout, the distributed run and a replay drop the same packets.

Every per-step structure is sparse (``core.edges.EdgeList``: the graph's links, one status
code per link, the delivered graph), so a step costs O(N + E), not O(N^2).

Budget: with ``budget_bytes > 0``, receiver i accepts at most that many payload bytes per
step. Candidate messages are admitted in a seeded per-(t, j, i) priority order, and a message that
does not fit is dropped (``LinkStatus.OVER_BUDGET``); smaller later ones may still fit.

Link models (``FlockConfig.link_model``, ``core.links``; all off by default): per step the radio
calls ``LinkModel.fates_edges`` once for the frames of t-1 (path loss, shared medium, failures,
delays), applies the byte budget to the frames that got through (``fates.through``), pushes the
survivors into its ``DelayLine`` with their per-link delays, and builds every inbox from the
line's arrivals at t (late ones included: ``Message.t`` is the step it was sent at, so a
receiver's age of a message is t - ``Message.t``). ``Relay.received`` (who is in whose inbox at
t) is the delivered graph; ``Relay.codes`` the fate of each link's frame of t-1. With delays off
the line is bypassed (every frame arrives after one step, so it would hand out exactly the
frames that got through, in the same order). With every model
off this is exactly the original radio (tested: same statuses, inboxes and counters).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass

import numpy as np

from vgai_world.core.config import FlockConfig
from vgai_world.core.controller import Message
from vgai_world.core.edges import EdgeList
from vgai_world.core.graph import delivered_mask, link_uniform, reachable_edges
from vgai_world.core.links.codes import LinkStatus
from vgai_world.core.links.delay import ArrivalArrays, DelayLine
from vgai_world.core.links.model import LinkModel

_BUDGET_SALT = 0x4255_4447  # "BUDG": a priority stream independent of the loss draws


def step_graph(cfg: FlockConfig, positions: np.ndarray, t: int, seed: int
               ) -> tuple[np.ndarray, np.ndarray]:
    """(reachable, passed) links at step t as dense (N, N) bool: the link model's graph of
    ``positions`` and the links the seeded loss lets through; nothing passes at t = 0 (nothing
    was sent at t-1). The dense form of ``step_edges`` (small N)."""
    edges, passed = step_edges(cfg, positions, t, seed)
    return edges.dense(), edges.scatter(passed, False, bool)


def step_edges(cfg: FlockConfig, positions: np.ndarray, t: int, seed: int
               ) -> tuple[EdgeList, np.ndarray]:
    """(graph, passed): the link model's graph of ``positions`` at step t as an ``EdgeList``
    and the (E,) bool of its links the seeded loss lets through (none at t = 0)."""
    edges = reachable_edges(positions, cfg)
    if t == 0:
        return edges, np.zeros(len(edges), dtype=bool)
    return edges, delivered_mask(edges, seed, t, cfg.loss)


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
    lost_in_flight: int = 0
    """ns-3 backend: ``IN_FLIGHT`` frames that never arrived (lost, collided, or older than
    ``delay.max_steps``)."""
    dropped_implausible: int = 0
    """Frames that got through the link but whose message the world's plausibility check
    rejected (``Radio.reject``, ``core.plausibility``): counted per link, the link's status
    stays its radio fate (the frame was on the air and heard)."""

    def as_dict(self) -> dict[str, int]:
        return {f: getattr(self, f) for f in self.__dataclass_fields__}


class Relay:
    """The radio's output at step t: the step's graph with every link's fate, the graph of who
    heard whom, and every receiver's inbox (built on first use of ``inboxes``).

    Sparse fields (O(E), what drivers store): ``links``, ``codes``, ``received``. The dense
    (N, N) views ``status``, ``reach``, ``delivered`` / ``heard`` are computed on demand for
    small N and tests (O(N^2) memory each)."""

    def __init__(self, t: int, links: EdgeList, codes: np.ndarray, received: EdgeList,
                 arrivals: ArrivalArrays[Message] | None = None,
                 inboxes: list[list[Message]] | None = None,
                 detail: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> None:
        self.t = t
        self.detail = detail
        """A backend giving ns-3's detail only (``contract.BackendFates``): (rx_dbm, snr_db,
        reason) per edge of ``links`` (NaN / 0 where ns-3 reported nothing; reason as the
        ``link_edges`` message codes it), else None."""
        self.links = links
        """The graph at t (``FlockConfig.comm``): the links that existed, delivered or not."""
        self.codes = codes
        """(E,) uint8 ``LinkStatus`` per edge of ``links``: the fate of the sender's message of
        t-1 towards the receiver (NO_LINK where the path-loss cut-off removed the link); every
        pair not in ``links`` is NO_LINK."""
        self.received = received
        """Who is in whose inbox at t (any age): the delivered graph the controllers use."""
        self._arrivals = arrivals
        self._inboxes = inboxes

    @property
    def inboxes(self) -> list[list[Message]]:
        """inboxes[i]: messages delivered to i at t, senders ascending (then sent step ascending
        under the 'all' inbox policy); ``Message.t`` is the step each was sent at."""
        if self._inboxes is None:
            n = self.links.n
            boxes: list[list[Message]] = [[] for _ in range(n)]
            a = self._arrivals
            if a is not None:
                for m, i in enumerate(a.recv.tolist()):
                    boxes[i].append(a.item(m))
            self._inboxes = boxes
        return self._inboxes

    def frames(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[np.ndarray], np.ndarray]:
        """The inboxes as arrays, for senders that serialize them all at once (the world):
        (recv, send, t_sent) (M,) per delivered frame in ``inboxes`` order (receiver, then as
        in each inbox), the distinct payloads, and (M,) which payload each frame carries. O(M)
        numpy work plus one lookup per distinct (sender, step), none per frame."""
        a = self._arrivals
        if a is None:
            boxes = self._inboxes or []
            msgs = [(i, m) for i, box in enumerate(boxes) for m in box]
            recv = np.array([i for i, _ in msgs], np.int64)
            return (recv, np.array([m.sender for _, m in msgs], np.int64),
                    np.array([m.t for _, m in msgs], np.int64), [m.payload for _, m in msgs],
                    np.arange(len(msgs)))
        n = self.links.n
        key = a.batch * n + a.send  # a frame's payload is items[batch][send]
        used = np.zeros(len(a.items) * n, bool)
        used[key] = True
        uniq = np.flatnonzero(used)
        which = (np.cumsum(used) - 1)[key]
        payloads = [np.asarray(a.items[k // n][k % n].payload) for k in uniq.tolist()]
        return a.recv, a.send, a.t_sent, payloads, which

    @property
    def status(self) -> np.ndarray:
        """(N, N) uint8 ``LinkStatus``; status[i, j] is the fate of j's message of t-1 towards i
        (dense view of ``links`` + ``codes``, small N)."""
        return self.links.scatter(self.codes, LinkStatus.NO_LINK, np.uint8)

    @property
    def reach(self) -> np.ndarray:
        """(N, N) bool links of the graph at t (delivered or not), dense view of ``links``."""
        return self.links.dense()

    @property
    def delivered(self) -> np.ndarray:
        """(N, N) bool: adj[i, j] iff i received a message from j at t (the delivered graph,
        late arrivals included), dense view of ``received``."""
        return self.received.dense()

    heard = delivered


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
        self._shared: tuple[int, np.ndarray] | None = None  # (t, payload) of submit_all
        self._sent: dict[int, _Outboxes] = {}  # recent outboxes, for frames ns-3 delivers late
        self._rejected: tuple[int, np.ndarray] | None = None  # (t, senders) of reject()

    def reset(self) -> None:
        self.counters = RadioCounters()
        self._queued.clear()
        self._shared = None
        self._rejected = None
        self._sent.clear()
        self.line.reset()
        self.model.reset()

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
        if sender in self._queued or (self._shared is not None and self._shared[0] == t):
            return False
        self._queued[sender] = Message(sender, t, np.asarray(payload).reshape(-1))
        self.counters.sent += 1
        return True

    def submit_all(self, t: int, payload: np.ndarray) -> None:
        """Queue the same ``payload`` as the outbox of step t of every agent that has not
        submitted one at t (the batched rollout's stand-in for its agents' messages): the same
        as ``submit`` for each of them, without N Python calls and N ``Message`` objects."""
        if self._shared is not None and self._shared[0] == t:
            return
        self.counters.sent += self.n - sum(m.t == t for m in self._queued.values())
        self._shared = (t, np.asarray(payload).reshape(-1))

    def own_outboxes(self, t: int) -> tuple[np.ndarray, list[np.ndarray]]:
        """(senders (M,) int64 ascending, their payloads): the outboxes of step t submitted one
        by one (``submit``), not the batched rollout's shared stand-in (``submit_all``)."""
        own = sorted((s, m.payload) for s, m in self._queued.items() if m.t == t)
        return np.array([s for s, _ in own], np.int64), [p for _, p in own]

    def reject(self, t: int, senders: np.ndarray) -> None:
        """Drop the outboxes of step t of ``senders`` at the next ``relay``, after the link
        (their frames still take the air, the medium and the receivers' budgets, as a real
        frame a receiver discards would): counted ``dropped_implausible`` per link."""
        self._rejected = (t, np.asarray(senders, np.int64).reshape(-1))

    def relay(self, t: int, positions: np.ndarray) -> Relay:
        """Deliver the messages of t-1 (those submitted since the previous call) over the
        graph of ``positions`` (at t), and any delayed ones due at t. O(N + E) per step."""
        n = self.n
        shared = self._shared[1] if self._shared is not None and self._shared[0] == t - 1 \
            else None
        pending = _Outboxes(n, t - 1, {s: m for s, m in self._queued.items() if m.t == t - 1},
                            shared)
        if self._rejected is not None and self._rejected[0] == t - 1:
            pending.rejected[self._rejected[1]] = True
        self._queued, self._shared, self._rejected = {}, None, None
        edges, passed = step_edges(self.cfg, positions, t, self.seed)
        sent, sizes = pending.sent_and_sizes()
        fates = self.model.fates_edges(positions, t, self.seed, sizes, edges, sent, passed)
        status = fates.status
        through = fates.through
        if self.budget > 0:
            ptr = edges.indptr
            for i in np.flatnonzero(np.bincount(edges.recv[through], minlength=n)):
                lo, hi = int(ptr[i]), int(ptr[i + 1])
                rows = lo + np.flatnonzero(through[lo:hi])
                self._within_budget(t, int(i), rows, edges.send[rows], sizes, status)
            through = (status == LinkStatus.DELIVERED) | (status == LinkStatus.IN_FLIGHT)
        stale0 = self.line.dropped_stale
        c = self.counters
        if pending.rejected.any():  # after the budget: a discarded frame still filled it
            bad = through & pending.rejected[edges.send]
            c.dropped_implausible += int(bad.sum())
            through = through & ~bad
        if self.links.delays:
            # a backend's IN_FLIGHT frames come back via late(), but only those the model let
            # fly: a frame its own verdict stopped (--loss, a receiver down, the budget, the
            # plausibility check) stays stopped whatever the simulator did with it on the air
            flying = through & (status == LinkStatus.IN_FLIGHT)
            pending.flying = edges.recv[flying] * n + edges.send[flying]
            now = through & (fates.delay >= 1)
            self.line.push_edges(t - 1, pending, edges.recv[now], edges.send[now],
                                 fates.delay[now])
            self._push_late(t, pending)
            arr = self.line.pop_arrays(t)
            received = EdgeList.from_pairs(n, arr.recv, arr.send)
            late = int((t - arr.t_sent > 1).sum())
        else:
            # every frame takes one step: the frames of t-1 that got through arrive now, in
            # edge order (receiver, then sender), as the delay line would hand them out
            received = edges.select(through)
            z = np.zeros(len(received), dtype=np.int64)
            arr = ArrivalArrays(received.recv, received.send, z + (t - 1), (pending,), z)
            late = 0
        c.delivered += len(arr.recv)
        c.delivered_late += late
        c.dropped_stale += self.line.dropped_stale - stale0
        counts = np.bincount(status, minlength=len(LinkStatus))
        c.dropped_loss += int(counts[LinkStatus.LOST])
        c.dropped_budget += int(counts[LinkStatus.OVER_BUDGET])
        c.dropped_collided += int(counts[LinkStatus.COLLIDED])
        c.sender_down += int(counts[LinkStatus.SENDER_DOWN])
        c.receiver_down += int(counts[LinkStatus.RECEIVER_DOWN])
        c.in_flight += int(counts[LinkStatus.IN_FLIGHT])
        detail = None
        if getattr(fates.radio, "reason", None) is not None:  # a backend's detail (ns-3's):
            # reasons as the wire codes them (protocol.NS3_REASONS)
            r = fates.radio.reason.astype(np.int64)
            dropped = np.isin(fates.radio.code, (LinkStatus.LOST, LinkStatus.COLLIDED))
            reason = np.where(dropped, np.where(r >= 252, r, r + 1), 0).astype(np.uint8)
            detail = (fates.radio.rx_dbm, fates.radio.snr_db, reason)
        return Relay(t, edges, status, received, arr, detail=detail)

    def _push_late(self, t: int, pending: _Outboxes) -> None:
        """Queue the frames the ns-3 backend left in flight earlier and delivered by t."""
        late = self.model.late(t)
        if late is None:
            return
        self._sent[t - 1] = pending
        for k in [k for k in self._sent if k < t - 1 - self.links.delay.max_steps]:
            del self._sent[k]
        self.counters.lost_in_flight += late.lost
        for s in np.unique(late.t_sent).tolist():
            sent = self._sent[s]
            sel = (late.t_sent == s) & np.isin(late.recv * self.n + late.send, sent.flying)
            self.line.push_edges(s, sent, late.recv[sel], late.send[sel],
                                 np.full(int(sel.sum()), t - s, np.int64))

    def _within_budget(self, t: int, i: int, rows: np.ndarray, senders: np.ndarray,
                       sizes: np.ndarray, status: np.ndarray) -> None:
        """Mark the frames towards i (edges ``rows``, from ``senders`` with payload ``sizes``
        bytes per sender) that do not fit i's byte budget ``OVER_BUDGET``."""
        prio = link_uniform(self.seed ^ _BUDGET_SALT, t, senders, i)
        used = 0
        order = np.argsort(prio, kind="stable")
        for e, j in zip(rows[order].tolist(), senders[order].tolist(), strict=True):
            size = int(sizes[j])
            if used + size <= self.budget:
                used += size
            else:
                status[e] = LinkStatus.OVER_BUDGET


class _Outboxes(Mapping[int, Message]):
    """The outboxes of step t_sent: agents' own ``Message`` s, and for every other agent the
    ``submit_all`` payload if there was one (its ``Message`` made only when looked up)."""

    def __init__(self, n: int, t_sent: int, own: dict[int, Message],
                 shared: np.ndarray | None) -> None:
        self.n, self.t_sent, self.own, self.shared = n, t_sent, own, shared
        self.rejected = np.zeros(n, bool)
        """(N,) bool: senders whose message of t_sent the plausibility check rejected."""
        self.flying = np.zeros(0, np.int64)
        """Sorted keys (receiver * n + sender) of the links whose frame of t_sent left the
        relay IN_FLIGHT: the only ones a backend's later arrivals may hand over."""

    def __getitem__(self, j: int) -> Message:
        m = self.own.get(j)
        if m is not None:
            return m
        if self.shared is None or not 0 <= j < self.n:
            raise KeyError(j)
        return Message(int(j), self.t_sent, self.shared)

    def __contains__(self, j: object) -> bool:
        return j in self.own or (self.shared is not None and isinstance(j, int)
                                 and 0 <= j < self.n)

    def __iter__(self) -> Iterator[int]:
        return iter(range(self.n)) if self.shared is not None else iter(sorted(self.own))

    def __len__(self) -> int:
        return self.n if self.shared is not None else len(self.own)

    def sent_and_sizes(self) -> tuple[np.ndarray, np.ndarray]:
        """(N,) bool who sent a frame, (N,) int64 its payload bytes."""
        sent = np.zeros(self.n, dtype=bool)
        sizes = np.zeros(self.n, dtype=np.int64)
        if self.shared is not None:
            sent[:], sizes[:] = True, self.shared.nbytes
        for j, m in self.own.items():
            sent[j], sizes[j] = True, m.payload.nbytes
        return sent, sizes
