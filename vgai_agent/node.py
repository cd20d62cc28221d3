"""Agent host: runs one or more agents' ``AgentPolicy`` over Zenoh on one shared session.

Each hosted agent i subscribes only to ``agent/<i>/obs`` and ``agent/<i>/inbox`` (direct
callbacks, ``Callback(f, indirect=False)``) and publishes only ``agent/<i>/action`` and
``agent/<i>/outbox``; agents in one host share nothing but the session and the worker thread
that runs their policies. When both the observation and the inbox of step t have arrived, agent i
runs ``policy.step(obs, inbox)`` and publishes its outbox, then its action, for t. The host
declares one liveliness token per agent after its subscribers, and stops when the world
publishes ``world/end``, when the world's token goes away, or when no world shows up in time.

With ``newest_only`` (the world's real-time mode) an agent that fell behind acts on its newest
complete step only: a step whose observation and inbox arrived while a newer complete one is
waiting is skipped (no action, no outbox for it).
"""

from __future__ import annotations

import json
import logging
import queue
import threading
import time
from collections.abc import Sequence

import numpy as np
import zenoh

from vgai_world.core.config import parse_index_list
from vgai_world.core.controller import AgentObs, AgentPolicy, Message
from vgai_world.runtime import protocol as P
from vgai_world.runtime.transport import publisher_options

log = logging.getLogger(__name__)


def pin_torch_threads() -> None:
    """One intra-op and one inter-op thread per agent process, if torch is loaded."""
    import sys

    torch = sys.modules.get("torch")
    if torch is None:
        return
    torch.set_num_threads(1)
    try:
        torch.set_num_interop_threads(1)
    except RuntimeError:  # already set, or parallel work already ran
        pass


