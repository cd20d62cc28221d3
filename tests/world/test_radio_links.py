"""The radio with the link models on (issue 15): delays through the DelayLine, failures in the
step loop, the config field and the wire codes."""

from __future__ import annotations

import json

import numpy as np
import pytest

from vgai_world.core.config import ConfigError, FlockConfig
from vgai_world.core.episode import Episode
from vgai_world.core.links import LinkModelConfig
from vgai_world.core.radio import LinkStatus, Radio
from vgai_world.runtime import protocol as P

POS = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [5.0, 5.0]])


def _cfg(link_model: str | dict, n: int = 4) -> FlockConfig:
    return FlockConfig(n=n, steps=30, loss=0.0, min_degree=0, link_model=link_model)


def _drive(radio: Radio, steps: int, n: int = 4):
    relays = []
    for t in range(steps):
        relays.append(radio.relay(t, POS[:n]))
        for j in range(n):
            radio.submit(j, t, np.array([float(t), float(j)], np.float32))
    return relays


def test_link_model_config_parses_json_file_and_dotted(tmp_path):
    doc = {"delay": {"enabled": True, "base_steps": 2}}
    f = tmp_path / "lm.json"
    f.write_text(json.dumps(doc))
    a, b = _cfg(json.dumps(doc)), _cfg(str(f))
    c = _cfg('delay.enabled=true,delay.base_steps=2')
    assert a == b == c and a.link_model.delay.base_steps == 2
    assert FlockConfig.from_dict(json.loads(json.dumps(a.to_dict()))) == a
    assert "link_model" not in FlockConfig().to_dict()  # off: configs stay as they were
    with pytest.raises(ConfigError, match="unknown"):
        _cfg("delay.enabld=true")
    with pytest.raises(ConfigError, match="below n=4"):
        _cfg({"failures": {"dropouts": [{"agents": [7], "start": 0}]}})


def test_fixed_delay_delivers_every_message_d_steps_later_with_its_age():
    radio = Radio(_cfg("delay.enabled=true,delay.base_steps=3"), seed=0)
    relays = _drive(radio, 10)
    for r in relays[:3]:  # nothing arrives before t = 3
        assert not any(r.inboxes) and not r.delivered.any()
    for r in relays[3:]:
        assert (r.status[:3, :3][~np.eye(3, dtype=bool)] == LinkStatus.IN_FLIGHT).all()
        for i in range(3):
            got = r.inboxes[i]
            assert [m.sender for m in got] == [j for j in range(3) if j != i]
            assert all(r.t - m.t == 3 and m.payload[0] == m.t for m in got)
        assert r.delivered[:3, :3].sum() == 6  # the heard graph counts late arrivals
    c = radio.counters
    assert c.delivered == c.delivered_late == 7 * 6 and c.in_flight == 9 * 6


@pytest.mark.parametrize("policy", ["newest", "all"])
def test_jittered_delays_newest_or_all(policy):
    radio = Radio(_cfg(f"delay.enabled=true,delay.jitter=uniform,delay.jitter_steps=3,"
                       f"delay.inbox={policy}"), seed=1)
    relays = _drive(radio, 30)
    last = np.full((4, 4), -1)
    total = 0
    for r in relays:
        senders = [[m.sender for m in box] for box in r.inboxes]
        total += sum(map(len, senders))
        if policy == "newest":
            assert all(len(s) == len(set(s)) for s in senders)
        for i, box in enumerate(r.inboxes):
            for m in box:
                assert 1 <= r.t - m.t <= 4
                if policy == "newest":
                    assert m.t > last[i, m.sender]  # never older than one already given
                    last[i, m.sender] = m.t
    c = radio.counters
    assert c.delivered == total and c.delivered_late > 0
    assert (c.dropped_stale > 0) == (policy == "newest")
    assert c.delivered + c.dropped_stale + len(radio.line) == 29 * 6


@pytest.mark.parametrize("mode", ["zero", "hold"])
def test_dropout_gets_the_fallback_action_in_the_step_loop(mode):
    cfg = FlockConfig(n=5, steps=12, link_model={"failures": {"dropouts": [
        {"agents": [2], "start": 5}]}})  # stops transmitting, receiving and acting
    ep = Episode(cfg, fallback=mode)
    while not ep.done:
        ep.deliver()
        for i in range(cfg.n):
            ep.submit(i, np.zeros(4, np.float32))
        ep.apply(np.full((cfg.n, 2), 0.1 * (ep.t + 1)))
    assert ep.fallback[5:, 2].all() and not ep.fallback[:5].any() and not ep.fallback[:, 3].any()
    held = ep.actions[4, 2] if mode == "hold" else np.zeros(2)
    np.testing.assert_array_equal(ep.actions[5:, 2], np.broadcast_to(held, (7, 2)))
    others = [0, 1, 3, 4]
    assert (ep.status[6:, others, 2] != LinkStatus.DELIVERED).all()  # its frames of t >= 5
    assert not ep.heard[6:, 2].any() and not ep.heard[6:, :, 2].any()


def test_models_off_radio_equals_the_plain_radio():
    on = _cfg(LinkModelConfig().to_dict())
    assert not on.link_model.enabled and on == _cfg({})


def test_link_edges_message_is_sparse_and_reads_like_the_dense_one():
    status = np.arange(16, dtype=np.uint8).reshape(4, 4) % len(LinkStatus)
    np.fill_diagonal(status, 0)
    recv, send = np.nonzero(np.ones((4, 4), bool) & ~np.eye(4, dtype=bool))
    buf = P.encode_link_edges(3, 4, recv, send, status[recv, send])
    t, n, r, s_, codes = P.decode_link_edges(buf)
    assert (t, n) == (3, 4) and (codes != 0).all()  # NO_LINK entries are left out
    assert (P.decode_links(buf)[1] == status).all()
    t, n, r2, s2, c2 = P.decode_link_edges(P.encode_links(3, status))  # the old dense form
    assert (r2 == r).all() and (s2 == s_).all() and (c2 == codes).all()
    unsorted = P.encode("link_edges", 1, P.WORLD,
                        [np.array([1, 0], "<u4"), np.array([0, 1], "<u4"),
                         np.array([1, 1], np.uint8), np.array([2], "<u4")])
    with pytest.raises(P.ProtocolError, match="sorted"):
        P.decode_link_edges(unsorted)
    big = P.encode_link_edges(0, 2, np.array([5]), np.array([0]), np.array([1]))
    with pytest.raises(P.ProtocolError, match="id >= n"):
        P.decode_link_edges(big)


def test_wire_carries_every_status_code_and_old_end_messages():
    status = np.arange(16, dtype=np.uint8).reshape(4, 4) % len(LinkStatus)
    assert (P.decode_links(P.encode_links(3, status))[1] == status).all()
    with pytest.raises(P.ProtocolError):
        P.decode_links(P.encode_links(3, np.full((2, 2), len(LinkStatus), np.uint8)))
    counters = {k: i for i, k in enumerate(P.COUNTERS)}
    old = P.encode("end", 5, P.WORLD, [np.zeros((2, 2)), np.zeros((2, 2)),
                                        np.arange(P.COUNTERS_V1, dtype="<u8")])
    got = P.decode_end(old)[3]
    assert got == {k: (v if v < P.COUNTERS_V1 else 0) for k, v in counters.items()}
    assert P.decode_end(P.encode_end(5, np.zeros((2, 2)), np.zeros((2, 2)), counters))[3] \
        == counters
