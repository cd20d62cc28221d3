"""A recorded run under the ns-3 link backend carries ns-3's per-link fates (rx power, SNR, why a
frame was lost) on the world's links channel; Foxglove's metrics and the Rerun recording show
them (issue 31, part 4). Real processes over Zenoh."""

from __future__ import annotations

import json

import numpy as np
import pytest
from mcap.reader import make_reader
from recording_harness import Topology, record_run, vgai

from vgai_world.core.config import FlockConfig
from vgai_world.core.links.ns3 import backend
from vgai_world.recording import codec, foxglove
from vgai_world.recording.reader import load_run
from vgai_world.runtime import protocol as P

pytestmark = pytest.mark.skipif(not backend.available(), reason="ns-3 not installed (vgai[ns3])")

# -33 dBm: the ~1 m flock at 802.11a's detection edge, so frames are delivered, lost and collide
NS3 = FlockConfig(n=5, steps=15, seed=1, radius=3.0,
                  link_model="ns3:wifi,ns3.wifi.tx_power_dbm=-33")


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    d = tmp_path_factory.mktemp("ns3rec")
    t = Topology(d)
    try:
        run = record_run(t, d, run="ns3", cfg=NS3)
        assert run.recorder_rc == 0, run.recorder_log[-2000:]
        yield run
    finally:
        t.close()


def test_the_links_channel_carries_ns3s_fates_per_link(recorded):
    docs = []
    with open(recorded.mcap, "rb") as f:
        for _, ch, msg in make_reader(f).iter_messages():
            if ch.topic == f"vgai/@v1/{recorded.run}/world/links":
                docs.append(json.loads(msg.data))
    assert len(docs) == NS3.steps
    got = np.concatenate([codec.link_edges(d)[3] for d in docs[1:]])
    rx = np.concatenate([codec.link_detail(d)[0] for d in docs[1:]])
    reason = np.concatenate([codec.link_detail(d)[2] for d in docs[1:]])
    ok = got == P.LinkStatus.DELIVERED
    assert ok.any() and (got == P.LinkStatus.LOST).any()
    assert np.isfinite(rx[ok]).all() and (rx[ok] > -95).all() and (rx[ok] < -60).all()
    assert (reason[ok] == 0).all() and (reason[~ok & (got != P.LinkStatus.SILENT)] > 0).all()
    names = {P.ns3_reason(int(r)) for r in np.unique(reason[reason > 0])}
    assert names and not any(n.startswith("reason ") for n in names), names
    run = load_run(recorded.mcap)
    assert set(run.link_detail) == {d["t"] for d in docs if "rx_dbm" in d}


def test_foxglove_metrics_and_rerun_show_them(recorded, tmp_path):
    from rerun.chunk import RrdReader

    met = []
    with open(recorded.mcap, "rb") as f:
        for _, ch, msg in make_reader(f).iter_messages():
            if ch.topic == foxglove.METRICS_TOPIC:
                met.append(json.loads(msg.data))
    assert any("radio_rx_dbm" in m for m in met)
    assert any(k.startswith("radio_drop_") for m in met for k in m)
    out = tmp_path / "ns3.rrd"
    r = vgai("viz", str(recorded.mcap), "--out", str(out))
    assert r.returncode == 0, r.stderr
    paths = {c.entity_path for c in RrdReader(out).stream()}
    assert "/radio/rx_dbm" in paths and any(p.startswith("/radio/drop_") for p in paths)
