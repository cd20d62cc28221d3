"""Read a vgai MCAP recording, tolerating a file cut short (crash, kill -9, full disk).

The file is read front to back with the mcap stream reader, each chunk's CRC checked on its
own, so the summary section is never needed: every chunk that decodes yields its messages; a
chunk that does not (a flipped byte) is skipped and its log-time range is reported in
``Recording.lost``. If the record framing itself breaks (a cut file, a damaged length), reading
resumes from the summary's chunk index when the file has one, else stops with one warning
(``Recording.truncated`` says so) instead of failing. ``load_run`` turns the messages into
per-step arrays for viz and tests.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from vgai_world.core.edge_series import EdgeSeries
from vgai_world.core.edges import EdgeList
from vgai_world.recording import codec

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Recorded:
    """One recorded message."""

    topic: str
    schema: str
    log_time: int
    """The run's start + t x T_s in UNIX ns (``sim`` recordings and older files: t x T_s)."""
    publish_time: int
    """Sender's time in ns (Zenoh timestamp, else the recorder's receive time)."""
    sequence: int
    data: bytes = field(repr=False)

    @property
    def doc(self) -> dict[str, Any]:
        return json.loads(self.data)


@dataclass
class Recording:
    """What a pass over the file found: metadata, channels and whether the end was missing."""

    path: Path
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    channels: dict[str, str] = field(default_factory=dict)
    """topic -> schema name."""
    schemas: dict[str, dict[str, Any]] = field(default_factory=dict)
    """schema name -> JSON Schema."""
    truncated: bool = False
    problem: str = ""
    """Why reading stopped early or what was damaged ('' if the file is complete)."""
    lost: list[tuple[int, int]] = field(default_factory=list)
    """(first, last) log time in ns of every chunk that could not be decoded."""
    schema_records: dict[int, Schema] = field(default_factory=dict, repr=False)
    """The file's Schema records by id (what ``recover`` writes back)."""
    channel_records: dict[int, Channel] = field(default_factory=dict, repr=False)
    """The file's Channel records by id."""

    @property
    def config(self) -> dict[str, Any]:
        """The resolved run config stored in the ``vgai.run`` metadata ({} if none)."""
        run = self.metadata.get("vgai.run", {})
        return json.loads(run["config"]) if "config" in run else {}


def iter_messages(path: Path | str, rec: Recording | None = None) -> Iterator[Recorded]:
    """Messages in file order; fills ``rec`` (metadata, channels, truncation, lost ranges)."""
    rec = rec if rec is not None else Recording(Path(path))
    schemas, channels = rec.schema_records, rec.channel_records
    seen: set[tuple[int, int, int]] = set()  # chunks already read or given up (time, CRC)
    count, complete = 0, False
    from_summary: list[bool] = []

    def records(r: object) -> Iterator[Recorded]:
        nonlocal count
        if isinstance(r, Schema):
            schemas[r.id] = r
            if r.encoding == "jsonschema":
                rec.schemas[r.name] = json.loads(r.data)
        elif isinstance(r, Channel):
            channels[r.id] = r
            rec.channels[r.topic] = schemas[r.schema_id].name if r.schema_id in schemas else ""
        elif isinstance(r, Metadata):
            rec.metadata[r.name] = dict(r.metadata)
        elif isinstance(r, Message):
            ch = channels.get(r.channel_id)
            if ch is None and not from_summary:  # its Channel record was in a lost chunk
                from_summary.append(True)
                _summary_records(path, schemas, channels, rec)
                ch = channels.get(r.channel_id)
            if ch is None:
                raise ValueError(f"message on unknown channel {r.channel_id}")
            count += 1
            yield Recorded(ch.topic, rec.channels[ch.topic], r.log_time, r.publish_time,
                           r.sequence, r.data)

    def chunk(c: Chunk, offset: int) -> Iterator[Recorded]:
        key = (c.message_start_time, c.message_end_time, c.uncompressed_crc)
        if key in seen:
            return
        seen.add(key)
        try:
            inner = breakup_chunk(c, validate_crc=True)
        except Exception as e:  # noqa: BLE001 - a damaged chunk: skip it, keep the rest
            rec.lost.append((c.message_start_time, c.message_end_time))
            rec.problem = rec.problem or f"chunk at byte {offset}: {type(e).__name__}: {e}"
            log.warning("recording %s: chunk at byte %d does not decode (%s); its messages "
                        "(log time %d..%d ns) are lost, reading on", path, offset, e,
                        c.message_start_time, c.message_end_time)
            return
        for r in inner:
            yield from records(r)

    with open(path, "rb") as f:
        reader = StreamReader(f, validate_crcs=True, emit_chunks=True, record_size_limit=1 << 31)
        offset = 0
        try:
            for r in reader.records:
                if isinstance(r, Chunk):
                    yield from chunk(r, offset)
                else:
                    yield from records(r)
                offset = f.tell()  # approximate (buffered): only used to name chunks
            complete = True
        except Exception as e:  # noqa: BLE001 - any decode failure means the rest is unreadable
            rec.truncated = True
            rec.problem = f"{type(e).__name__}: {e}" if str(e) else type(e).__name__
            yield from _resume_from_index(f, rec, chunk, records, schemas, channels)
            log.warning("recording %s is truncated or damaged (%s): kept the %d messages of its "
                        "readable chunks, the rest is lost; `vgai recover %s` rewrites it into "
                        "a complete file", path, rec.problem, count, path)
    if complete:
        rec.truncated = False


