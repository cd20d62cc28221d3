"""Rollouts are deterministic, keep the step-0 radio contract, and the per-agent local
controller driven over an in-process message bus reproduces the batched one."""

import numpy as np
import pytest

from vgai_agent.local import LocalController
from vgai_world.core.bus import run_agents
from vgai_world.core.config import FlockConfig
from vgai_world.core.expert import CentralizedController
from vgai_world.core.graph import reachable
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


@pytest.mark.parametrize("loss,budget", [(0.0, 0), (0.2, 0), (0.0, 100), (0.3, 60)])
def test_per_agent_local_over_message_bus_equals_batched_rollout(loss, budget):
    """Same links (loss and byte budget included) and the same trajectory in both forms."""
    cfg = FlockConfig(n=9, steps=60, loss=loss)
    ctrl = LocalController(cfg.rho)
    ref = rollout(cfg, ctrl, seed=2, budget_bytes=budget)
    bus = run_agents(cfg, [ctrl.agent_policy(i) for i in range(cfg.n)], seed=2,
                     budget_bytes=budget)
    assert (bus.trajectory.adj == ref.adj).all() and (bus.trajectory.reach == ref.reach).all()
    assert all(p.nbytes == ctrl.payload_nbytes for out in bus.outboxes for p in out)
    if budget:
        assert bus.counters["dropped_budget"] > 0
        assert (ref.adj.sum(axis=2) <= budget // ctrl.payload_nbytes).all()
    if loss:
        assert bus.counters["dropped_loss"] > 0
    np.testing.assert_allclose(bus.trajectory.positions, ref.positions, rtol=0, atol=1e-9)
    np.testing.assert_allclose(bus.trajectory.actions, ref.actions, rtol=0, atol=1e-9)


def test_budget_changes_the_links_of_the_batched_rollout():
    cfg = FlockConfig(n=9, steps=20)
    free = rollout(cfg, LocalController(cfg.rho), seed=1)
    capped = rollout(cfg, LocalController(cfg.rho), seed=1, budget_bytes=48)
    assert (capped.adj.sum(axis=2) <= 1).all() and free.adj.sum() > capped.adj.sum()
