"""Initial states honour the paper's rejection rules, in bounded time, deterministically."""

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from vgai_world.core.config import ConfigError, FlockConfig
from vgai_world.core.graph import disk_graph
from vgai_world.core.init import (
    _sample_initial_state_reference,
    _Violations,
    sample_initial_state,
    violations,
)


def _assert_same_draws(cfg, seeds):
    for seed in seeds:
        ref = _sample_initial_state_reference(cfg, seed)
        new = sample_initial_state(cfg, seed)
        assert new.redraws == ref.redraws, (cfg, seed)
        # bit for bit: the raw float64 bytes (stricter than ==, which equates -0.0 and 0.0)
        assert new.positions.tobytes() == ref.positions.tobytes(), (cfg, seed)
        assert new.velocities.tobytes() == ref.velocities.tobytes(), (cfg, seed)


@pytest.mark.parametrize("min_dist", [0.2, 0.0])
@pytest.mark.parametrize("disc", ["quarter_n", "sqrt_n"])
@pytest.mark.parametrize("n", [8, 20, 50, 60, 75])
def test_incremental_sampler_makes_the_reference_draws(n, disc, min_dist):
    _assert_same_draws(FlockConfig(n=n, radius=1.5, init_disc=disc, min_dist=min_dist),
                       range(12))


def test_training_and_eval_seeds_are_unchanged():
    # N = 50, default rules: the seeds of our training (0..19) and evaluation (1000..1019) runs
    _assert_same_draws(FlockConfig(n=50), [*range(20), *range(1000, 1020)])


@pytest.mark.parametrize("changes", [
    dict(n=60, init_disc="sqrt_n", min_degree=5),  # degree rule: ~500-800 redraws
    dict(n=100, min_dist=0.4),  # spacing rule: ~450-630 redraws
    dict(n=200, init_disc="constant_density"),
])
def test_incremental_sampler_matches_over_many_redraws(changes):
    cfg = FlockConfig(**changes)
    assert sample_initial_state(cfg, 0).redraws >= 20
    _assert_same_draws(cfg, range(3))


def test_incremental_offenders_match_the_whole_swarm_check_at_exact_ties():
    # Lattice points: ~250 pairs at exactly the radius (dx*dx + dy*dy == r*r), pairs at exactly
    # min_dist and coincident ones, the cases where < versus <= and the distance arithmetic
    # decide. After every move the incremental offender set must equal the whole-swarm check's.
    cfg = FlockConfig(n=60, radius=1.5, min_dist=0.2, min_degree=3)
    grid = np.array([(0.3 * a, 0.4 * b) for a in range(-5, 6) for b in range(-4, 5)])
    grid = np.concatenate([grid, [(0.12, 0.16), (0.2, 0.0), (1.5, 0.0), (0.9, 1.2)]])
    rng = np.random.default_rng(0)
    pos = grid[rng.choice(len(grid), cfg.n)].copy()
    state = _Violations(pos, cfg, disc_radius=2.5)
    for _ in range(300):
        np.testing.assert_array_equal(state.offenders(), violations(pos, cfg))
        state.move(int(rng.integers(cfg.n)), grid[rng.integers(len(grid))].copy())


def test_constant_density_disc():
    base = FlockConfig(n=50)
    # the same disc (and draws) as quarter_n at N = 50, the same density at every N
    assert base.replace(init_disc="constant_density").disc_radius == base.disc_radius
    s, t = (sample_initial_state(base.replace(init_disc=d), 3) for d in
            ("quarter_n", "constant_density"))
    assert s.positions.tobytes() == t.positions.tobytes()
    for n in (200, 1000, 10_000):
        cfg = FlockConfig(n=n, init_disc="constant_density")
        assert n / (math.pi * cfg.disc_radius**2) == pytest.approx(
            50 / (math.pi * base.disc_radius**2), rel=1e-12)


def test_large_constant_density_state_satisfies_the_rules():
    cfg = FlockConfig(n=3000, init_disc="constant_density")
    s = sample_initial_state(cfg, 1)
    tree = cKDTree(s.positions)
    deg = np.bincount(tree.query_pairs(cfg.radius, output_type="ndarray").ravel(),
                      minlength=cfg.n)
    assert deg.min() >= cfg.min_degree
    d, _ = tree.query(s.positions, k=2)
    assert d[:, 1].min() >= cfg.min_dist
    assert len(violations(s.positions, cfg)) == 0


@pytest.mark.parametrize("disc", ["quarter_n", "sqrt_n"])
@pytest.mark.parametrize("n", [10, 50, 75])
def test_every_initial_state_satisfies_the_rules(disc, n):
    cfg = FlockConfig(n=n, init_disc=disc)
    for seed in range(15):
        s = sample_initial_state(cfg, seed)
        d = np.linalg.norm(s.positions[:, None] - s.positions[None], axis=-1)
        d[np.diag_indices(n)] = np.inf
        assert d.min() >= cfg.min_dist
        assert disk_graph(s.positions, cfg.radius).sum(1).min() >= cfg.min_degree
        assert np.all(np.abs(s.velocities) <= 1.3 * cfg.v_init)


def test_same_seed_same_state_and_different_seeds_differ():
    cfg = FlockConfig(n=20)
    a, b, c = (sample_initial_state(cfg, s) for s in (4, 4, 5))
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.velocities, b.velocities)
    assert not np.allclose(a.positions, c.positions)


def test_first_draw_is_pinned():
    # Guards determinism across machines and versions: PCG64 seeded with (seed, stream tag).
    s = sample_initial_state(FlockConfig(n=5, min_degree=0, min_dist=0.0), 0)
    np.testing.assert_allclose(s.positions[0], [-0.93925571, 0.90563376], atol=1e-8)
    np.testing.assert_allclose(s.velocities[0], [-0.71546032, 0.90244214], atol=1e-8)
    assert s.redraws == 0
    assert np.all(np.hypot(*s.positions.T) <= 5**0.25)


def test_impossible_rules_fail_with_a_clear_error():
    cfg = FlockConfig(n=30, radius=0.05, min_degree=5, init_disc="sqrt_n", max_redraws=200)
    with pytest.raises(ConfigError, match="no valid initial state"):
        sample_initial_state(cfg, 0)
