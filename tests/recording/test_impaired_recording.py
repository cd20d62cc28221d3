"""A recording of an impaired run (loss + delay + shared medium, real processes over Zenoh)
shows every link's fate, lost, delayed (in flight) and collided, per link and per step, in the
Foxglove channels and in the Rerun recording, equal to the world's own link codes."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from recording_harness import record_run, vgai

from vgai_world.core.config import FlockConfig
from vgai_world.recording import codec, foxglove
from vgai_world.runtime import protocol as P

IMPAIRED = FlockConfig(n=6, steps=20, seed=1, radius=3.0, loss=0.2, link_model={
    "delay": {"enabled": True, "base_steps": 1, "jitter": "uniform", "jitter_steps": 2},
    "medium": {"enabled": True, "slots": 4}})
SHOWN = ("dropped", "in_flight", "collided")


@pytest.fixture(scope="module")
def impaired(tmp_path_factory):
    from recording_harness import Topology

    d = tmp_path_factory.mktemp("impaired")
    t = Topology(d)
    try:
        run = record_run(t, d, run="imp", cfg=IMPAIRED)
        assert run.recorder_rc == 0, run.recorder_log[-2000:]
        yield run
    finally:
        t.close()


def _messages(mcap: Path) -> dict[str, list[tuple[int, dict]]]:
    out: dict[str, list[tuple[int, dict]]] = {}
    with open(mcap, "rb") as f:
        for _, channel, msg in make_reader(f).iter_messages():
            out.setdefault(channel.topic, []).append((msg.log_time, json.loads(msg.data)))
    return out


def _world_codes(msgs: dict, run: str) -> dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """t -> (receivers, senders, codes) of the world's own ``world/links``."""
    return {d["t"]: codec.link_edges(d)[1:] for _, d in msgs[f"vgai/@v1/{run}/world/links"]}


def test_foxglove_links_show_each_fate_per_link(impaired):
    msgs = _messages(impaired.mcap)
    links = _world_codes(msgs, impaired.run)
    t_of = {lt: d["t"] for lt, d in msgs[f"vgai/@v1/{impaired.run}/world/state"]}
    pos_of = {d["t"]: codec.array(d, "positions")
              for _, d in msgs[f"vgai/@v1/{impaired.run}/world/state"]}
    totals: Counter[str] = Counter()
    seen: set[str] = set()
    for lt, doc in msgs[foxglove.LINKS_TOPIC]:
        t = t_of[lt]
        recv, send, codes = links[t]
        ents = {e["id"].removeprefix("links/"): e for e in doc["entities"]}
        seen |= set(ents)
        assert {"delivered", "dropped"} <= set(ents)
        for name, (klass, _, _) in foxglove.LINK_CLASSES.items():
            sel = np.isin(codes, klass)
            if name not in ents:
                assert not sel.any(), (t, name)  # a fate is never left out
                continue
            pts = ents[name]["lines"][0]["points"]
            assert len(pts) == 2 * int(sel.sum())
            pos = pos_of[t]
            for k, (i, j) in enumerate(zip(recv[sel], send[sel], strict=True)):  # sender -> rx
                assert (pts[2 * k]["x"], pts[2 * k]["y"]) == tuple(pos[j])
                assert (pts[2 * k + 1]["x"], pts[2 * k + 1]["y"]) == tuple(pos[i])
            totals[name] += int(sel.sum())
    assert all(totals[s] > 0 for s in SHOWN), totals  # the impairments really happened
    assert "down" not in seen
    met = [d for _, d in msgs[foxglove.METRICS_TOPIC]]
    for m in met:
        recv, send, codes = links[m["t"]]
        for code in (P.LinkStatus.LOST, P.LinkStatus.IN_FLIGHT, P.LinkStatus.COLLIDED):
            assert m[f"links_{code.name.lower()}"] == int((codes == code).sum())
    (_, counters), = msgs["/run/counters"]
    assert counters["dropped_collided"] == sum(int((c == P.LinkStatus.COLLIDED).sum())
                                               for _, _, c in links.values())
    assert counters["in_flight"] > 0 and counters["delivered_late"] > 0


def test_rerun_recording_shows_each_fate_per_link(impaired, tmp_path):
    from rerun.chunk import RrdReader

    out = tmp_path / "imp.rrd"
    r = vgai("viz", str(impaired.mcap), "--out", str(out))
    assert r.returncode == 0, r.stderr
    links = _world_codes(_messages(impaired.mcap), impaired.run)
    strips: dict[str, dict[int, int]] = {}
    for c in RrdReader(out).stream():
        name = c.entity_path.removeprefix("/swarm/links/")
        if not c.entity_path.startswith("/swarm/links/"):
            continue
        batch = c.to_record_batch()
        col = next(n for n in batch.schema.names if n.endswith(":strips"))
        for step, s in zip(batch.column("step").to_pylist(), batch.column(col).to_pylist(),
                           strict=True):
            strips.setdefault(name, {})[step] = len(s or [])
    for name in ("delivered", *SHOWN):
        klass = foxglove.LINK_CLASSES[name][0]
        want = {t: int(np.isin(c, klass).sum()) for t, (_, _, c) in links.items()}
        got = strips.get(name, {})
        assert sum(want.values()) > 0
        # every step with a link of that fate logged it, one strip per link
        assert {t: n for t, n in got.items() if n} == {t: n for t, n in want.items() if n}, name
