"""Agent ids without manual editing: a Zenoh queryable hands out 0..N-1, one per agent process.

For runs *without* access control only (``vgai agent --id auto``, e.g. identical replicas on a
trusted network). Under access control a host's ids are bound to its credentials when they
are made (``vgai secure init``, one user per host: docs/RUNTIME.md, "Trust model"); no host may
query ``world/ids`` there, so nobody can claim ids, or take them from others, by asking.

One process of the run (the world) hosts ``IdAllocator(session, run, n, lease)``, a queryable
on ``vgai/@v1/<run>/world/ids``; each agent calls ``claim_id(session, run)`` before declaring
its keys. The allocator is a single process, so two agents never get the same id; a claim
carries the claimant's Zenoh session id, so asking twice returns the same id; an id whose
agent's liveliness token (``agent/<i>/alive``) goes away is handed out again (a restarted
container takes its old place).

Lease: a claimed id is held for ``lease`` seconds (``RuntimeConfig.id_lease``, default
``LEASE_S``) until its agent's token appears; an id whose holder never comes within that time
is free again (a crashed claimant, or claims under made-up names, no longer lock the run
out). While every id is claimed but some are still only leased, the allocator answers
"pending" and ``claim_id`` keeps asking until its timeout; "all taken" (a one-line error) only
once every id's agent is up. An id whose token is up without a claim (an agent given ``--id``)
is not handed out either.
"""

from __future__ import annotations

import logging
import threading
import time

import zenoh

from vgai_world.core.config import ConfigError
from vgai_world.runtime import protocol as P
from vgai_world.runtime.declarations import undeclare_all

log = logging.getLogger(__name__)

LEASE_S = 60.0
"""Default seconds a claimed id waits for its agent's liveliness token (a claimant builds
and warms up its controller in between: a vision CNN takes a few seconds)."""
PENDING = "pending"
"""Prefix of the allocator's answer while every id is claimed but not all are up yet."""


def ids_key(run: str) -> str:
    """``vgai/@v1/<run>/world/ids`` (``protocol.world_key``)."""
    return P.world_key(run, "ids")


class IdAllocator:
    """Hands out agent ids 0..n-1 to ``claim_id`` callers, each leased for ``lease`` seconds
    until its agent's token appears (module docstring); a context manager."""

    def __init__(self, session: zenoh.Session, run: str, n: int, lease: float = LEASE_S,
                 clock=time.monotonic) -> None:
        if not lease > 0:
            raise ConfigError(f"id lease {lease!r}: give a positive number of seconds")
        self.session, self.run, self.n = session, P.check_run(run), n
        self.lease, self._clock = float(lease), clock
        self._lock = threading.Lock()
        self._by_claimant: dict[str, int] = {}
        self._free = list(range(n))
        self._seen_alive: set[int] = set()
        self._leased: dict[int, float] = {}
        """Claimed id -> when its lease ends (until its token appears)."""

    def __enter__(self) -> IdAllocator:
        cb = zenoh.handlers.Callback
        self._q = self.session.declare_queryable(ids_key(self.run),
                                                 cb(self._on_query, indirect=False))
        self._live = self.session.liveliness().declare_subscriber(
            P.agents_wildcard(self.run, "alive"), cb(self._on_alive, indirect=False))
        return self

    def __exit__(self, *exc: object) -> None:
        undeclare_all((self._q, self._live))

    def _on_query(self, query: zenoh.Query) -> None:
        who = str(query.parameters.get("claimant") or "")
        with self._lock:
            self._expire(self._clock())
            i = self._by_claimant.get(who) if who else None
            if i is None and self._free:
                i = self._free.pop(0)
                self._leased[i] = self._clock() + self.lease
                if who:
                    self._by_claimant[who] = i
            leased = sorted(self._leased)
        if i is None:
            if leased:  # some holder may never come: its lease frees the id, ask again
                query.reply_err(f"{PENDING}: every agent id of run {self.run!r} is claimed; "
                                f"ids {leased} wait for their agents (a lease of "
                                f"{self.lease:g} s each)".encode())
            else:
                query.reply_err(f"all {self.n} agent ids of run {self.run!r} are taken"
                                .encode())
            return
        log.info("agent id %d -> %s", i, who or "anonymous claimant")
        query.reply(ids_key(self.run), str(i).encode())

    def _expire(self, now: float) -> None:
        """Free every leased id whose agent did not come in time (the lock held)."""
        for i, until in list(self._leased.items()):
            if until <= now:
                del self._leased[i]
                self._release(i)
                log.warning("agent id %d of run %s: claimed, but its agent never came within "
                            "%g s (the id lease); free again", i, self.run, self.lease)

    def _release(self, i: int) -> None:
        self._by_claimant = {k: v for k, v in self._by_claimant.items() if v != i}
        if i not in self._free:
            self._free.append(i)
            self._free.sort()

    def _on_alive(self, sample: zenoh.Sample) -> None:
        try:
            i = int(str(sample.key_expr).split("/")[-2])
        except ValueError:
            return
        if not 0 <= i < self.n:
            return
        with self._lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self._seen_alive.add(i)
                self._leased.pop(i, None)  # its holder came: held while its token lives
                if i in self._free:  # an agent given --id i: not ours to hand out
                    self._free.remove(i)
            elif i in self._seen_alive:  # its agent went away: the id is free again
                self._seen_alive.discard(i)
                self._release(i)


def claim_id(session: zenoh.Session, run: str, timeout: float = 60.0, retry: float = 0.2) -> int:
    """This process's agent id from the run's ``IdAllocator``, asked again every ``retry``
    seconds while none answers or every id is leased to a claimant not yet up ("pending").
    ConfigError once every id's agent is up; TimeoutError after ``timeout`` seconds."""
    key, who = ids_key(run), str(session.zid())
    t_end = time.monotonic() + timeout
    last_err = ("no allocator answered (a run under access control hands out no ids: give "
                "each host its ids, --ids, with its own credentials)")
    while True:
        for reply in session.get(f"{key}?claimant={who}", timeout=min(2.0, timeout)):
            if reply.ok is not None:
                return int(reply.ok.payload.to_bytes().decode())
            last_err = reply.err.payload.to_bytes().decode(errors="replace")
            if not last_err.startswith(PENDING):
                raise ConfigError(f"cannot claim an agent id on {key}: {last_err}; start no "
                                  f"more agent processes than the run has agents")
        if time.monotonic() >= t_end:
            raise TimeoutError(f"no agent id from {key} within {timeout:g} s ({last_err}); is the "
                               f"world of run {run!r} up?")
        time.sleep(retry)  # no allocator yet, or only leased ids: ask again


__all__ = ["LEASE_S", "PENDING", "IdAllocator", "claim_id", "ids_key"]