class AgentHost:
    """Hosts ``policies[i]`` for the agent ids given; a context manager over its declarations."""

    def __init__(self, session: zenoh.Session, run: str, policies: dict[int, AgentPolicy],
                 newest_only: bool = False) -> None:
        self.session, self.run, self.policies = session, P.check_run(run), policies
        self.newest_only = newest_only
        self.skipped = 0
        """Steps skipped by ``newest_only``."""
        self.ids: Sequence[int] = sorted(policies)
        self._lock = threading.Lock()
        self._obs: dict[int, dict[int, AgentObs]] = {i: {} for i in self.ids}
        self._inbox: dict[int, dict[int, list[Message]]] = {i: {} for i in self.ids}
        self._ready: queue.Queue[tuple[int, int] | None] = queue.Queue()
        self._world_seen = threading.Event()
        self._stop = threading.Event()
        self.stop_reason = ""
        self.malformed = 0
        self.steps = {i: 0 for i in self.ids}
        self._decls: list = []

    def __enter__(self) -> AgentHost:
        s, run = self.session, self.run
        cb = zenoh.handlers.Callback
        pub = publisher_options()
        self._action = {i: s.declare_publisher(P.agent_key(run, i, "action"), **pub)
                        for i in self.ids}
        self._outbox = {i: s.declare_publisher(P.agent_key(run, i, "outbox"), **pub)
                        for i in self.ids}
        for i in self.ids:
            self._decls.append(s.declare_subscriber(
                P.agent_key(run, i, "obs"), cb(self._obs_cb(i), indirect=False)))
            self._decls.append(s.declare_subscriber(
                P.agent_key(run, i, "inbox"), cb(self._inbox_cb(i), indirect=False)))
        self._decls.append(s.declare_subscriber(P.world_key(run, "end"),
                                                cb(self._on_end, indirect=False)))
        self._decls.append(s.liveliness().declare_subscriber(
            P.world_key(run, "alive"), cb(self._on_world, indirect=False), history=True))
        self._tokens = [s.liveliness().declare_token(P.agent_key(run, i, "alive"))
                        for i in self.ids]
        return self

    def __exit__(self, *exc: object) -> None:
        for d in [*self._tokens, *self._decls, *self._action.values(), *self._outbox.values()]:
            try:
                d.undeclare()
            except Exception:  # session already closed
                pass

    # ---------------------------------------------------------------------------- callbacks
    def _reject(self, key: str, why: object) -> None:
        with self._lock:
            self.malformed += 1
        log.warning("rejected malformed message on %s: %s", key, why)

    def _obs_cb(self, i: int):
        def on_obs(sample: zenoh.Sample) -> None:
            try:
                obs = P.decode_obs(sample.payload.to_bytes())
                if obs.agent != i:
                    raise P.ProtocolError(f"observation for agent {obs.agent} on agent {i}'s key")
            except P.ProtocolError as e:
                self._reject(str(sample.key_expr), e)
                return
            self._arrived(i, obs.t, self._obs, obs)
        return on_obs

    def _inbox_cb(self, i: int):
        def on_inbox(sample: zenoh.Sample) -> None:
            try:
                t, agent, msgs = P.decode_inbox(sample.payload.to_bytes())
                if agent != i:
                    raise P.ProtocolError(f"inbox for agent {agent} on agent {i}'s key")
            except P.ProtocolError as e:
                self._reject(str(sample.key_expr), e)
                return
            self._arrived(i, t, self._inbox, msgs)
        return on_inbox

    def _arrived(self, i: int, t: int, into: dict, item: object) -> None:
        with self._lock:
            into[i][t] = item
            ready = t in self._obs[i] and t in self._inbox[i]
        if ready:
            self._ready.put((i, t))

    def _on_end(self, sample: zenoh.Sample) -> None:
        try:
            t, _, _, counters = P.decode_end(sample.payload.to_bytes())
        except P.ProtocolError as e:
            self._reject(str(sample.key_expr), e)
            return
        self._halt(f"world finished after {t} steps")

    def _on_world(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            self._world_seen.set()
        else:
            self._halt("world left")

    def _halt(self, reason: str) -> None:
        if not self._stop.is_set():
            self.stop_reason = reason
            self._stop.set()
            self._ready.put(None)

    # ---------------------------------------------------------------------------------- run
    def serve(self, world_timeout: float = 120.0) -> int:
        """Run policies as steps arrive until the world ends; returns steps run in total."""
        for p in self.policies.values():
            p.reset()
        started = time.monotonic()
        while not self._stop.is_set():
            try:
                item = self._ready.get(timeout=0.5)
            except queue.Empty:
                if not self._world_seen.is_set() and time.monotonic() - started > world_timeout:
                    self._halt(f"no world for run {self.run!r} within {world_timeout:g} s")
                continue
            if item is None:
                break
            self._step(*item)
        log.info("agents %s stop: %s (%d steps, %d malformed)", _ids(self.ids), self.stop_reason,
                 sum(self.steps.values()), self.malformed)
        return sum(self.steps.values())

    def _step(self, i: int, t: int) -> None:
        with self._lock:
            if self.newest_only and any(k > t and k in self._inbox[i] for k in self._obs[i]):
                self._obs[i].pop(t, None), self._inbox[i].pop(t, None)
                self.skipped += 1
                return
            obs = self._obs[i].pop(t, None)
            inbox = self._inbox[i].pop(t, None)
            for d in (self._obs[i], self._inbox[i]):  # anything older is never going to run
                for old in [k for k in d if k < t]:
                    del d[old]
        if obs is None or inbox is None:
            return
        try:
            u, payload = self.policies[i].step(obs, inbox)
        except Exception:
            log.exception("agent %d: policy failed at step %d; the world will use its fallback",
                          i, t)
            return
        ts = self.session.new_timestamp
        self._outbox[i].put(P.encode_outbox(t, i, np.asarray(payload)), timestamp=ts())
        self._action[i].put(P.encode_action(t, i, np.asarray(u, dtype=np.float64)),
                            timestamp=ts())
        self.steps[i] += 1


def fetch_world_config(session: zenoh.Session, run: str, timeout: float = 60.0) -> dict:
    """The world's ``world/config`` document (queried; retried until the world answers)."""
    key = P.world_key(run, "config")
    t_end = time.monotonic() + timeout
    while True:
        for reply in session.get(key, timeout=min(2.0, timeout)):
            if reply.ok is None:
                continue
            try:
                doc = json.loads(reply.ok.payload.to_bytes())
                if doc.get("type") != "config" or doc.get("version") != P.VERSION:
                    raise ValueError(f"type {doc.get('type')!r} version {doc.get('version')!r}")
                return doc
            except (ValueError, AttributeError) as e:
                raise P.ProtocolError(f"{key}: not a version-{P.VERSION} config ({e})") from None
        if time.monotonic() >= t_end:
            raise TimeoutError(f"no world answered {key} within {timeout:g} s; is the world of "
                               f"run {run!r} up and connected to the same router?")
        time.sleep(0.2)  # the world is not up yet: ask again


def _ids(ids: Sequence[int]) -> str:
    ids = list(ids)
    if ids and ids == list(range(ids[0], ids[-1] + 1)) and len(ids) > 2:
        return f"{ids[0]}..{ids[-1]}"
    return ",".join(map(str, ids))


def parse_ids(spec: str, n: int | None = None) -> list[int]:
    """'3' -> [3]; '0:4' -> 0..3; '1,5,7' -> [1, 5, 7]; distinct, below ``n`` if given."""
    return parse_index_list(spec, "agent ids", "I, START:STOP or a comma list", n,
                            distinct=True)
