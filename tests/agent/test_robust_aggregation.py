"""Robust neighbour aggregation (issue 32, vgai_agent.aggregation) and register bounds
(vgai_agent.register_bounds): one extreme neighbour moves the trimmed sum less than the mean,
and a GNN controller with them on flies the same in all three forms."""

from __future__ import annotations

import logging

import numpy as np
import pytest
import torch

from vgai_agent.aggregation import relative_terms, trimmed_sum
from vgai_agent.register_bounds import (
    BOUNDS_FILE,
    RegisterBounds,
    architectural_bounds,
    calibrate,
    load_bounds,
)
from vgai_agent.registry import make_controller
from vgai_agent.zoo import resolve
from vgai_world.core.bus import run_agents, run_batches
from vgai_world.core.config import FlockConfig
from vgai_world.core.controller import agent_batch
from vgai_world.core.edges import EdgeList
from vgai_world.core.expert import relative_features
from vgai_world.core.rollout import rollout


def test_trim_zero_is_the_plain_sum_and_empty_segments_are_zero():
    rng = np.random.default_rng(0)
    vals = rng.normal(size=(7, 3))
    indptr = np.array([0, 3, 3, 7])
    want = np.stack([vals[0:3].sum(0), np.zeros(3), vals[3:7].sum(0)])
    np.testing.assert_allclose(trimmed_sum(vals, indptr, 0), want, atol=1e-12)
    got = trimmed_sum(vals, indptr, 1)
    assert (got[1] == 0).all()
    # 3 terms with trim 1: the median, times 3; 4 terms: the middle two's mean, times 4
    np.testing.assert_allclose(got[0], 3 * np.median(vals[0:3], axis=0), atol=1e-12)
    np.testing.assert_allclose(got[2], 4 * np.sort(vals[3:7], axis=0)[1:3].mean(0),
                               atol=1e-12)
    with pytest.raises(ValueError, match="trim"):
        trimmed_sum(vals, indptr, -1)


@pytest.mark.parametrize("extreme", [1e3, -1e3, 50.0])
def test_one_extreme_neighbour_moves_the_trimmed_sum_less_than_the_mean(extreme):
    rng = np.random.default_rng(1)
    honest = rng.normal(size=(8, 4))
    lied = np.concatenate([honest, np.full((1, 4), extreme)])
    for trim in (1, 2):
        before = trimmed_sum(honest, np.array([0, 8]), trim)[0] / 8
        after = trimmed_sum(lied, np.array([0, 9]), trim)[0] / 9
        mean_shift = np.abs(lied.mean(0) - honest.mean(0))
        trim_shift = np.abs(after - before)
        assert (trim_shift < mean_shift).all(), (trim, trim_shift, mean_shift)
        # bounded by the honest terms' spread, whatever the liar claims
        assert (trim_shift <= honest.max(0) - honest.min(0)).all()


def test_relative_terms_sum_to_the_perfect_state_features():
    rng = np.random.default_rng(2)
    pos, vel = rng.uniform(-2, 2, (12, 2)), rng.normal(size=(12, 2))
    pos[3] = pos[4]  # a coincident pair contributes nothing
    edges = EdgeList.from_pairs(12, *np.nonzero(rng.uniform(size=(12, 12)) < 0.4))
    i, j = edges.recv, edges.send
    terms = relative_terms(pos[i] - pos[j], vel[i] - vel[j])
    np.testing.assert_allclose(trimmed_sum(terms, edges.indptr, 0),
                               relative_features(pos, vel, edges), rtol=1e-12, atol=1e-12)


@pytest.fixture
def one_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.mark.parametrize("name", ["grnn-disk", "vis-grnn-disk"])
def test_architectural_bounds_of_a_grnn(name):
    logging.getLogger("vgai_agent.learned").setLevel(logging.ERROR)
    ctrl = make_controller(name, FlockConfig(n=4, steps=3), clip_registers=True)
    gnn = ctrl.policy.gnn
    b = architectural_bounds(gnn, "mean")
    assert np.isinf(b.lo[:gnn._ny]).all() and (b.lo[gnn._ny:] == -1).all()
    assert (b.hi[gnn._ny:] == 1).all()
    assert np.isinf(architectural_bounds(gnn, "adjacency").hi).all()
    shipped = (resolve(name) / BOUNDS_FILE).is_file()  # calibrated, tightened by these
    assert ctrl.bounds.source.startswith("calibrated" if shipped else "architecture")
    assert (ctrl.bounds.lo[gnn._ny:] >= -1).all() and (ctrl.bounds.hi[gnn._ny:] <= 1).all()


