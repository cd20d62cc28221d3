"""The published code's setting (``FlockConfig.dynamics='published-code'``): each of its
choices does what docs/CORE.md ("Two settings") says, and the paper setting is unchanged."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from vgai_agent.local import LocalController
from vgai_world.core.bus import run_agents
from vgai_world.core.config import ConfigError, FlockConfig
from vgai_world.core.cost import trajectory_cost, velocity_spread
from vgai_world.core.episode import Episode
from vgai_world.core.expert import CentralizedController
from vgai_world.core.graph import reachable_edges
from vgai_world.core.init import InitialState, sample_initial_state
from vgai_world.core.rollout import rollout

PUB = "published-code"


def _two_agents(d: float) -> InitialState:
    return InitialState(np.array([[0.0, 0.0], [d, 0.0]]), np.zeros((2, 2)), 0)


def test_paper_is_the_default_and_writes_no_dynamics_key():
    cfg = FlockConfig()
    assert cfg.dynamics == "paper" and "dynamics" not in cfg.to_dict()
    assert (cfg.u_gain, cfg.grad_scale, cfg.cutoff, cfg.cost_from) == (1.0, 1.0, cfg.rho, 1)
    assert (cfg.spacing, cfg.bias_fraction, cfg.potential_kind) == (0.2, 0.3, "paper")
    pub = FlockConfig(dynamics=PUB)
    assert pub.to_dict()["dynamics"] == PUB
    assert FlockConfig.from_dict(pub.to_dict()) == pub


@pytest.mark.parametrize("kw", [dict(dynamics="airsim"),
                                dict(dynamics=PUB, comm="knn", k_nn=1)])
def test_bad_dynamics_values_are_clear_errors(kw):
    with pytest.raises(ConfigError, match="dynamics|k_nn"):
        FlockConfig(**kw)


def test_forward_model_applies_a_tenth_of_u():
    cfg = FlockConfig(n=2, steps=1, dynamics=PUB, min_degree=0)
    ep = Episode(cfg, init=_two_agents(5.0))
    u = np.array([[200.0, -50.0], [1000.0, 0.0]])
    applied = ep.apply(u)
    # the command is saturated at U_MAX / 0.1 = 300, so the applied acceleration is <= 30
    np.testing.assert_array_equal(applied, [[200.0, -50.0], [300.0, 0.0]])
    np.testing.assert_allclose(ep.velocities[1], 0.1 * applied * cfg.ts, rtol=1e-12)
    paper = Episode(FlockConfig(n=2, steps=1, min_degree=0), init=_two_agents(5.0))
    np.testing.assert_array_equal(paper.apply(u), [[30.0, -30.0], [30.0, 0.0]])


@pytest.mark.parametrize("d", [1.2, 1.3, 0.8])
def test_potential_gradient_is_scaled_and_cut_at_r2_over_R(d):
    cfg = FlockConfig(n=2, dynamics=PUB, radius=1.5, min_degree=0)
    st = _two_agents(d)
    step = SimpleNamespace(positions=st.positions, velocities=st.velocities)
    u = CentralizedController.from_config(cfg).act(step)
    tanner = 2 * d * (1 / d**4 - 1 / d**2)  # -grad of 1/r^2 + log r^2 on agent 0, along -x
    expect = 0.0 if d * d > cfg.radius else 0.1 * tanner
    assert cfg.cutoff == pytest.approx(math.sqrt(1.5))
    np.testing.assert_allclose(u[0], [-expect, 0.0], atol=1e-12)
    np.testing.assert_allclose(u[1], [expect, 0.0], atol=1e-12)


def test_cost_is_summed_from_t0_to_T_minus_1():
    cfg = FlockConfig(n=10, steps=15, dynamics=PUB)
    traj = rollout(cfg, CentralizedController.from_config(cfg), seed=4)
    v = traj.velocities
    assert traj.cost == pytest.approx(float(velocity_spread(v[:-1]).sum()), rel=1e-12)
    assert traj.cost == pytest.approx(trajectory_cost(v, 0))
    assert traj.cost != pytest.approx(trajectory_cost(v, 1))
    ep = Episode(cfg, seed=4)
    while not ep.done:
        ep.apply(CentralizedController.from_config(cfg).act(ep.observe()))
    assert ep.cost == pytest.approx(traj.cost, rel=1e-12)


def test_velocity_bias_reaches_v_init():
    """The flock's mean initial velocity is the bias plus the mean of 50 uniforms (std
    v_init / sqrt(150)); beyond 0.75 v_init it is out of the paper's +-0.3 v_init bias."""
    def biggest(dyn: str) -> float:
        cfg = FlockConfig(dynamics=dyn)
        return max(np.abs(sample_initial_state(cfg, s).velocities.mean(axis=0)).max()
                   for s in range(150)) / cfg.v_init
    assert biggest(PUB) > 0.75 > biggest("paper")