def _summary_records(path: Path | str, schemas: dict, channels: dict, rec: Recording) -> None:
    """Schemas and channels from the file's summary section (when it has a readable one)."""
    try:
        with open(path, "rb") as f:
            summary = SeekingReader(f, validate_crcs=False).get_summary()
    except Exception as e:  # noqa: BLE001 - no usable summary
        log.debug("no summary: %s", e)
        return
    if summary is None:
        return
    for sid, sc in summary.schemas.items():
        schemas.setdefault(sid, sc)
        if sc.encoding == "jsonschema":
            rec.schemas.setdefault(sc.name, json.loads(sc.data))
    for cid, ch in summary.channels.items():
        if cid not in channels:
            channels[cid] = ch
            rec.channels[ch.topic] = schemas[ch.schema_id].name if ch.schema_id in schemas \
                else ""


def _resume_from_index(f, rec: Recording, chunk, records, schemas: dict, channels: dict
                       ) -> Iterator[Recorded]:
    """After the stream broke: read the chunks the summary's index lists beyond the last one
    the stream delivered (nothing if the file has no readable summary)."""
    try:
        summary = SeekingReader(f, validate_crcs=False).get_summary()
    except Exception as e:  # noqa: BLE001 - no usable summary: the stream's chunks are all
        log.debug("no summary to resume from: %s", e)
        return
    if summary is None:
        return
    for sid, sc in summary.schemas.items():  # channels defined in a lost chunk
        schemas.setdefault(sid, sc)
        if sc.encoding == "jsonschema":
            rec.schemas.setdefault(sc.name, json.loads(sc.data))
    for cid, ch in summary.channels.items():
        if cid not in channels:
            yield from records(ch)
    for ix in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
        f.seek(ix.chunk_start_offset)
        try:
            r = next(iter(StreamReader(f, skip_magic=True, emit_chunks=True).records))
        except Exception as e:  # noqa: BLE001
            rec.lost.append((ix.message_start_time, ix.message_end_time))
            log.warning("chunk at byte %d unreadable (%s)", ix.chunk_start_offset, e)
            continue
        if isinstance(r, Chunk):
            yield from chunk(r, ix.chunk_start_offset)


def read_recording(path: Path | str) -> tuple[Recording, list[Recorded]]:
    """All messages of a recording (in file order) and what was learnt about the file."""
    rec = Recording(Path(path))
    msgs = list(iter_messages(path, rec))
    return rec, msgs


