"""Link-model properties: disk symmetric, KNN degree, no self-loops, seeded loss, GSO."""

import numpy as np
import pytest

from vgai_world.core.graph import delivered, disk_graph, knn_graph, link_uniform, shift_operator


@pytest.fixture
def pos():
    return np.random.default_rng(5).uniform(-3, 3, (40, 2))


def _dist(p):
    return np.linalg.norm(p[:, None] - p[None], axis=-1)


def test_disk_graph_matches_brute_force_and_is_symmetric(pos):
    adj = disk_graph(pos, 1.5)
    d = _dist(pos)
    expect = (d <= 1.5) & ~np.eye(len(pos), dtype=bool)
    np.testing.assert_array_equal(adj, expect)
    assert (adj == adj.T).all() and not adj.diagonal().any()


def test_knn_directed_has_exact_degree_and_nearest(pos):
    k = 6
    adj = knn_graph(pos, k)
    assert (adj.sum(1) == k).all() and not adj.diagonal().any()
    d = _dist(pos) + np.diag(np.full(len(pos), np.inf))
    for i in range(len(pos)):
        assert set(np.flatnonzero(adj[i])) == set(np.argsort(d[i])[:k])


def test_knn_symmetrizations(pos):
    a = knn_graph(pos, 5)
    u, m = knn_graph(pos, 5, "union"), knn_graph(pos, 5, "mutual")
    np.testing.assert_array_equal(u, a | a.T)
    np.testing.assert_array_equal(m, a & a.T)
    assert (u.sum(1) >= 5).all() and (m.sum(1) <= 5).all()
    with pytest.raises(ValueError):
        knn_graph(pos, len(pos))


def test_delivered_is_seeded_subset_with_the_requested_rate(pos):
    adj = disk_graph(pos, 2.5)
    a = delivered(adj, seed=7, step=3, loss=0.3)
    np.testing.assert_array_equal(a, delivered(adj, seed=7, step=3, loss=0.3))
    assert not (a & ~adj).any()
    assert not np.array_equal(a, delivered(adj, seed=7, step=4, loss=0.3))
    assert abs(1 - a.sum() / adj.sum() - 0.3) < 0.05
    np.testing.assert_array_equal(delivered(adj, 7, 3, 0.0), adj)
    # The decision for one link depends only on (seed, step, sender, receiver).
    assert link_uniform(7, 3, 2, 9) == link_uniform(7, 3, np.array([2]), np.array([9]))[0]


def test_shift_operators(pos):
    adj = disk_graph(pos, 1.5)
    s = shift_operator(adj, "mean")
    deg = adj.sum(1)
    np.testing.assert_allclose(s.sum(1)[deg > 0], 1.0)
    assert (s[~adj] == 0).all()
    np.testing.assert_array_equal(shift_operator(adj, "adjacency"), adj.astype(float))
