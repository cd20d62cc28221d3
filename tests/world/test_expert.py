"""The potential, the centralized expert and its one-hop restriction, worked by hand."""

import numpy as np
import pytest

from vgai_world.core.expert import (
    centralized_action,
    local_action,
    local_action_one,
    potential,
    relative_features,
    relative_features_one,
    repulsion,
)


@pytest.mark.parametrize("kind", ["paper", "tanner"])
def test_repulsion_is_minus_potential_gradient(kind):
    rng = np.random.default_rng(0)
    rho = 1.0
    pos = rng.uniform(-0.8, 0.8, (5, 2))
    def total(p):
        d = np.linalg.norm(p[:, None] - p[None], axis=-1)
        iu = np.triu_indices(len(p), 1)
        return potential(d[iu], rho, kind).sum()
    f = repulsion(pos, rho, kind)
    h = 1e-6
    for i in range(5):
        for a in range(2):
            e = np.zeros_like(pos)
            e[i, a] = h
            grad = (total(pos + e) - total(pos - e)) / (2 * h)
            assert f[i, a] == pytest.approx(-grad, rel=1e-5, abs=1e-6)


def test_potential_is_constant_beyond_rho():
    assert potential(np.array([1.5, 3.0, 10.0]), 1.2).tolist() == [potential(1.2, 1.2)] * 3
    assert np.all(repulsion(np.array([[0.0, 0.0], [1.3, 0.0]]), 1.2) == 0)


def test_two_agents_by_hand():
    # r_12 = (-0.5, 0): paper force on 1 is 2 r_12 (1/d^4 + 1/d^2) = 2(-0.5)(16 + 4) = -20
    pos = np.array([[0.0, 0.0], [0.5, 0.0]])
    vel = np.array([[1.0, 0.0], [0.0, 2.0]])
    u = centralized_action(pos, vel, rho=1.0, kind="paper")
    np.testing.assert_allclose(u[0], [-(1 - 0) - 20.0, -(0 - 2)])
    np.testing.assert_allclose(u[1], [-(0 - 1) + 20.0, -(2 - 0)])
    ut = centralized_action(pos, vel, rho=1.0, kind="tanner")  # 2(-0.5)(16 - 4) = -12
    np.testing.assert_allclose(ut[0], [-1 - 12.0, 2.0])


def test_three_agents_by_hand_consensus_only():
    pos = np.array([[0.0, 0.0], [5.0, 0.0], [0.0, 5.0]])  # all beyond rho
    vel = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, -1.0]])
    u = centralized_action(pos, vel, rho=1.0)
    # u_i = -sum_j (v_i - v_j) = -(3 v_i - sum v) with sum v = 0
    np.testing.assert_allclose(u, -3 * vel)


def test_local_restricts_to_neighbours_and_matches_per_agent_form():
    rng = np.random.default_rng(3)
    pos = rng.uniform(-1.5, 1.5, (8, 2))
    vel = rng.uniform(-2, 2, (8, 2))
    full = ~np.eye(8, dtype=bool)
    np.testing.assert_allclose(local_action(pos, vel, full, 1.0), centralized_action(pos, vel, 1.0))
    adj = rng.random((8, 8)) < 0.4
    np.fill_diagonal(adj, False)
    batched = local_action(pos, vel, adj, 1.0)
    feats = relative_features(pos, vel, adj)
    for i in range(8):
        nb = np.flatnonzero(adj[i])
        np.testing.assert_allclose(local_action_one(pos[i], vel[i], pos[nb], vel[nb], 1.0),
                                   batched[i], atol=1e-9)
        np.testing.assert_allclose(relative_features_one(pos[i], vel[i], pos[nb], vel[nb]),
                                   feats[i], atol=1e-9)
    assert not np.allclose(batched, centralized_action(pos, vel, 1.0))
