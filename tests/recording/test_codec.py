"""The recording contract without a network: wire <-> JSON documents are exact and match their
JSON Schemas; the writer keeps malformed payloads; a file cut at any byte reads back as the
messages of its complete chunks, with a warning, never an exception."""

from __future__ import annotations

import logging

import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader

from vgai_world.core.controller import AgentObs, Message
from vgai_world.recording import codec
from vgai_world.recording.reader import Recording, iter_messages, read_recording
from vgai_world.recording.writer import RunWriter
from vgai_world.runtime import protocol as P


def _payloads(n: int = 3, t: int = 2, image: bool = True) -> dict[str, bytes]:
    rng = np.random.default_rng(0)
    pos, vel = rng.normal(size=(n, 2)), rng.normal(size=(n, 2))
    img = rng.integers(0, 255, size=(6, 40, 3), dtype=np.uint8) if image else None
    inbox = [Message(1, t - 1, rng.normal(size=6).astype(np.float32)),
             Message(2, t - 1, rng.normal(size=6))]
    status = rng.integers(0, 5, size=(n, n)).astype(np.uint8)
    return {
        "obs": P.encode_obs(AgentObs(t, 0, pos[0], vel[0], img)),
        "obs_noimg": P.encode_obs(AgentObs(t, 1, pos[1], vel[1], None)),
        "inbox": P.encode_inbox(t, 0, inbox),
        "inbox_empty": P.encode_inbox(0, 0, []),
        "inbox_registers": P.encode_inbox(t, 0, [
            Message(j, t - 1, rng.normal(size=64).astype(np.float32)) for j in (1, 2, 4)]),
        "outbox_registers": P.encode_outbox(t, 0, rng.normal(size=64).astype(np.float32)),
        "action": P.encode_action(t, 0, rng.normal(size=2) * 1e-17),
        "outbox": P.encode_outbox(t, 0, rng.normal(size=6).astype(np.float32)),
        "state": P.encode_state(t, pos, vel, rng.normal(size=(n, 2)), np.array([0, 1, 0])),
        "links": P.encode_links(t, status),
        "link_edges": P.encode_link_edges(t, n, *np.nonzero(status), status[status != 0]),
        "link_edges_large": P.encode_link_edges(t, 5000, np.arange(4999), np.arange(1, 5000),
                                                np.ones(4999, np.uint8)),
        "end": P.encode_end(15, pos, vel, {"steps": 15, "sent": 60}),
    }


def test_link_documents_of_both_types_give_the_same_links():
    pay = _payloads()
    old, _ = codec.to_doc(P.decode(pay["links"]))
    new, _ = codec.to_doc(P.decode(pay["link_edges"]))
    a, b = codec.link_edges(old), codec.link_edges(new)
    assert a[0] == b[0] == 3 and all((x == y).all() for x, y in zip(a[1:], b[1:], strict=True))
    big, _ = codec.to_doc(P.decode(pay["link_edges_large"]))
    assert isinstance(big["receivers"], dict)  # > 4096 ids: base64, not a JSON list


@pytest.mark.parametrize("name", list(_payloads()))
def test_documents_rebuild_the_exact_wire_bytes_and_match_their_schema(name):
    wire = _payloads()[name]
    env = P.decode(wire)
    doc, img = codec.to_doc(env)
    jsonschema.validate(doc, codec.json_schema(env.type))
    if img is not None:
        idoc = codec.image_doc(img, 20_000_000, "agent_0")
        jsonschema.validate(idoc, codec.RAW_IMAGE_SCHEMA)
        assert idoc["encoding"] == "rgb8" and idoc["step"] == img.shape[1] * 3
        img = codec.image_from_doc(idoc)
    assert codec.to_wire(doc, img) == wire


def test_obs_without_its_image_is_an_error_not_a_silent_loss():
    doc, img = codec.to_doc(P.decode(_payloads()["obs"]))
    assert img is not None
    with pytest.raises(ValueError, match="image is missing"):
        codec.to_wire(doc)


def _write(path, steps: int = 40, chunk_size: int = 2048, malformed: bool = False, **kw):
    written = []
    with RunWriter(path, "unit", 0.01, chunk_size=chunk_size, **kw) as w:
        w.add_metadata("vgai.run", {"run": "unit", "config": '{"n": 3, "ts": 0.01}'})
        for t in range(steps):
            for name, wire in _payloads(t=t).items():
                key = f"vgai/@v1/unit/{name}"
                w.write(key, wire, publish_ns=1_000 + t)
                written.append((key, wire))
            if malformed and t == 3:
                assert w.write("vgai/@v1/unit/agent/0/action", b"garbage", 5) == "malformed"
    return written


def test_file_is_standard_mcap_with_sim_time_and_sequences(tmp_path):
    path = tmp_path / "r.mcap"
    _write(path, steps=5, malformed=True, log_time="sim")
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.chunk_count > 1
        seqs: dict[str, list[int]] = {}
        for schema, channel, msg in reader.iter_messages():
            assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
            seqs.setdefault(channel.topic, []).append(msg.sequence)
            if channel.topic.endswith("/state"):
                t = P.decode_state(codec.to_wire(__import__("json").loads(msg.data)))[0]
                assert msg.log_time == t * 10_000_000
    assert seqs["vgai/@v1/unit/state"] == list(range(5))
    rec, msgs = read_recording(path)
    bad = [m for m in msgs if m.topic.endswith("/recorder/malformed")]
    assert len(bad) == 1 and bad[0].doc["reason"] and bad[0].doc["key"].endswith("/action")
    assert not rec.truncated and rec.config == {"n": 3, "ts": 0.01}


