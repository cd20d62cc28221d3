"""Agent ids without manual editing: a Zenoh queryable hands out 0..N-1, one per agent process.

Used by ``docker compose up`` (agents are identical replicas; none knows its index). One process
of the run (the world) hosts ``IdAllocator(session, run, n)``, a queryable on
``vgai/@v1/<run>/world/ids``; each agent calls ``claim_id(session, run)`` before declaring its
keys. The allocator is a single process, so two agents never get the same id; a claim carries
the claimant's Zenoh session id, so asking twice returns the same id; an id whose agent's
liveliness token (``agent/<i>/alive``) goes away is handed out again (a restarted container
takes its old place).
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

def ids_key(run: str) -> str:
    """``vgai/@v1/<run>/world/ids`` (``protocol.world_key``)."""
    return P.world_key(run, "ids")


class IdAllocator:
    """Hands out agent ids 0..n-1 to ``claim_id`` callers; a context manager."""

    def __init__(self, session: zenoh.Session, run: str, n: int) -> None:
        self.session, self.run, self.n = session, P.check_run(run), n
        self._lock = threading.Lock()
        self._by_claimant: dict[str, int] = {}
        self._free = list(range(n))
        self._seen_alive: set[int] = set()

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
            i = self._by_claimant.get(who) if who else None
            if i is None and self._free:
                i = self._free.pop(0)
                if who:
                    self._by_claimant[who] = i
        if i is None:
            query.reply_err(f"all {self.n} agent ids of run {self.run!r} are taken".encode())
            return
        log.info("agent id %d -> %s", i, who or "anonymous claimant")
        query.reply(ids_key(self.run), str(i).encode())

    def _on_alive(self, sample: zenoh.Sample) -> None:
        try:
            i = int(str(sample.key_expr).split("/")[-2])
        except ValueError:
            return
        with self._lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self._seen_alive.add(i)
            elif i in self._seen_alive:  # its agent went away: the id is free again
                self._seen_alive.discard(i)
                self._by_claimant = {k: v for k, v in self._by_claimant.items() if v != i}
                if i not in self._free:
                    self._free.append(i)
                    self._free.sort()


def claim_id(session: zenoh.Session, run: str, timeout: float = 60.0, retry: float = 0.2) -> int:
    """This process's agent id from the run's ``IdAllocator`` (retried until it answers)."""
    key, who = ids_key(run), str(session.zid())
    t_end = time.monotonic() + timeout
    last_err = "no allocator answered"
    while True:
        for reply in session.get(f"{key}?claimant={who}", timeout=min(2.0, timeout)):
            if reply.ok is not None:
                return int(reply.ok.payload.to_bytes().decode())
            last_err = reply.err.payload.to_bytes().decode(errors="replace")
            raise ConfigError(f"cannot claim an agent id on {key}: {last_err}; start no more "
                              f"agent processes than the run has agents (compose: --scale "
                              f"agent=N for --n N)")
        if time.monotonic() >= t_end:
            raise TimeoutError(f"no agent id from {key} within {timeout:g} s ({last_err}); is the "
                               f"world of run {run!r} up?")
        time.sleep(retry)  # the allocator is not up yet: poll again


__all__ = ["IdAllocator", "claim_id", "ids_key"]
