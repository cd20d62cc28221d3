"""Which agents the world reaches through a host's batch keys, from the hosts' liveliness tokens.

Contract (docs/RUNTIME.md, "Host batches"; ``protocol`` module docstring): an agent host that
takes batches declares ``host/<h>/alive``, ``<h> = protocol.host_name(ids)``. The world sends
every agent that a live host token covers its ``obs`` and ``inbox`` inside that host's
``host/<h>/obs`` and ``host/<h>/inbox`` batches, and every other agent on its own
``agent/<i>/...`` keys (hosts that claim their ids, ``vgai replay``). An id covered by two
tokens (a misconfigured second host, refused at its start) goes to the first name in sorted
order; a token naming ids outside 0..n-1 is logged and ignored. The routes are recomputed
only when a token comes or goes, so a step pays a dictionary lookup, not N.

With access control only host <h>'s own principal may declare ``host/<h>/alive`` and hear its
batches (``security.access_control``); without it a forged token can divert the world's
inputs for the agents it names (like every other forgery there, docs/RUNTIME.md "Trust model").
"""

from __future__ import annotations

import logging
import threading

import zenoh

from vgai_world.runtime import protocol as P

log = logging.getLogger(__name__)


class HostRoutes:
    """Live batch-taking hosts of run ``run`` (n agents); ``routes()`` is thread-safe."""

    def __init__(self, run: str, n: int) -> None:
        self.run, self.n = P.check_run(run), n
        self._lock = threading.Lock()
        self._hosts: dict[str, tuple[int, ...]] = {}
        self._cache: tuple[dict[str, list[int]], list[int]] | None = None

    def declare(self, session: zenoh.Session) -> list:
        """Watch ``host/*/alive``; returns the declaration (the caller undeclares it)."""
        return [session.liveliness().declare_subscriber(
            P.hosts_wildcard(self.run, "alive"),
            zenoh.handlers.Callback(self.on_alive, indirect=False), history=True)]

    def on_alive(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        try:
            name, _ = P.parse_host_key(key, self.run, "alive")
            ids = P.host_ids(name)
        except P.ProtocolError as e:
            log.warning("ignoring host token %s: %s", key, e)
            return
        if max(ids) >= self.n:
            log.error("host %s names agents outside 0..%d: its token is ignored (its agents "
                      "get their inputs on their own keys)", name, self.n - 1)
            return
        with self._lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self._hosts[name] = ids
            else:
                self._hosts.pop(name, None)
            self._cache = None
        log.info("host %s %s", name, "takes batches" if sample.kind == zenoh.SampleKind.PUT
                 else "left")

    def routes(self) -> tuple[dict[str, list[int]], list[int]]:
        """({host name: its agents, ascending}, the agents no live host token covers)."""
        with self._lock:
            if self._cache is None:
                by_host: dict[str, list[int]] = {}
                taken: set[int] = set()
                for name in sorted(self._hosts):
                    mine = [i for i in self._hosts[name] if i not in taken]
                    taken.update(mine)
                    if mine:
                        by_host[name] = mine
                self._cache = by_host, [i for i in range(self.n) if i not in taken]
            return self._cache
