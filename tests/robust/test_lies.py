"""A plausible lie on a real run (router = the world, access control on, host processes over
Zenoh): host 2:4 is compromised and has its own agent 2 claim to be 1 m east of where it is, a
well-formed outbox on a key it may put, which access control cannot refuse (docs/RUNTIME.md,
"Trust model"). With the world's plausibility check on, every one of agent 2's messages is
dropped before any receiver sees it, counted per link, and the flock flies exactly as it does
in-process when every receiver ignores agent 2: a rejected lie costs no more than losing the
liar's messages would."""

from __future__ import annotations

import numpy as np
from test_hostile import MINE, N, T, run

from vgai_agent.liars import Ignoring, LyingPolicy, Offset
from vgai_agent.local import LocalController
from vgai_world.core.bus import run_agents
from vgai_world.core.config import FlockConfig
from vgai_world.core.links.codes import LinkStatus

LIAR = MINE[0]


def test_a_lie_is_rejected_counted_and_costs_only_the_liars_messages(world_acl_swarm):
    res, victim, _ = run(world_acl_swarm, "world", lambda t, _s, _i: [],
                         tamper=lambda p: LyingPolicy(p, Offset()), strict=False,
                         plausibility=0.1)
    c = res.counters
    assert c["steps"] == T and c["late"] == c["absent"] == c["policy_error"] == 0, c
    assert c["received_outbox"] == N * T and c["malformed"] == 0, c
    got = int((res.status[:, :, LIAR] == LinkStatus.DELIVERED).sum())
    assert c["dropped_implausible"] == got > 0, c
    assert not any(victim.values()), victim  # well formed: nothing for a receiver to count
    cfg = FlockConfig(n=N, steps=T, seed=0)  # the run's (test_hostile.run)
    ctrl = LocalController.from_config(cfg)
    deaf = run_agents(cfg, [ctrl.agent_policy(i) if i == LIAR
                            else Ignoring(ctrl.agent_policy(i), [LIAR]) for i in range(N)], seed=0)
    np.testing.assert_allclose(res.traj.positions, deaf.trajectory.positions, rtol=0,
                               atol=1e-9)
    assert c["delivered"] + got == deaf.counters["delivered"]
    # and the check was what stopped it: believed, the lie moves the flock
    believed = run_agents(cfg, [LyingPolicy(ctrl.agent_policy(i), Offset()) if i == LIAR
                                else ctrl.agent_policy(i) for i in range(N)], seed=0)
    assert np.abs(believed.trajectory.positions - deaf.trajectory.positions).max() > 1e-3
