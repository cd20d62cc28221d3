"""Rollouts are deterministic, keep the step-0 radio contract, and the per-agent local
controller driven over an in-process message bus reproduces the batched one."""

import numpy as np

from vgai_agent.local import LocalController
from vgai_world.core.config import FlockConfig
from vgai_world.core.controller import AgentObs, Message
from vgai_world.core.expert import CentralizedController
from vgai_world.core.graph import reachable
from vgai_world.core.init import sample_initial_state
from vgai_world.core.physics import SwarmPhysics
from vgai_world.core.rollout import Trajectory, rollout


def test_same_seed_and_config_same_trajectory():
    cfg = FlockConfig(n=12, steps=40)
    a = rollout(cfg, LocalController(cfg.rho), seed=3)
    b = rollout(cfg, LocalController(cfg.rho), seed=3)
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.actions, b.actions)
    c = rollout(cfg, LocalController(cfg.rho), seed=4)
    assert not np.allclose(a.positions[0], c.positions[0])


def test_radio_delivers_nothing_at_step_zero_and_the_graph_after():
    cfg = FlockConfig(n=10, steps=5)
    tr = rollout(cfg, LocalController(cfg.rho), seed=0)
    assert not tr.adj[0].any()
    assert tr.reach[0].any()
    for t in range(1, 5):
        np.testing.assert_array_equal(tr.adj[t], reachable(tr.positions[t], cfg))


def test_centralized_flocks_and_trajectory_file_round_trips(tmp_path):
    cfg = FlockConfig(n=20, steps=100)
    tr = rollout(cfg, CentralizedController(cfg.rho), seed=1)
    assert tr.final_spread < 0.1 * np.sqrt(((tr.velocities[0] - tr.velocities[0].mean(0)) ** 2)
                                           .sum(1).mean())
    tr.save(tmp_path / "t.npz", cfg)
    back, cfg2 = Trajectory.load(tmp_path / "t.npz")
    assert cfg2 == cfg and back.seed == 1 and back.controller == "centralized"
    np.testing.assert_array_equal(back.positions, tr.positions)
    np.testing.assert_array_equal(back.adj, tr.adj)


def test_per_agent_local_over_message_bus_equals_batched_rollout():
    cfg = FlockConfig(n=9, steps=60, loss=0.2)
    ref = rollout(cfg, LocalController(cfg.rho), seed=2)
    init = sample_initial_state(cfg, 2)
    phys = SwarmPhysics(cfg.n)
    phys.set_state(init.positions, init.velocities)
    agents = [LocalController(cfg.rho).agent_policy(i) for i in range(cfg.n)]
    outbox: dict[int, np.ndarray] = {}
    for t in range(cfg.steps):
        pos, vel = phys.positions, phys.velocities
        np.testing.assert_allclose(pos, ref.positions[t], atol=1e-9)
        adj = ref.adj[t]  # delivered links of step t (loss included)
        u = np.zeros((cfg.n, 2))
        new_out = {}
        for i, agent in enumerate(agents):
            inbox = [Message(j, t - 1, outbox[j]) for j in np.flatnonzero(adj[i])]
            u[i], new_out[i] = agent.step(AgentObs(t, i, pos[i], vel[i]), inbox)
        outbox = new_out
        phys.step(u)
    np.testing.assert_allclose(phys.positions, ref.positions[-1], atol=1e-9)
