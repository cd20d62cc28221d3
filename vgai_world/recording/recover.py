"""Rewrite a cut, damaged or summary-less recording into a complete MCAP file.

A recorder killed inside a commit, a file copied while it was written, a flipped byte, or a
recording finished on a full disk without room for its summary: ``recover`` reads what is
readable (``reader.iter_messages``: every chunk that decodes, CRCs checked) and writes it again
with mcap's own writer, so the result has every index, the statistics and the summary, and any
MCAP tool opens it. Schemas, channels (with their metadata), messages (log and publish times,
sequence numbers, bytes) and metadata records are copied as they were.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path

from mcap.writer import CompressionType, Writer

from vgai_world.recording.reader import Recording, iter_messages
from vgai_world.recording.writer import PROFILE

log = logging.getLogger(__name__)


@dataclass
class Recovered:
    """What ``recover`` wrote."""

    out: Path
    messages: int
    channels: int
    truncated: bool
    """True when the input was cut or damaged (not only missing its summary)."""
    problem: str
    lost_chunks: int
    had_summary: bool
    """Whether the input already had a readable summary section."""


def recover(path: Path | str, out: Path | str) -> Recovered:
    """Write the readable content of ``path`` to ``out`` (a new file; ``path`` untouched)."""
    path, out = Path(path), Path(out)
    rec = Recording(path)
    tmp = out.with_name(f".{out.name}.recovering")
    channel_ids: dict[str, int] = {}
    schema_ids: dict[int, int] = {}
    count = 0
    try:
        with open(tmp, "wb") as f:
            w = Writer(f, compression=CompressionType.ZSTD)
            w.start(profile=PROFILE, library="vgai recover")
            for m in iter_messages(path, rec):
                cid = channel_ids.get(m.topic)
                if cid is None:
                    cid = channel_ids[m.topic] = _register(w, rec, m.topic, schema_ids)
                w.add_message(channel_id=cid, log_time=m.log_time, data=m.data,
                              publish_time=m.publish_time, sequence=m.sequence)
                count += 1
            for name, data in rec.metadata.items():
                w.add_metadata(name, data)
            w.finish()
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)
    return Recovered(out, count, len(channel_ids), rec.truncated, rec.problem, len(rec.lost),
                     _has_summary(path))


def _has_summary(path: Path) -> bool:
    from mcap.reader import SeekingReader

    try:
        with open(path, "rb") as f:
            return SeekingReader(f).get_summary() is not None
    except Exception:  # noqa: BLE001 - no readable footer: no summary
        return False


def _register(w: Writer, rec: Recording, topic: str, schema_ids: dict[int, int]) -> int:
    """The channel of ``topic`` (and its schema) registered in ``w`` as in the input file."""
    ch = next(c for c in rec.channel_records.values() if c.topic == topic)
    sid = 0
    if ch.schema_id in rec.schema_records:
        if ch.schema_id not in schema_ids:
            sc = rec.schema_records[ch.schema_id]
            schema_ids[ch.schema_id] = w.register_schema(sc.name, sc.encoding, sc.data)
        sid = schema_ids[ch.schema_id]
    return w.register_channel(topic, ch.message_encoding, sid, dict(ch.metadata))


__all__ = ["Recovered", "recover"]
