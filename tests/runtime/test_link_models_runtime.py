"""Each link model on, over real processes and real Zenoh: the distributed run, the in-process
message bus and the batched rollout deliver the same links and fly the same trajectory
(issue 15; harness in conftest.py)."""

from __future__ import annotations

import numpy as np
import pytest

from vgai_agent.local import LocalController
from vgai_world.core.bus import run_agents
from vgai_world.core.links.ns3.backend import available as ns3_available
from vgai_world.core.rollout import rollout
from vgai_world.runtime.protocol import LinkStatus

MODELS = {
    # tx power low enough that the ~1 m flock loses some frames; shadowing redrawn every step
    "pathloss": ({"pathloss": {"enabled": True, "tx_power_dbm": -45.0}}, "dropped_loss",
                 LinkStatus.LOST),
    # 3 slots per step for 6 talkers: collisions every step
    "medium": ({"medium": {"enabled": True, "slots": 3}}, "dropped_collided",
               LinkStatus.COLLIDED),
    # 1..3 steps of uniform jitter: frames arrive late and out of order
    "delay": ({"delay": {"enabled": True, "jitter": "uniform", "jitter_steps": 2}},
              "delivered_late", LinkStatus.IN_FLIGHT),
    # agent 1 drops out at t = 8 (no radio, no action); agent 4's radio is silent for 5 steps
    "failures": ({"failures": {"dropouts": [{"agents": [1], "start": 8}],
                               "silences": [{"start": 4, "stop": 9, "agents": [4]}]}},
                 "sender_down", LinkStatus.SENDER_DOWN),
    # ns-3 802.11a at -35 dBm: the ~1 m flock sits at the preamble-detection edge, so frames are
    # lost (and some collide); no frame waits past its step
    "ns3-wifi": ({"ns3": {"enabled": True, "wifi": {"tx_power_dbm": -35.0}}}, "dropped_loss",
                 LinkStatus.LOST),
    # ns-3 802.15.4: six 250 kbit/s frames and their CSMA/CA backoffs overflow a 10 ms step, so
    # frames wait in the MAC queue and arrive steps late (or never)
    "ns3-lrwpan": ({"ns3": {"enabled": True, "profile": "lrwpan"}}, "delivered_late",
                   LinkStatus.IN_FLIGHT),
}
NEEDS_NS3 = pytest.mark.skipif(not ns3_available(), reason="ns-3 not installed (vgai[ns3])")


@pytest.mark.parametrize("model", [pytest.param(m, marks=NEEDS_NS3) if m.startswith("ns3")
                                   else m for m in MODELS])
def test_link_model_same_links_and_trajectory_in_every_driver(swarm, model):
    links, counter, code = MODELS[model]
    seed, n, steps = 4, 6, 25
    h = swarm.start(run=f"lm_{model}", n=n, steps=steps, seed=seed, fallback="hold",
                    hosts=[[0, 1, 2], [3, 4, 5]], flock={"link_model": links})
    res = h.wait(timeout=120)
    c = res.counters
    assert c[counter] > 0 and (res.status == code).any(), (counter, c)
    assert c["late"] == c["absent"] == c["malformed"] == c["stale"] == 0
    ctrl = LocalController(h.cfg.rho, h.cfg.potential, h.cfg.ts)
    bus = run_agents(h.cfg, [ctrl.agent_policy(i) for i in range(n)], seed=seed,
                     fallback="hold")
    assert (bus.status == res.status).all()
    assert bus.counters == {k: c[k] for k in bus.counters}
    assert (bus.trajectory.adj == res.traj.adj).all()
    np.testing.assert_allclose(res.traj.positions, bus.trajectory.positions, rtol=0, atol=1e-9)
    ref = rollout(h.cfg, ctrl, seed=seed, fallback="hold")
    if model in ("delay", "ns3-lrwpan"):  # the batched form sees who it heard, not the old
        # contents
        assert (ref.adj[:1] == res.traj.adj[:1]).all()
    else:
        assert (ref.adj == res.traj.adj).all()
        np.testing.assert_allclose(res.traj.positions, ref.positions, rtol=0, atol=1e-9)
    if model == "failures":
        assert res.fallback[8:, 1].all() and not res.fallback[:8].any()
        np.testing.assert_array_equal(res.traj.actions[8:, 1], res.traj.actions[7:-1, 1])
        others = np.arange(n) != 1
        assert (res.status[9:, others, 1] != LinkStatus.DELIVERED).all()