@dataclass
class RunData:
    """A recorded run as arrays, steps 0..T-1 (T = number of recorded state messages)."""

    run: str
    n: int
    ts: float
    steps: np.ndarray
    """(T,) step index of each row."""
    positions: np.ndarray
    """(T, N, 2) world ground truth at each step."""
    velocities: np.ndarray
    applied: np.ndarray
    """(T, N, 2) accelerations the world applied at each step (after saturation/fallback)."""
    links: EdgeSeries | None
    """Per row: the links whose status is not NO_LINK, with their uint8 ``protocol.LinkStatus``
    codes as values (``core.edge_series``; ``links.dense()`` is the (T, N, N) status for small
    N), from ``link_edges`` or older dense ``links`` messages; None if there were none."""
    actions: dict[int, dict[int, np.ndarray]]
    """step -> agent -> action as the agent published it."""
    images: dict[int, dict[int, np.ndarray]]
    """step -> agent -> camera strip (only if recorded)."""
    end: dict[str, Any] | None
    """The world's ``end`` document (final state, counters), None if the run did not end."""
    link_detail: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]]
    """step -> (rx_dbm, snr_db, reason) per link of that step's ``links`` row (in its order),
    where the ns-3 link backend recorded them (``codec.link_detail``); else empty."""
    counts: dict[str, int]
    """Messages per topic in the file."""
    per_step: dict[str, np.ndarray]
    """message type -> (T,) number of messages of that type recorded at each step."""
    recording: Recording


def load_run(path: Path | str) -> RunData:
    """Read a recording into per-step arrays (tolerates truncation, see ``iter_messages``)."""
    rec = Recording(Path(path))
    states: dict[int, dict[str, Any]] = {}
    links: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    detail: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    actions: dict[int, dict[int, np.ndarray]] = {}
    images: dict[int, dict[int, np.ndarray]] = {}
    counts: dict[str, int] = {}
    by_type: dict[str, dict[int, int]] = {}
    end = None
    run = ""
    pending: dict[str, Recorded] = {}
    for m in iter_messages(path, rec):
        counts[m.topic] = counts.get(m.topic, 0) + 1
        if m.schema == codec.RAW_IMAGE and not m.topic.startswith("/"):  # not a derived view
            pending[m.topic.removesuffix("/image")] = m
            continue
        if not m.schema.startswith("vgai.") or "/recorder/" in m.topic:
            continue
        try:
            d = m.doc
        except ValueError as e:
            log.warning("skipping an undecodable message on %s: %s", m.topic, e)
            continue
        typ = d.get("type")
        if typ == "config" or "t" not in d:
            continue
        by_type.setdefault(typ, {})
        by_type[typ][d["t"]] = by_type[typ].get(d["t"], 0) + 1
        run = run or m.topic.split("/")[2]
        if typ == "state":
            states[d["t"]] = d
        elif typ in ("link_edges", "links"):
            links[d["t"]] = codec.link_edges(d)[1:]
            if (extra := codec.link_detail(d)) is not None:
                detail[d["t"]] = extra
        elif typ == "action":
            actions.setdefault(d["t"], {})[d["agent"]] = codec.array(d, "action")
        elif typ == "end":
            end = d
        elif typ == "obs" and "image_shape" in d and m.topic in pending:
            images.setdefault(d["t"], {})[d["agent"]] = codec.image_from_doc(
                pending.pop(m.topic).doc)
    cfg = rec.config
    ts = float(cfg.get("ts", 0.01))
    steps = np.array(sorted(states), dtype=int)
    if not len(steps):
        raise ValueError(f"{path}: no world state messages in the recording"
                         + (f" (it is truncated: {rec.problem})" if rec.truncated else ""))
    n = len(states[steps[0]]["positions"])
    pos = np.stack([codec.array(states[t], "positions") for t in steps])
    vel = np.stack([codec.array(states[t], "velocities") for t in steps])
    app = np.stack([codec.array(states[t], "applied") for t in steps])
    lk = None
    if links:
        lk = EdgeSeries(n, np.uint8)
        none = (np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.uint8))
        for t in steps:
            recv, send, codes = links.get(int(t), none)
            lk.append(EdgeList(n, recv, send), codes)
    per_step = {typ: np.array([c.get(int(t), 0) for t in steps]) for typ, c in by_type.items()}
    return RunData(run, n, ts, steps, pos, vel, app, lk, actions, images, end, detail, counts,
                   per_step, rec)


__all__ = ["Recorded", "Recording", "RunData", "iter_messages", "load_run", "read_recording"]
