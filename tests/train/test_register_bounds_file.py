"""A learned controller's ``register_bounds.json`` (issue 32: learned features bounded to the
range seen in training): ``vgai train`` writes it, the shipped GNN checkpoints carry the one
``python -m vgai_train.bounds`` writes, and a controller built with ``clip_registers=True``
clips a received 1e30 register to it."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from vgai.cli import main
from vgai_agent import zoo
from vgai_agent.neighbour_state import STATE_LEN
from vgai_agent.register_bounds import BOUNDS_FILE
from vgai_agent.registry import make_controller
from vgai_train import bounds
from vgai_world.core.config import FlockConfig
from vgai_world.core.controller import AgentObs, Message


def test_training_seeds_are_every_rounds_and_below_the_evaluation_seeds():
    from vgai_train.config import preset

    _, train, _ = preset("paper", "grnn")
    seeds = bounds.training_seeds(train)
    assert seeds == list(range(train.data_seed, train.data_seed + train.total_trajectories))
    assert max(seeds) < 900  # neither the validation (900:920) nor the test seeds (1000:1020)
    assert bounds.calibration_seeds(train) == seeds
    _, vision, _ = preset("paper", "vis-grnn")
    assert bounds.calibration_seeds(vision) == bounds.training_seeds(vision)[:3]


def test_a_finished_training_run_writes_its_bounds(tmp_path, quiet_one_thread):
    out = tmp_path / "grnn"
    assert main(["train", "--arch", "grnn", "--preset", "ci", "--out", str(out),
                 "--updates", "5", "--eval-seeds", "0"]) == 0
    doc = json.loads((out / BOUNDS_FILE).read_text())
    meta = json.loads((out / "config.json").read_text())
    n = meta["train"]["n_expert"] + meta["train"]["rounds"] * meta["train"]["n_dagger"]
    assert doc["source"].startswith(f"calibrated: training seeds 0:{n}")
    ctrl = make_controller("grnn", FlockConfig.from_dict(meta["flock"]), out,
                           clip_registers=True)
    assert ctrl.bounds.source.startswith("calibrated")
    assert len(ctrl.bounds.lo) == ctrl.policy.gnn.msg_dim
    assert np.isfinite(ctrl.bounds.lo).all() and (ctrl.bounds.lo < ctrl.bounds.hi).all()
    again = bounds.bounds_of(out)  # the file is what the command computes
    np.testing.assert_allclose(ctrl.bounds.hi, again.hi, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(ctrl.bounds.lo, again.lo, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("name", ["grnn-disk", "dagnn-disk"])
def test_the_shipped_bounds_are_what_the_command_writes(name, tmp_path, quiet_one_thread):
    src = zoo.resolve(name)
    ckpt = tmp_path / name
    ckpt.mkdir()
    for f in ("config.json", "model.pt"):
        shutil.copy2(src / f, ckpt / f)
    assert bounds.main([str(ckpt)]) == 0
    got, shipped = (json.loads((d / BOUNDS_FILE).read_text()) for d in (ckpt, src))
    assert got["source"] == shipped["source"] == (
        "calibrated: training seeds 0:20, 50 agents, margin 0.1")
    for key in ("lo", "hi"):
        np.testing.assert_allclose(got[key], shipped[key], rtol=1e-6, atol=1e-9)


def _payload(policy, r: tuple[float, float]) -> np.ndarray:
    """An honest perfect-state outbox: what ``policy`` sends alone at ``r``, at rest."""
    _, out = policy.step(AgentObs(0, 1, np.array(r), np.zeros(2)), [])
    return np.asarray(out, dtype=np.float64)


@pytest.mark.parametrize("name", ["grnn-disk", "dagnn-disk"])
def test_a_1e30_register_is_clipped_to_the_training_range(name, quiet_one_thread):
    cfg = FlockConfig(n=4, steps=3)
    clipped = make_controller(name, cfg, clip_registers=True)
    b = clipped.bounds
    assert b.source.startswith("calibrated") and np.isfinite(b.hi).all()
    honest = _payload(make_controller(name, cfg).agent_policy(1), (0.6, 0.0))
    lie, at_bound = honest.copy(), honest.copy()
    lie[STATE_LEN:], at_bound[STATE_LEN:] = 1e30, b.hi
    me = AgentObs(1, 0, np.zeros(2), np.zeros(2))

    def heard(ctrl, payload):
        return ctrl.agent_policy(0).step(me, [Message(1, 0, payload)])

    u_lie, sent_lie = heard(clipped, lie)
    u_bound, sent_bound = heard(clipped, at_bound)
    np.testing.assert_array_equal(u_lie, u_bound)  # 1e30 reads as the bound, nothing more
    np.testing.assert_array_equal(sent_lie, sent_bound)
    assert np.isfinite(sent_lie).all() and np.abs(u_lie).max() < 1e3
    plain_u, plain_sent = heard(make_controller(name, cfg), lie)
    assert not np.allclose(plain_sent[STATE_LEN:], sent_lie[STATE_LEN:])  # unclipped: it acts


def test_bad_margin_seeds_and_no_checkpoint_are_one_line_errors(tmp_path, capsys):
    with pytest.raises(SystemExit):
        bounds.main([str(tmp_path), "--margin", "-1"])
    with pytest.raises(SystemExit):
        bounds.main([str(tmp_path / "nothing")])
    with pytest.raises(SystemExit):  # the test seeds are for reporting only
        bounds.main([str(zoo.resolve("grnn-disk")), "--seeds", "1000:1020"])
    err = capsys.readouterr().err
    assert "--margin -1" in err and "no config.json" in err
    assert "[1000, 1001, 1002, 1003, 1004] are not training seeds" in err
    assert "Traceback" not in err
