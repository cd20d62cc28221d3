"""MCAP writer of a run: one channel per Zenoh key, JSON documents with JSON Schemas, zstd chunks.

See ``vgai_world.recording`` for the recording contract (channels, schemas, timing). Besides the
vgai channels it writes the Foxglove-native ones derived from them (``recording.foxglove``).
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path
from typing import Any

from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer

from vgai_world.recording import codec
from vgai_world.recording.durable import CommittedFile, DiskFull
from vgai_world.recording.foxglove import SCHEMAS as FOXGLOVE_SCHEMAS
from vgai_world.recording.foxglove import FoxgloveChannels
from vgai_world.runtime import protocol
from vgai_world.runtime.paths import keep_old

log = logging.getLogger(__name__)

PROFILE = "vgai"
"""MCAP header profile of vgai recordings."""
COMPRESSIONS = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                "none": CompressionType.NONE}
MALFORMED_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema", "title": "vgai.malformed",
    "type": "object", "required": ["key", "reason", "payload"],
    "properties": {"key": {"type": "string"}, "reason": {"type": "string"},
                   "payload": {"type": "string", "contentEncoding": "base64",
                               "description": "the payload, or its first MALFORMED_KEEP bytes"},
                   "length": {"type": "integer", "description": "the payload's size in bytes"},
                   "sha256": {"type": "string", "description": "hex digest of the whole payload"},
                   "truncated": {"type": "boolean"}},
}
MALFORMED_KEEP = 4096
"""Bytes of a malformed payload a recording keeps. A longer one is kept as this prefix, its
length and its sha256: enough to tell what it was and to match it against a sender's copy,
while a peer that sends 50 MB of garbage cannot make the recording 50 MB longer."""
CONFIG_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema", "title": "vgai.config",
    "description": "the world's resolved run configuration (FlockConfig, RuntimeConfig, ...)",
    "type": "object", "properties": {"flock": {"type": "object"}, "runtime": {"type": "object"},
                                     "controller": {"type": ["string", "null"]},
                                     "checkpoint": {"type": ["string", "null"]}},
}
SUMMARY_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema", "title": "vgai.recorder_summary",
    "type": "object", "required": ["received", "reported"],
    "properties": {"received": {"type": "object"}, "reported": {"type": "object"},
                   "expected": {"type": "object"}},
}


LOG_TIMES = ("wall", "sim")
"""``log_time`` clocks: ``wall`` = the run's start (UNIX ns) + t x T_s, so a player plays the
run in real time at 1x; ``sim`` = t x T_s from 0 (the old behaviour: the file starts in 1970)."""


def sim_time_ns(t: int, ts: float) -> int:
    """Simulation time of step ``t``: t x T_s in nanoseconds (negative steps clamp to 0)."""
    return max(0, round(t * ts * 1e9))


class RunWriter:
    """Writes one run's messages into an MCAP file; a context manager that always finishes it.

    ``write(key, payload, publish_ns)`` decodes the payload with the wire contract; a payload
    that does not decode is kept (base64, up to ``MALFORMED_KEEP`` bytes, with its length and
    hash) on ``<root>/<run>/recorder/malformed`` with the reason, so nothing received goes
    unrecorded.

    ``log_time`` (``log_time='wall'``, the default): ``start_ns`` + t x T_s, where ``start_ns``
    is fixed by the first step message written, as its sender's timestamp minus t x T_s (the
    run's start on the world's clock); ``'sim'``: t x T_s. ``foxglove`` (default true) adds the
    Foxglove-native channels of ``recording.foxglove``; ``camera_views`` (default true) their
    per-view camera images.
    """

    def __init__(self, path: Path | str, run: str, ts: float, *, chunk_size: int = 1 << 20,
                 compression: str = "zstd", flush_every_s: float = 0.5,
                 log_time: str = "wall", foxglove: bool = True,
                 camera_views: bool = True) -> None:
        if compression not in COMPRESSIONS:
            raise ValueError(f"compression {compression!r}: use one of {sorted(COMPRESSIONS)}")
        if log_time not in LOG_TIMES:
            raise ValueError(f"log_time {log_time!r}: use one of {LOG_TIMES}")
        self.log_time_mode = log_time
        self.start_ns: int | None = None
        """UNIX ns of step 0 in ``wall`` mode, once the first step message was written."""
        self.foxglove = FoxgloveChannels(ts, camera_views) if foxglove else None
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        keep_old(self.path)  # never overwrite a recording: keep the old one beside it
        self.run = protocol.check_run(run)
        self.ts = ts
        # every commit leaves a complete MCAP on disk (durable.py): a SIGKILL or a full disk
        # leaves a file stock readers open
        self._file = CommittedFile(self.path)
        self._w = Writer(self._file, chunk_size=chunk_size,
                         compression=COMPRESSIONS[compression])
        self._w.start(profile=PROFILE, library="vgai")
        self.failed: str | None = None
        """Why writing stopped (a full disk), None while it goes on."""
        self.committed: dict[str, int] = {}
        """Message type -> the latest step of that type on disk (committed)."""
        try:
            self._file.commit()  # the header now: a full disk is refused before the run
        except OSError:
            self._file.close()
            self.path.unlink(missing_ok=True)
            raise
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._seq: dict[int, int] = {}
        self.counts: dict[str, int] = {}
        """Messages written per topic."""
        self.malformed = 0
        self.latest: dict[str, int] = {}
        """Message type -> the latest step written of that type."""
        self._flush_every = flush_every_s
        self._last_flush = time.monotonic()
        self._last_log_time = 0
        self._closed = False

    def set_config(self, flock: dict[str, Any]) -> None:
        """Use the run's resolved FlockConfig (a dict): its T_s, and the Foxglove link radius."""
        if "ts" in flock:
            self.ts = float(flock["ts"])
        if self.foxglove is not None:
            self.foxglove.configure(flock)

    def log_time_of(self, t: int, publish_ns: int) -> int:
        """The ``log_time`` of a message of step ``t`` sent at ``publish_ns`` (fixes the
        anchor on the first call in ``wall`` mode)."""
        sim = sim_time_ns(t, self.ts)
        if self.log_time_mode == "sim":
            return sim
        if self.start_ns is None:
            self.start_ns = max(0, int(publish_ns) - sim)
        return self.start_ns + sim

    def _log_time_now(self, publish_ns: int) -> int:
        """log_time for a message without a step: the last one written, else its send time."""
        if self._last_log_time or self.log_time_mode == "sim":
            return self._last_log_time
        return int(publish_ns)

    # -------------------------------------------------------------------------------- channels
    def _schema(self, name: str, schema: dict[str, Any]) -> int:
        if name not in self._schemas:
            self._schemas[name] = self._w.register_schema(
                name=name, encoding=SchemaEncoding.JSONSchema, data=codec.schema_bytes(schema))
        return self._schemas[name]

    def _channel(self, topic: str, schema_name: str, schema: dict[str, Any],
                 metadata: dict[str, str] | None = None) -> int:
        if topic not in self._channels:
            sid = self._schema(schema_name, schema)
            self._channels[topic] = self._w.register_channel(
                topic=topic, message_encoding=MessageEncoding.JSON, schema_id=sid,
                metadata=metadata or {})
        return self._channels[topic]

    def _add(self, cid: int, topic: str, doc: dict[str, Any] | bytes, log_time: int,
             publish_ns: int, seq: int | None) -> None:
        if seq is None:
            seq = self._seq.get(cid, 0)
        self._seq[cid] = seq + 1
        data = doc if isinstance(doc, bytes) else json.dumps(doc, separators=(",", ":")).encode()
        before = self._file.pending
        self._w.add_message(channel_id=cid, log_time=log_time, data=data,
                            publish_time=publish_ns, sequence=seq & 0xFFFFFFFF)
        self.counts[topic] = self.counts.get(topic, 0) + 1
        self._last_log_time = max(self._last_log_time, log_time)
        if self._file.pending > before:  # mcap closed a chunk, this message in it: on disk now
            self._commit()

    def _commit(self) -> None:
        """Commit what mcap has written (whole chunks); on a full disk stop for good with
        DiskFull, whose message says which steps the file holds."""
        try:
            self._file.commit()
        except DiskFull as e:
            self._fail(e)
        self.committed = dict(self.latest)

    def _fail(self, e: DiskFull) -> None:
        at = max(self.latest.values(), default=-1)
        last = self.committed.get("state")
        held = f"steps 0..{last}" if last is not None else "no complete step"
        self.failed = (f"disk full after step {at}; the file holds {held} ({e.strerror}) and "
                       f"stays readable; recording stopped")
        raise DiskFull(e.errno, self.failed) from None

    # ----------------------------------------------------------------------------------- write
    def write(self, key: str, payload: bytes, publish_ns: int, seq: int | None = None) -> str:
        """Record one Zenoh sample; returns its message type, or 'malformed' (DiskFull when
        the disk is full; nothing more is written then)."""
        if self.failed is not None:
            return "dropped"
        try:
            env = protocol.decode(payload)
        except protocol.ProtocolError as e:
            return self.write_malformed(key, payload, str(e), publish_ns)
        log_time = self.log_time_of(env.t, publish_ns)
        self.latest[env.type] = max(self.latest.get(env.type, env.t), env.t)
        doc, image = codec.to_doc(env)
        if image is not None:
            itopic = f"{key}/image"
            icid = self._channel(itopic, codec.RAW_IMAGE, codec.RAW_IMAGE_SCHEMA,
                                 {"source": key})
            self._add(icid, itopic, codec.image_doc(image, log_time, f"agent_{doc['agent']}"),
                      log_time, publish_ns, seq)
        cid = self._channel(key, f"vgai.{env.type}", codec.json_schema(env.type),
                            {"type": env.type})
        self._add(cid, key, doc, log_time, publish_ns, seq)
        if self.foxglove is not None:
            for d in self.foxglove.derive(key, doc, log_time, image):
                dcid = self._channel(d.topic, d.schema, FOXGLOVE_SCHEMAS[d.schema], d.metadata)
                self._add(dcid, d.topic, d.doc, log_time, publish_ns, None)
        self._maybe_flush()
        return env.type

    def write_malformed(self, key: str, payload: bytes, reason: str, publish_ns: int) -> str:
        """Keep a payload received on ``key`` that breaks the contract (base64: whole up to
        ``MALFORMED_KEEP`` bytes, else that prefix), its length, sha256 and the reason, on
        ``<root>/<run>/recorder/malformed``; returns 'malformed'."""
        import base64
        import hashlib

        if self.failed is not None:
            return "dropped"
        payload = bytes(payload)
        self.malformed += 1
        log.warning("malformed payload on %s (%s); kept in the recording", key, reason[:200])
        topic = protocol.recorder_key(self.run, "malformed")
        cid = self._channel(topic, "vgai.malformed", MALFORMED_SCHEMA)
        self._add(cid, topic, {"key": key, "reason": reason[:1000],
                               "payload": base64.b64encode(payload[:MALFORMED_KEEP]).decode(),
                               "length": len(payload),
                               "sha256": hashlib.sha256(payload).hexdigest(),
                               "truncated": len(payload) > MALFORMED_KEEP},
                  self._log_time_now(publish_ns), publish_ns, None)
        self._maybe_flush()
        return "malformed"

    def write_doc(self, topic: str, schema_name: str, schema: dict[str, Any],
                  doc: dict[str, Any], log_time: int | None = None) -> None:
        """Record a document of the recorder's own (e.g. its end-of-run summary)."""
        if self.failed is not None:
            return
        cid = self._channel(topic, schema_name, schema)
        now = time.time_ns()
        lt = self._log_time_now(now) if log_time is None else log_time
        self._add(cid, topic, doc, lt, now, None)

    def write_json(self, topic: str, schema_name: str, schema: dict[str, Any], data: bytes,
                   publish_ns: int, log_time: int | None = None) -> None:
        """Record a sample whose payload is already a JSON document (e.g. world/config);
        ``log_time`` defaults to 0 (``sim``) or ``publish_ns`` (``wall``)."""
        if self.failed is not None:
            return
        if log_time is None:
            log_time = 0 if self.log_time_mode == "sim" else int(publish_ns)
        cid = self._channel(topic, schema_name, schema)
        last = self._last_log_time  # a config sent before the run must not move the clock
        self._add(cid, topic, bytes(data), log_time, publish_ns, None)
        self._last_log_time = last

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """One MCAP metadata record (values converted with ``str``)."""
        if self.failed is None:
            self._w.add_metadata(name, {k: str(v) for k, v in data.items()})

    def _maybe_flush(self) -> None:
        if self.failed is None and time.monotonic() - self._last_flush >= self._flush_every:
            self.flush()

    def tick(self) -> None:
        """Call while idle: flushes the open chunk once it is ``flush_every_s`` old."""
        self._maybe_flush()

    def flush(self) -> None:
        """Close the chunk in progress and commit it to the file (a crash keeps it)."""
        if self.failed is not None:
            return
        try:
            self._w.flush()  # mcap's flush ends with the stream's flush: our commit
        except DiskFull as e:
            self._fail(e)
        self.committed = dict(self.latest)
        self._last_flush = time.monotonic()

    def close(self) -> None:
        """Finish the file: last chunk, indexes, summary, footer. Idempotent. After a full
        disk the file keeps its provisional end (readable, no summary)."""
        if self._closed:
            return
        self._closed = True
        try:
            if self.failed is None:
                self._finish()
        finally:
            self._file.close()
        log.info("recording finished: %s (%d messages on %d channels)", self.path,
                 sum(self.counts.values()), len(self.counts))

    def _finish(self) -> None:
        try:
            self.flush()  # the last chunk first, so a summary that does not fit loses only itself
        except DiskFull as e:
            log.error("recorder: %s", e.strerror)
            return
        self._w.finish()
        try:
            self._file.finish()
        except DiskFull:
            log.warning("recording %s: no room left for its summary; the file is complete "
                        "without one (stock readers read it front to back; `vgai record "
                        "--recover %s` adds it where there is room)", self.path, self.path)

    def __enter__(self) -> RunWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


__all__ = ["COMPRESSIONS", "CONFIG_SCHEMA", "DiskFull", "LOG_TIMES", "PROFILE", "RunWriter",
           "sim_time_ns"]
