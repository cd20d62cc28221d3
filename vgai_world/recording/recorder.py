"""The recorder process's core: subscribe to a run's whole key space and write it to MCAP.

It declares one subscriber on ``vgai/@v1/<run>/**`` (a direct callback that only enqueues, so
Zenoh's threads never wait on the disk) and a liveliness token ``vgai/@v1/<run>/recorder/alive``
that a world can wait for; a writer thread drains the queue into a ``RunWriter``. It stops when
the world's ``end`` message has arrived (believed only if it carries the run's steps, when
known, and the observations of the step before it were recorded: a forged early ``end`` is
recorded but does not stop it) and the queue has been quiet for ``linger`` seconds,
when the world's liveliness token (``world/alive``) goes away (the world crashed, or the router
is gone: a client session drops every remote token when its link drops), when ``stop()`` is
called (SIGTERM/SIGINT in ``vgai record``), or after ``timeout``; in every case the MCAP
file is finished. At the end it compares what it received with what the senders report
(``Recorder.report()``).
"""

from __future__ import annotations

import json
import logging
import queue
import struct
import threading
import time
from typing import Any

import zenoh

from vgai_world.recording.writer import CONFIG_SCHEMA, SUMMARY_SCHEMA, DiskFull, RunWriter
from vgai_world.runtime import protocol
from vgai_world.runtime.declarations import undeclare_all

log = logging.getLogger(__name__)

CONFIG_LEAF = "config"
"""``vgai/@v1/<run>/world/config``: JSON {"flock": FlockConfig, "runtime": RuntimeConfig, ...}
published by the world at start (``world/config``, docs/RUNTIME.md); stored as MCAP metadata."""
SEQ = struct.Struct("<Q")
"""Optional Zenoh attachment of a sample: the sender's per-key sequence number."""
_SKIP_TYPES = ("malformed", "config")


def publish_ns(sample: zenoh.Sample) -> int:
    """Sender time of a sample: its Zenoh timestamp (HLC, UNIX epoch ns), else now."""
    ts = sample.timestamp
    if ts is not None:
        return int(ts.get_time_as_ntp64().as_nanos())
    return time.time_ns()