def test_cut_at_any_byte_yields_the_complete_chunks_and_warns(tmp_path, caplog):
    path = tmp_path / "full.mcap"
    _write(path)
    full = [(m.topic, m.data) for m in iter_messages(path)]
    data = path.read_bytes()
    rng = np.random.default_rng(7)
    cuts = sorted({int(x) for x in rng.integers(1, len(data) - 1, size=12)} | {9, len(data) - 1})
    prev, counts = -1, []
    for cut in cuts:
        part = tmp_path / f"cut{cut}.mcap"
        part.write_bytes(data[:cut])
        rec = Recording(part)
        with caplog.at_level(logging.WARNING):
            caplog.clear()
            got = [(m.topic, m.data) for m in iter_messages(part, rec)]
        assert rec.truncated, f"cut at {cut} not noticed"
        assert any("truncated" in r.message for r in caplog.records)
        assert got == full[:len(got)], f"cut at {cut}: not a prefix of the full file"
        assert len(got) >= prev
        prev = len(got)
        counts.append(len(got))
    assert any(0 < c < len(full) for c in counts), counts  # cuts inside the data section
    assert counts[-1] == len(full)  # a cut in the summary section loses no message


def test_an_existing_recording_is_kept_not_overwritten(tmp_path):
    path = tmp_path / "run.mcap"
    _write(path, steps=1)
    first = path.read_bytes()
    _write(path, steps=2)
    _write(path, steps=3)
    kept = sorted(p for p in tmp_path.glob("run.*.mcap"))
    assert len(kept) == 2 and first in (kept[0].read_bytes(), kept[1].read_bytes())
    vgai = [m for m in read_recording(path)[1] if not m.topic.startswith("/")]  # not Foxglove's
    assert len(vgai) == 3 * (len(_payloads()) + 1)  # + the obs image


@pytest.mark.parametrize("cmd", [["viz"], ["replay", "--replace", "world", "--check"],
                                 ["replay", "--speed", "0"]])
def test_commands_reject_a_file_that_is_not_a_recording(tmp_path, capsys, cmd):
    from vgai.cli import main

    bad = tmp_path / "notes.mcap"
    bad.write_bytes(b"this is not an MCAP file at all\n" * 10)
    assert main([cmd[0], str(bad), *cmd[1:]]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "Traceback" not in err


def test_large_integer_arrays_are_base64_and_still_match_their_schema():
    n = 5000
    fallback, lateness = np.zeros(n, np.uint8), np.arange(n, dtype="<u4")
    wire = P.encode_state(3, np.zeros((n, 2)), np.zeros((n, 2)), np.zeros((n, 2)), fallback,
                          lateness=lateness)
    doc, _ = codec.to_doc(P.decode(wire))
    assert isinstance(doc["lateness"], dict) and isinstance(doc["fallback"], dict)
    jsonschema.validate(doc, codec.json_schema("state"))
    assert codec.to_wire(doc) == wire


def test_message_payloads_of_more_than_a_few_values_are_packed_exactly():
    """GNN registers (64 float32) go as base64, a 6-value payload as numbers; both rebuild
    the wire bytes and match the schema."""
    pay = _payloads()
    big, _ = codec.to_doc(P.decode(pay["inbox_registers"]))
    assert all(isinstance(p, dict) for p in big["payloads"])
    small, _ = codec.to_doc(P.decode(pay["inbox"]))
    assert all(isinstance(p, list) for p in small["payloads"])
    out, _ = codec.to_doc(P.decode(pay["outbox_registers"]))
    assert isinstance(out["payload"], dict)
    assert isinstance(codec.to_doc(P.decode(pay["outbox"]))[0]["payload"], list)
    for name in ("inbox_registers", "outbox_registers"):
        doc, _ = codec.to_doc(P.decode(pay[name]))
        assert codec.to_wire(doc) == pay[name]


def test_a_huge_malformed_payload_is_kept_as_prefix_length_and_hash(tmp_path):
    """50 MB of garbage on a key costs the recording ~4 KiB, and what is kept identifies it."""
    import base64
    import hashlib

    from vgai_world.recording.writer import MALFORMED_KEEP

    garbage = np.random.default_rng(3).bytes(50 << 20)
    path = tmp_path / "big.mcap"
    with RunWriter(path, "unit", 0.01) as w:
        assert w.write("vgai/@v1/unit/agent/0/action", garbage, 5) == "malformed"
        assert w.write("vgai/@v1/unit/agent/1/action", b"short", 6) == "malformed"
    assert path.stat().st_size < 64 << 10
    _, msgs = read_recording(path)
    big, small = [m.doc for m in msgs if m.topic.endswith("/recorder/malformed")]
    assert base64.b64decode(big["payload"]) == garbage[:MALFORMED_KEEP] and big["truncated"]
    assert big["length"] == len(garbage)
    assert big["sha256"] == hashlib.sha256(garbage).hexdigest()
    assert base64.b64decode(small["payload"]) == b"short" and not small["truncated"]
