"""The radio's relay logic without any transport: timing, graph, loss and byte budget."""

from __future__ import annotations

import numpy as np

from vgai_world.core.config import FlockConfig
from vgai_world.core.graph import delivered, reachable
from vgai_world.core.radio import LinkStatus, Radio

POS = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [10.0, 0.0]])  # chain 0-1-2, 3 alone


def _cfg(**kw):
    return FlockConfig(n=4, min_degree=0, **kw)


def _send_all(radio, t, size=6):
    for j in range(radio.n):
        radio.submit(j, t, np.full(size, float(j)))


def test_nothing_at_t0_then_neighbours_of_t_minus_1():
    radio = Radio(_cfg(), seed=0)
    r0 = radio.relay(0, POS)
    assert all(not box for box in r0.inboxes)
    assert (r0.status[reachable(POS, _cfg())] == LinkStatus.SILENT).all()
    _send_all(radio, 0)
    r1 = radio.relay(1, POS)
    assert [[m.sender for m in box] for box in r1.inboxes] == [[1], [0, 2], [1], []]
    assert all(m.t == 0 for box in r1.inboxes for m in box)
    assert radio.counters.sent == 4 and radio.counters.delivered == 4
    # nothing was submitted at t = 1: every link at t = 2 is silent
    r2 = radio.relay(2, POS)
    assert all(not box for box in r2.inboxes)


def test_graph_of_positions_at_delivery_time():
    radio = Radio(_cfg(), seed=0)
    _send_all(radio, 4)
    moved = POS.copy()
    moved[3] = [3.0, 0.0]  # 3 comes into range of 2 at t = 5
    r = radio.relay(5, moved)
    assert [m.sender for m in r.inboxes[3]] == [2]
    assert [m.sender for m in r.inboxes[2]] == [1, 3]


def test_stale_messages_are_not_delivered():
    radio = Radio(_cfg(), seed=0)
    _send_all(radio, 2)  # sent at 2, but the next relay is for t = 5
    assert all(not box for box in radio.relay(5, POS).inboxes)


def test_loss_is_seeded_and_matches_core_model():
    cfg = _cfg(loss=0.5)
    dense = np.random.default_rng(0).uniform(0, 1.2, size=(4, 2))
    radio, again = Radio(cfg, seed=3), Radio(cfg, seed=3)
    lost = 0
    for t in range(1, 30):
        for r in (radio, again):
            _send_all(r, t - 1)
        a, b = radio.relay(t, dense), again.relay(t, dense)
        assert (a.status == b.status).all()
        expect = delivered(reachable(dense, cfg), 3, t, 0.5)
        assert (a.delivered == expect).all()
        for i, box in enumerate(a.inboxes):
            got = {m.sender for m in box}
            assert not got & set(np.flatnonzero(a.status[i] == LinkStatus.LOST))
        lost += int((a.status == LinkStatus.LOST).sum())
    assert lost > 0 and radio.counters.dropped_loss == lost


def test_budget_caps_bytes_per_receiver_deterministically():
    dense = np.array([[0.0, 0.0], [0.5, 0.0], [0.0, 0.5], [0.5, 0.5]])  # all linked
    radio = Radio(_cfg(), seed=1, budget_bytes=2 * 48)  # room for two 6-float64 messages
    _send_all(radio, 0)
    r = radio.relay(1, dense)
    assert all(len(box) == 2 for box in r.inboxes)
    assert radio.counters.dropped_budget == 4 and radio.counters.delivered == 8
    assert ((r.status == LinkStatus.OVER_BUDGET).sum(axis=1) == 1).all()
    other = Radio(_cfg(), seed=1, budget_bytes=96)
    _send_all(other, 0)
    assert (other.relay(1, dense).status == r.status).all()


def test_first_outbox_of_a_step_stands():
    radio = Radio(_cfg(), seed=0)
    assert radio.submit(1, 0, np.ones(6))
    assert not radio.submit(1, 0, np.zeros(6))
    r = radio.relay(1, POS)
    assert r.inboxes[0][0].payload[0] == 1.0