class Recorder:
    """Records one run; a context manager over its Zenoh declarations."""

    def __init__(self, session: zenoh.Session, run: str, writer: RunWriter,
                 config: dict[str, Any] | None = None) -> None:
        self.session, self.run, self.writer = session, protocol.check_run(run), writer
        self._q: queue.SimpleQueue[tuple[str, bytes, int, int | None] | None] = \
            queue.SimpleQueue()
        self._stop = threading.Event()
        self.ended = threading.Event()
        """Set once the world's ``end`` message has been written."""
        self.world_gone = threading.Event()
        """Set when a world's liveliness token that was up went away."""
        self._world_seen = False
        self.received: dict[str, int] = {}
        """Messages received per type (obs, inbox, action, ...; 'malformed')."""
        self.end_counters: dict[str, int] = {}
        self.n: int | None = None
        self.config: dict[str, Any] = {}
        self._last = time.monotonic()
        self._host_prefix = f"{protocol.run_root(self.run)}/host/"
        self._meta_written = False
        if config:
            self._set_config(config)

    def __enter__(self) -> Recorder:
        self._sub = self.session.declare_subscriber(
            f"{protocol.run_root(self.run)}/**",
            zenoh.handlers.Callback(self._on_sample, indirect=False))
        self._token = self.session.liveliness().declare_token(protocol.recorder_key(self.run))
        self._world = self.session.liveliness().declare_subscriber(
            protocol.world_key(self.run, "alive"),
            zenoh.handlers.Callback(self._on_world, indirect=False), history=True)
        # A world that is already up serves its config on request.
        try:
            for reply in self.session.get(protocol.world_key(self.run, CONFIG_LEAF), timeout=1.0):
                if reply.ok is not None:
                    self._q.put((str(reply.ok.key_expr), reply.ok.payload.to_bytes(),
                                 time.time_ns(), None))
        except zenoh.ZError as e:  # no world yet: it will publish its config when it starts
            log.debug("config query: %s", e)
        return self

    def __exit__(self, *exc: object) -> None:
        undeclare_all((self._token, self._world, self._sub))

    def _on_sample(self, sample: zenoh.Sample) -> None:
        att = sample.attachment
        seq = None
        if att is not None:
            b = att.to_bytes()
            if len(b) == SEQ.size:
                seq = SEQ.unpack(b)[0]
        self._q.put((str(sample.key_expr), sample.payload.to_bytes(), publish_ns(sample), seq))

    def _on_world(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            self._world_seen = True
        elif self._world_seen:
            self.world_gone.set()
            self._q.put(None)  # wake serve()

    def _set_config(self, cfg: dict[str, Any]) -> None:
        self.config = cfg
        flock = cfg.get("flock", cfg)
        self.writer.set_config(flock)
        self.n = flock.get("n", self.n)

    def _write_run_metadata(self) -> None:
        """The one ``vgai.run`` record: written at the first step message once the world's own
        config is known (it is published before step 0), else at ``finish()``."""
        if self._meta_written:
            return
        self._meta_written = True
        flock = self.config.get("flock", self.config)
        w = self.writer
        self.writer.add_metadata("vgai.run", {
            "run": self.run, "config": json.dumps(flock), "full": json.dumps(self.config),
            "log_time": w.log_time_mode, "start_ns": "" if w.start_ns is None else w.start_ns})

    def stop(self) -> None:
        """Ask ``serve`` to finish (safe from a signal handler)."""
        self._stop.set()
        self._q.put(None)

    def serve(self, linger: float = 0.5, timeout: float | None = None) -> str:
        """Write until the run ends (then ``linger`` quiet seconds), stop() or timeout."""
        deadline = None if timeout is None else time.monotonic() + timeout
        reason = "stopped"
        while True:
            if self._stop.is_set():
                break
            if deadline is not None and time.monotonic() > deadline:
                reason = "timeout"
                log.warning("recorder: --timeout reached before the run ended")
                break
            wait = 0.1
            if self.world_gone.is_set() and not self.ended.is_set():
                quiet = time.monotonic() - self._last
                if quiet >= linger:
                    reason = "world left before its end message"
                    log.warning("recorder: the world of run %s left without an end message "
                                "(crashed, or the router is gone); finishing the file",
                                self.run)
                    break
                wait = linger - quiet
            elif self.ended.is_set():
                quiet = time.monotonic() - self._last
                if quiet >= linger:
                    reason = "run ended"
                    break
                wait = linger - quiet
            try:
                try:
                    item = self._q.get(timeout=min(wait, 0.1))
                except queue.Empty:
                    self.writer.tick()  # idle: still push the open chunk to disk on time
                    continue
                if item is not None:
                    self._handle(*item)
            except DiskFull as e:
                # one line, not a traceback: the file is valid as last committed
                log.error("recorder: %s", e.strerror)
                return "disk full"
        try:
            self._drain()
        except DiskFull as e:
            log.error("recorder: %s", e.strerror)
            return "disk full"
        return reason

    def _drain(self) -> None:
        while True:
            try:
                item = self._q.get_nowait()
            except queue.Empty:
                return
            if item is not None:
                self._handle(*item)

    def _handle(self, key: str, payload: bytes, pub_ns: int, seq: int | None) -> None:
        self._last = time.monotonic()
        if key.endswith(f"/world/{CONFIG_LEAF}"):
            try:
                cfg = json.loads(payload)
            except ValueError as e:
                log.warning("run config on %s is not JSON (%s); ignored", key, e)
                return
            if not self.config or ("flock" in cfg and "flock" not in self.config):
                self._set_config(cfg)  # the world's own document beats a --config guess
            self.received["config"] = self.received.get("config", 0) + 1
            if self.received["config"] == 1:  # a published copy and a query reply: keep one
                self.writer.write_json(key, "vgai.config", CONFIG_SCHEMA, payload, pub_ns)
            return
        if key.startswith(self._host_prefix):
            typs = self._write_batch(key, payload, pub_ns)
            for typ in typs:
                self.received[typ] = self.received.get(typ, 0) + 1
            if set(typs) - {"malformed"} and "flock" in self.config:
                self._write_run_metadata()
            return
        typ = self.writer.write(key, payload, pub_ns, seq)
        self.received[typ] = self.received.get(typ, 0) + 1
        if typ != "malformed" and "flock" in self.config:
            self._write_run_metadata()
        if typ == "end":
            try:
                t, pos, _, counters = protocol.decode_end(payload)
            except protocol.ProtocolError as e:
                log.warning("end message does not decode (%s)", e)
                self.ended.set()
                return
            steps = self.config.get("flock", self.config).get("steps")
            seen = self.writer.latest.get("obs", -1)
            if (steps is not None and t != steps) or seen < t - 1:
                log.warning("recorder: ignoring an end after %d steps (run of %s steps, "
                            "observations recorded up to step %d): not the world's; recording "
                            "on", t, steps, seen)
                return
            self.end_counters = counters
            self.n = len(pos)
            self.steps = t
            self.ended.set()

    def _write_batch(self, key: str, payload: bytes, pub_ns: int) -> list[str]:
        """A host batch (``host/<h>/<leaf>``, a pair for ``reply``) written as the per-agent
        messages it carries, each on its agent's key (``agent/<i>/<leaf>``): the recording is
        the same whichever way the messages travelled. An item of another type than its
        batch's or for an agent not of host h is kept as malformed, like anything else that
        breaks the contract. Types written, per item."""
        try:
            host, key_leaf = protocol.parse_host_key(key, self.run)
            ids = set(protocol.host_ids(host))
            leaves = protocol.BATCH_LEAVES.get(key_leaf)
            if leaves is None:
                raise protocol.ProtocolError(
                    f"host leaf {key_leaf!r} carries no batch (batches: "
                    f"{sorted(protocol.BATCH_LEAVES)})")
            parts = (protocol.decode_pair(payload)[1:] if len(leaves) == 2 else
                     [protocol.decode_batch(payload)[1]])
            halves = zip(leaves, parts, strict=True)
        except protocol.ProtocolError as e:
            return [self.writer.write_malformed(key, payload, str(e), pub_ns)]
        typs = []
        for leaf, items in halves:
            typs += self._write_items(key, host, ids, leaf, items, pub_ns)
        return typs

    def _write_items(self, key: str, host: str, ids: set[int], leaf: str,
                     items: list[memoryview], pub_ns: int) -> list[str]:
        typs = []
        for item in items:
            try:
                typ, _, agent = protocol.message_head(item)
                if typ != leaf or agent not in ids:
                    raise protocol.ProtocolError(f"a {typ!r} for agent {agent} in host {host}'s "
                                                 f"{leaf!r} batch")
            except protocol.ProtocolError as e:
                typs.append(self.writer.write_malformed(key, bytes(item), str(e), pub_ns))
                continue
            typs.append(self.writer.write(protocol.agent_key(self.run, agent, leaf),
                                          bytes(item), pub_ns, None))
        return typs

    def expected(self) -> dict[str, int]:
        """Messages the world says it sent, per type (from its end counters and N)."""
        steps, n = self.end_counters.get("steps"), self.n
        if steps is None or n is None:
            return {}
        exp = {"obs": steps * n, "inbox": steps * n, "state": steps, "links": steps, "end": 1}
        if "sent" in self.end_counters:
            exp["outbox"] = self.end_counters["sent"]
        for k, v in self.end_counters.items():  # explicit counts beat the derived ones
            for prefix in ("published_", "received_"):
                if k.startswith(prefix):
                    exp[k.removeprefix(prefix)] = v
        if "links" in exp and "links" not in self.received:
            # world/links carries ``link_edges`` messages (older worlds: the dense ``links``)
            exp["link_edges"] = exp.pop("links")
        return exp

    def report(self) -> dict[str, Any]:
        """{'received': per type, 'expected': per type, 'reported': the world's counters}."""
        return {"received": dict(self.received), "expected": self.expected(),
                "reported": dict(self.end_counters)}

    def finish(self) -> dict[str, Any]:
        """Write the summary document and return the report (the caller closes the writer)."""
        self._write_run_metadata()
        rep = self.report()
        topic = protocol.recorder_key(self.run, "summary")
        self.writer.write_doc(topic, "vgai.recorder_summary", SUMMARY_SCHEMA, rep)
        self.writer.add_metadata("vgai.recorder", {k: json.dumps(v) for k, v in rep.items()})
        return rep


def format_report(rep: dict[str, Any]) -> str:
    """A table: per message type, received vs expected, then the world's counters."""
    rows = ["type        received  expected"]
    exp = rep.get("expected", {})
    for typ in sorted(set(rep["received"]) | set(exp)):
        if typ in _SKIP_TYPES and typ not in rep["received"]:
            continue
        e = exp.get(typ)
        rcv = rep["received"].get(typ, 0)
        flag = "" if e is None or e == rcv else "   <- MISSING" if rcv < e else "   <- extra"
        rows.append(f"{typ:<10} {rcv:>9} {('-' if e is None else e):>9}{flag}")
    if rep.get("reported"):
        rows.append("world reports: " + ", ".join(f"{k}={v}" for k, v in rep["reported"].items()))
    else:
        rows.append("world reports: nothing (no end message recorded)")
    return "\n".join(rows)


__all__ = ["CONFIG_LEAF", "Recorder", "format_report", "publish_ns"]