def test_calibrated_bounds_round_trip_and_clip(tmp_path, one_thread):
    logging.getLogger("vgai_agent.learned").setLevel(logging.ERROR)
    cfg = FlockConfig(n=10, steps=15, seed=0)
    ctrl = make_controller("grnn-disk", cfg)
    b = calibrate(ctrl, cfg, seeds=[0, 1])
    assert np.isfinite(b.lo).all() and (b.lo <= b.hi).all()
    assert (b.lo[ctrl.policy.gnn._ny:] >= -1).all() and (b.hi[ctrl.policy.gnn._ny:] <= 1).all()
    ckpt = tmp_path / "ckpt"
    ckpt.mkdir()
    b.save(ckpt)
    got = load_bounds(ckpt, ctrl.policy.gnn, "mean")
    np.testing.assert_array_equal(got.lo, b.lo)
    np.testing.assert_array_equal(got.hi, b.hi)
    assert (got.clip(np.full(len(b.lo), 1e5)) == b.hi).all()
    (ckpt / BOUNDS_FILE).write_text('{"lo": [0], "hi": [1], "source": "x"}')
    with pytest.raises(ValueError, match="registers"):
        load_bounds(ckpt, ctrl.policy.gnn, "mean")


def test_calibrated_bounds_leave_honest_runs_unchanged(one_thread):
    """The range an honest flock sends, calibrated on the same episode, clips nothing."""
    logging.getLogger("vgai_agent.learned").setLevel(logging.ERROR)
    cfg = FlockConfig(n=10, steps=15, seed=0)
    plain = make_controller("grnn-disk", cfg)
    ref = rollout(cfg, plain, seed=4)
    clipped = make_controller("grnn-disk", cfg)
    clipped.bounds = calibrate(clipped, cfg, seeds=[4])
    got = rollout(cfg, clipped, seed=4)
    np.testing.assert_allclose(got.positions, ref.positions, rtol=0, atol=1e-6)


@pytest.mark.parametrize("name", ["dagnn-disk", "grnn-disk"])
def test_trimmed_controller_flies_alike_in_all_three_forms(name, one_thread):
    logging.getLogger("vgai_agent.learned").setLevel(logging.ERROR)
    cfg = FlockConfig(n=12, steps=20)
    ctrl = make_controller(name, cfg, trim=1, clip_registers=True)
    assert ctrl.trim == 1
    plain = rollout(cfg, make_controller(name, cfg), seed=2)
    ref = rollout(cfg, ctrl, seed=2)
    assert np.abs(ref.positions - plain.positions).max() > 1e-6  # the option acts
    got = run_batches(cfg, [agent_batch(ctrl, range(0, 5)), agent_batch(ctrl, range(5, 12))],
                      seed=2)
    per = run_agents(cfg, [ctrl.agent_policy(i) for i in range(cfg.n)], seed=2)
    np.testing.assert_allclose(got.trajectory.positions, ref.positions, rtol=0, atol=1e-6)
    np.testing.assert_allclose(per.trajectory.positions, ref.positions, rtol=0, atol=1e-5)


def test_bad_options_are_config_errors():
    from vgai_world.core.config import ConfigError

    cfg = FlockConfig(n=4, steps=3)
    with pytest.raises(ConfigError, match="trim"):
        make_controller("grnn-disk", cfg, trim=-1)
    ctrl = make_controller("grnn-disk", cfg)
    with pytest.raises(ConfigError, match="registers"):
        type(ctrl)(ctrl.policy, "grnn", bounds=RegisterBounds(np.zeros(2), np.ones(2), "x"))
    assert resolve("grnn-disk").is_dir()
