"""Initial states honour the paper's rejection rules, in bounded time, deterministically."""

import numpy as np
import pytest

from vgai_world.core.config import ConfigError, FlockConfig
from vgai_world.core.graph import disk_graph
from vgai_world.core.init import sample_initial_state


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
