"""The shared medium's carrier-sense mode (``medium.mac = "csma"``, links/csma.py): senders that
hear each other take turns, hidden ones collide, frames longer than the channel's room wait in
their queues and arrive steps late through the Radio."""

from __future__ import annotations

import numpy as np

from vgai_agent.local import LocalController
from vgai_world.core.bus import run_agents
from vgai_world.core.config import FlockConfig
from vgai_world.core.edges import EdgeList
from vgai_world.core.links.codes import LinkCode
from vgai_world.core.links.csma import Csma

TS = 0.01


def csma(n: int, **kw) -> Csma:
    args = dict(slot_s=9e-6, difs_s=34e-6, cw=16, preamble_s=20e-6, send_window_s=0.005,
                bitrate_bps=12e6, overhead_bytes=58)
    args.update(kw)
    return Csma(n, TS, **args)


def every(n: int) -> EdgeList:
    return EdgeList.from_dense(~np.eye(n, dtype=bool))


def test_senders_that_hear_each_other_take_turns():
    m = csma(2, send_window_s=0.0)  # both ready at once: only the backoff tells them apart
    links = every(2)
    hits = []
    for t in range(1, 200):
        hit, delay, expired = m.step(t, 7, np.ones(2, bool), np.full(2, 48), links, links, 10)
        hits.append(hit)
        assert (delay == 1).all() and not expired.any()
    # they collide only when both draw the same backoff slot (each is deaf, sending): about
    # 1 / cw of the steps, and then both frames are lost
    per_step = np.array(hits).sum(axis=1)
    assert 0.02 < (per_step == 2).mean() < 0.15
    assert (per_step == 1).mean() < 0.02


def test_hidden_terminals_collide_where_carrier_sense_does_not_save_them():
    # 0 and 2 cannot hear each other, 1 hears both: the frames 1 receives overlap often
    hear = EdgeList.from_dense(np.array([[0, 1, 0], [1, 0, 1], [0, 1, 0]], bool))
    links = EdgeList.from_dense(np.array([[0, 0, 0], [1, 0, 1], [0, 0, 0]], bool))
    m = csma(3, send_window_s=0.0, bitrate_bps=250e3)  # 3.4 ms frames: overlap is likely
    on = np.array([True, False, True])
    hit = np.array([m.step(t, 1, on, np.full(3, 48), hear, links, 10)[0]
                    for t in range(1, 100)])
    # 1 locks on the first frame to begin and loses the other: one loss nearly every step
    assert hit.any(axis=1).mean() > 0.9
    m2 = csma(3, send_window_s=0.0, bitrate_bps=250e3)
    heard = np.array([m2.step(t, 1, on, np.full(3, 48), every(3), links, 10)[0]
                      for t in range(1, 100)])
    assert heard.any(axis=1).mean() < 0.2  # hearing each other, they mostly take turns


def test_a_saturated_channel_queues_frames_which_arrive_late_through_the_radio():
    n = 6
    # 250 kbit/s: six 2.8 ms frames need 17 ms of air per 10 ms step
    cfg = FlockConfig(n=n, steps=40, link_model={
        "bitrate_bps": 250e3, "overhead_bytes": 39,
        "medium": {"enabled": True, "mac": "csma", "slot_s": 320e-6, "difs_s": 320e-6,
                   "cw": 8, "preamble_s": 0.0}})
    ctrl = LocalController(cfg.rho, cfg.potential, cfg.ts)
    bus = run_agents(cfg, [ctrl.agent_policy(i) for i in range(n)], seed=2, fallback="hold")
    c = bus.counters
    assert c["in_flight"] > 0 and c["delivered_late"] > 0
    assert (bus.status == LinkCode.IN_FLIGHT).sum() == c["in_flight"]
    again = run_agents(cfg, [ctrl.agent_policy(i) for i in range(n)], seed=2, fallback="hold")
    assert (again.status == bus.status).all() and again.counters == c