def test_initial_spacing_is_a_tenth_of_a_metre():
    def closest(dyn: str) -> float:
        out = []
        for s in range(40):
            p = sample_initial_state(FlockConfig(dynamics=dyn), s).positions
            d = np.linalg.norm(p[:, None] - p[None], axis=-1) + np.eye(len(p)) * 1e9
            out.append(d.min())
        return min(out)
    assert 0.1 <= closest(PUB) < 0.2 <= closest("paper")


def test_knn_is_the_k_minus_1_nearest_symmetrized():
    cfg = FlockConfig(comm="knn", k_nn=7, dynamics=PUB)
    p = sample_initial_state(cfg, 3).positions
    got = reachable_edges(p, cfg).dense()
    # the published rule, written out: per row, the entries strictly below the (K+1)-th
    # smallest distance of the row (which holds the agent's own 0), then sign(A + A^T)
    d = np.linalg.norm(p[:, None] - p[None], axis=-1)
    a = np.zeros_like(d, dtype=bool)
    for i in range(len(p)):
        a[i] = d[i] < np.sort(d[i])[cfg.k_nn]
    a = a | a.T
    np.fill_diagonal(a, False)
    np.testing.assert_array_equal(got, a)
    assert got.sum(axis=1).min() >= cfg.k_nn - 1


@pytest.mark.parametrize("comm", ["disk", "knn"])
def test_per_agent_run_matches_the_batched_rollout(comm):
    """The per-agent local controller saturates at the command limit and dead-reckons its
    neighbours with the 0.1 gain, so it reproduces the in-process rollout."""
    cfg = FlockConfig(n=12, steps=40, comm=comm, k_nn=5, dynamics=PUB)
    ctrl = LocalController.from_config(cfg)
    ref = rollout(cfg, ctrl, seed=2)
    bus = run_agents(cfg, [ctrl.agent_policy(i) for i in range(cfg.n)], seed=2)
    np.testing.assert_allclose(bus.trajectory.positions, ref.positions, rtol=0, atol=1e-9)
    np.testing.assert_allclose(bus.trajectory.actions, ref.actions, rtol=0, atol=1e-9)
    assert bus.trajectory.cost == pytest.approx(ref.cost, rel=1e-12)


def test_same_seed_same_trajectory():
    cfg = FlockConfig(n=12, steps=30, dynamics=PUB)
    a = rollout(cfg, LocalController.from_config(cfg), seed=7)
    b = rollout(cfg, LocalController.from_config(cfg), seed=7)
    np.testing.assert_array_equal(a.velocities, b.velocities)


def test_position_based_ratio_is_near_the_papers():
    """The point of the setting: position-based / centralized near the paper's 4.13 (it is
    17-18 in the paper setting). 5 seeds here; RESULTS.md has 20."""
    cfg = FlockConfig(dynamics=PUB)
    ratios = []
    for s in range(1000, 1005):
        init = sample_initial_state(cfg, s)
        c = rollout(cfg, CentralizedController.from_config(cfg), seed=s, init=init)
        lo = rollout(cfg, LocalController.from_config(cfg), seed=s, init=init)
        ratios.append(lo.cost / c.cost)
    assert 3.5 < np.mean(ratios) < 6.0


def test_a_checkpoint_of_the_other_setting_is_named_as_trained_differently():
    from vgai_agent import zoo

    meta = {"flock": {"n": 50, "steps": 100, "comm": "disk", "radius": 1.5}}
    assert zoo.trained_differently(meta, {**meta["flock"], "dynamics": PUB}) == [
        "dynamics: trained 'paper', now 'published-code'"]
    assert zoo.trained_differently(meta, dict(meta["flock"])) == []
