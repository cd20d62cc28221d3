"""The lockstep collector: agents' ``action`` and ``outbox`` of the step in progress, over Zenoh.

Shared by the world process (``world_node``) and ``vgai replay --replace world --check``
(``recording.replay``), which stands in for the world. Contract (docs/RUNTIME.md, "Step
protocol" and "Faults"):

- ``begin(t)`` opens step t; the first decodable ``action`` / ``outbox`` of t from agent i on
  agent i's own key, or inside a ``host/<h>/reply`` pair of a host h that serves agent i
  (``protocol.host_ids``; each item is checked alone), is kept
  (``received_action`` / ``received_outbox``); a second one for the open step is counted
  ``duplicate``, logged and dropped (it is either a retransmission or a second sender on the
  key: a spoofer, or two hosts serving one id, which is also logged by the senders' Zenoh
  timestamp ids);
- an ``action`` without an array (``protocol.encode_policy_error``) means the agent's policy
  raised: the agent counts as done for the step, its action is None (the caller applies the
  fallback and counts ``policy_error``);
- liveliness tokens of ids outside 0..n-1 are ``stray``: logged and counted once per id, never
  taken for a present agent;
- ``collect(deadline)`` waits until every agent it waits for (default: every live one, i.e.
  holding its liveliness token) has sent both, or the deadline passes, then closes the step;
- a message for a step already closed is ``stale``; one for a future step, on a wrong key, with a
  mismatched agent field or undecodable is ``malformed``; each is logged with the reason, counted
  and dropped.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Iterable

import numpy as np
import zenoh

from vgai_world.runtime import batch_codec as BC
from vgai_world.runtime import protocol as P

log = logging.getLogger(__name__)

COUNTED = ("malformed", "stale", "received_action", "received_outbox", "duplicate", "stray")
"""The counters (names of ``protocol.COUNTERS``) the collector increments."""


class QuietLog:
    """Rejections logged without amplifying a flood: per step, the first ``per_step`` lines of
    each (sender, reason) go to the log, the rest are only counted, and ``flush`` (at the next
    step) writes one line for what was held back. The counters still count every message; only
    the log is bounded (a 10,000 msg/s flood made 9.9 MB of log in 10 s before)."""

    def __init__(self, logger: logging.Logger, per_step: int = 3) -> None:
        self.log, self.per_step = logger, per_step
        self.lock = threading.Lock()
        self.seen: dict[tuple[str, str], int] = {}
        self.held = 0

    def __call__(self, level: int, sender: str, reason: str, msg: str, *args: object) -> None:
        with self.lock:
            n = self.seen[(sender, reason)] = self.seen.get((sender, reason), 0) + 1
            if n > self.per_step:
                self.held += 1
                return
        self.log.log(level, msg, *args)

    def flush(self, t: int) -> None:
        """One summary line for the lines held back since the last flush (none if none)."""
        with self.lock:
            held, seen = self.held, self.seen
            self.held, self.seen = 0, {}
        if held:
            top = sorted(((n - self.per_step, k) for k, n in seen.items() if n > self.per_step),
                         reverse=True)[:3]
            self.log.warning("before step %d: %d more rejected messages not logged (most: %s)",
                             t, held, ", ".join(f"{n} from {s} ({r})" for n, (s, r) in top))


def _source(sample: zenoh.Sample) -> str:
    """The Zenoh timestamp id of the sending session ('' if unstamped)."""
    ts = sample.timestamp
    return "" if ts is None else str(ts.get_id())


class Lockstep:
    """Collects step t's replies of agents 0..n-1 of run ``run``; ``cv`` guards every field."""

    def __init__(self, run: str, n: int, counters: dict[str, int] | None = None) -> None:
        self.run, self.n = P.check_run(run), n
        self.cv = threading.Condition()
        self.counters = counters if counters is not None else {k: 0 for k in COUNTED}
        self.alive: set[int] = set()
        """Agents 0..n-1 whose liveliness token is up (each id once, however many tokens)."""
        self.strays: set[int] = set()
        """Ids outside 0..n-1 that declared a liveliness token (a mis-configured host)."""
        self.sources: dict[int, str] = {}
        """Agent -> Zenoh timestamp id of its first action: a second id is a second sender."""
        self.t = -1
        self.open = False
        self.running = False
        """True between the first ``begin`` and ``finish``: an agent leaving then is logged."""
        self.actions: dict[int, np.ndarray] = {}
        self.outboxes: dict[int, np.ndarray] = {}
        self.quiet = QuietLog(log)
        self.last_rx = time.monotonic()
        """monotonic() of the last action, outbox or reply sample taken (``drain``)."""

    def declare(self, session: zenoh.Session) -> list:
        """Subscribe to the run's actions, outboxes (per agent and in host replies) and agents'
        liveliness; returns the declarations (the caller undeclares them)."""
        cb = zenoh.handlers.Callback
        return [
            session.declare_subscriber(P.agents_wildcard(self.run, "action"),
                                       cb(self.on_action, indirect=False)),
            session.declare_subscriber(P.agents_wildcard(self.run, "outbox"),
                                       cb(self.on_outbox, indirect=False)),
            session.declare_subscriber(P.hosts_wildcard(self.run, "reply"),
                                       cb(self.on_host_reply, indirect=False)),
            session.liveliness().declare_subscriber(P.agents_wildcard(self.run, "alive"),
                                                    cb(self.on_alive, indirect=False),
                                                    history=True),
        ]

    # ---------------------------------------------------------------------------- callbacks
    def malformed(self, key: str, why: object) -> None:
        with self.cv:
            self.counters["malformed"] += 1
        self.quiet(logging.WARNING, key, "malformed", "rejected malformed message on %s: %s",
                   key, why)

    def on_alive(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        try:
            i = P.parse_agent_key(key, self.run, "alive")
        except P.ProtocolError as e:
            log.warning("ignoring liveliness token %s: %s", key, e)
            return
        if i >= self.n:
            with self.cv:
                new = i not in self.strays and sample.kind == zenoh.SampleKind.PUT
                if new:
                    self.strays.add(i)
                    self.counters["stray"] = self.counters.get("stray", 0) + 1
            if new:
                log.error("a host declared agent %d, outside 0..%d of run %s: it is not counted "
                          "as present; check that host's --ids and --n", i, self.n - 1, self.run)
            return
        with self.cv:
            if sample.kind == zenoh.SampleKind.PUT:
                self.alive.add(i)
            else:
                self.alive.discard(i)
                if self.running:
                    log.warning("agent %d left (liveliness token gone) at step %d", i, self.t)
            self.cv.notify_all()

    def on_action(self, sample: zenoh.Sample) -> None:
        self.last_rx = time.monotonic()
        self._store((self.actions, "action", [self._accept(sample, "action", P.decode_action)]))

    def on_outbox(self, sample: zenoh.Sample) -> None:
        self.last_rx = time.monotonic()
        self._store((self.outboxes, "outbox",
                     [self._accept(sample, "outbox", P.decode_outbox)]))

    def on_host_reply(self, sample: zenoh.Sample) -> None:
        """A ``host/<h>/reply`` pair: its outboxes and actions, kept under one lock and one
        wake-up of the step loop."""
        self.last_rx = time.monotonic()
        key = str(sample.key_expr)
        try:
            ids = set(P.host_ids(P.parse_host_key(key, self.run, "reply")[0]))
            _, outboxes, actions = P.decode_pair(sample.payload.to_bytes())
        except P.ProtocolError as e:
            self.malformed(key, e)
            return
        source = _source(sample)
        self._store((self.outboxes, "outbox",
                     self._accept_batch(key, ids, outboxes, source, "outbox")),
                    (self.actions, "action",
                     self._accept_batch(key, ids, actions, source, "action")))

    def _accept(self, sample: zenoh.Sample, leaf: str, decode: Callable
                ) -> tuple[int, int, np.ndarray | None, str] | None:
        key = str(sample.key_expr)
        try:
            i = P.parse_agent_key(key, self.run, leaf)
            if i >= self.n:
                raise P.ProtocolError(f"agent {i} outside 0..{self.n - 1}")
            t, agent, arr = decode(sample.payload.to_bytes())
            if agent != i:
                raise P.ProtocolError(f"agent field {agent} on agent {i}'s key")
        except P.ProtocolError as e:
            self.malformed(key, e)
            return None
        return i, t, arr, _source(sample)

    def _accept_batch(self, key: str, ids: set[int], items: list[memoryview], source: str,
                      leaf: str) -> list[tuple]:
        """The decodable ``leaf`` messages of one half of a host's pair, each checked as if it
        had come on its agent's key, and for an agent of that host (``ids``: the only principal
        that may put on its key under access control); every other item is malformed alone."""
        decode = P.decode_action if leaf == "action" else P.decode_outbox
        fast = (BC.decode_actions(items) if leaf == "action" else BC.decode_outboxes(items))
        got = []
        for item, quick in zip(items, fast, strict=True):
            try:
                t, agent, arr = quick if quick is not None else decode(item)
                if agent not in ids or agent >= self.n:
                    raise P.ProtocolError(f"agent {agent} in a batch of host {sorted(ids)}")
            except P.ProtocolError as e:
                self.malformed(key, e)
                continue
            got.append((agent, t, arr, source))
        return got

    def _store(self, *parts: tuple[dict[int, np.ndarray | None], str, list[tuple | None]]
               ) -> None:
        """Keep each (agent, t, array, source) of every (into, leaf, items) part under one
        lock and one wake-up."""
        why: list[tuple[int, str]] = []
        with self.cv:
            for into, leaf, items in parts:
                for got in items:
                    if got is not None:
                        why += self._store_one(into, leaf, *got)
            self.cv.notify_all()
        for i, w in why:
            reason = w.split(" for step")[0]  # one class per kind of rejection, whatever t
            if w.startswith("stale "):
                self.quiet(logging.INFO, f"agent {i}", reason, "%s", w.removeprefix("stale "))
            else:
                self.quiet(logging.WARNING, f"agent {i}", reason,
                           "rejected message from agent %d: %s", i, w)

    def _store_one(self, into: dict[int, np.ndarray | None], leaf: str, i: int, t: int,
                   arr: np.ndarray | None, source: str) -> list[tuple[int, str]]:
        """(holding ``cv``) store one reply; what to log about it, if anything."""
        if t == self.t and self.open:
            if i not in into:
                into[i] = arr
                self.counters[f"received_{leaf}"] += 1
                first = self.sources.setdefault(i, source) if source else ""
                if leaf == "action" and source and first != source:
                    log.error("agent %d's action comes from two Zenoh sessions (%s, then %s): "
                              "two hosts serve agent %d, or someone spoofs it", i, first,
                              source, i)
                return []
            self.counters["duplicate"] = self.counters.get("duplicate", 0) + 1
            return [(i, f"a second {leaf} of agent {i} for step {t} (from session "
                        f"{source or '?'})")]
        if t > self.t:
            self.counters["malformed"] += 1
            return [(i, f"{leaf} for step {t} while the world is at step {self.t}")]
        self.counters["stale"] += 1
        return [(i, f"stale {leaf} from agent {i} for step {t} (world at {self.t})")]

    # -------------------------------------------------------------------------------- steps
    def wait_until(self, done: Callable[[], bool], timeout: float) -> bool:
        """Wait (holding ``cv`` while testing) until ``done()``; False on timeout."""
        t_end = time.monotonic() + timeout
        with self.cv:
            while not done():
                left = t_end - time.monotonic()
                if left <= 0:
                    return False
                self.cv.wait(left)
        return True

    def begin(self, t: int) -> None:
        """Open step t with nothing received yet."""
        self.quiet.flush(t)
        with self.cv:
            self.t, self.open, self.running = t, True, True
            self.actions, self.outboxes = {}, {}

    def collect(self, deadline: float, ids: Iterable[int] | None = None
                ) -> tuple[dict[int, np.ndarray], dict[int, np.ndarray], set[int]]:
        """Wait for the open step's action and outbox of every agent in ``ids`` (default: the
        live ones), up to ``deadline`` seconds; close the step and return (actions, outboxes,
        agents alive at the close). An action is None where the agent reported a policy
        error."""
        want = None if ids is None else set(ids)

        def waiting() -> list[int]:
            pool = self.alive if want is None else want
            # an agent whose policy failed (action None) sends no outbox for the step
            return [i for i in pool if i not in self.actions
                    or (i not in self.outboxes and self.actions[i] is not None)]

        self.wait_until(lambda: not waiting(), deadline)
        with self.cv:
            if late := waiting():
                log.warning("step %d: deadline %.3g s passed waiting for agents %s", self.t,
                            deadline, sorted(late))
            self.open = False
            return dict(self.actions), dict(self.outboxes), set(self.alive)

    def drain(self, quiet: float = 0.25, limit: float = 5.0) -> bool:
        """Wait until no sample has arrived for ``quiet`` seconds (at most ``limit``): what
        peers sent before the end, a flood's backlog in this process's receive path included,
        is then counted. Zenoh cannot say what is still in flight from another process, so
        silence is the sign; False if the traffic did not stop within ``limit``."""
        t_end = time.monotonic() + limit
        while (left := quiet - (time.monotonic() - self.last_rx)) > 0:
            if time.monotonic() + left > t_end:
                log.warning("traffic on run %s did not stop within %g s of the end; the end "
                            "counters are those of then", self.run, limit)
                return False
            time.sleep(left)  # pacing: the condition is re-checked against last_rx
        return True

    def finish(self, t_end: int) -> None:
        """The run is over at ``t_end``: every later reply is stale."""
        self.quiet.flush(t_end)
        with self.cv:
            self.t, self.open, self.running = t_end, False, False
