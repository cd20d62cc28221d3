"""Detector training: its data are labelled from the segmentation render, a run resumes to the
weights of an uninterrupted one, the seed decides the weights, and ship writes a loadable
detector with its card."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

import vgai_world.render  # noqa: F401  (MUJOCO_GL default before mujoco loads)
from vgai_agent.models.detector import DetectorFrontEnd, load_detector
from vgai_train.detector import (
    DetectorConfig,
    evaluate,
    load_views,
    render_episode,
    ship,
    train,
)
from vgai_world.core.config import ConfigError

TINY = dict(envs="plain", n=5, train_episodes=1, test_episodes=1, steps="0,3",
            channels="4,4", dilations="1,1", batch=4, log_every=2, threads=1)


def weights(path) -> dict[str, torch.Tensor]:
    return torch.load(path, weights_only=True)["state_dict"]


def test_episode_boxes_are_the_segmentation_of_its_images():
    cfg = DetectorConfig(**TINY)
    ep = render_episode(cfg, "plain", 7)
    s, n, h, w4 = ep["images"].shape
    assert (s, n, h, w4) == (2, 5, 36, 256) and ep["positions"].shape == (2, 5, 2)
    b = ep["boxes"]
    assert len(b) and (b[:, 8] >= cfg.min_pixels).all()
    assert (b[:, 3] != b[:, 1]).all()  # a drone never boxes itself
    # each box holds pixels darker than the plain sky around them (the drones are darker)
    for st, agent, view, _, x0, y0, x1, y1, _ in b[:10]:
        patch = ep["images"][st, agent, :, view * 64:(view + 1) * 64][y0:y1, x0:x1]
        assert patch.min() < ep["images"][st, agent, 0, view * 64]


def test_resume_gives_the_uninterrupted_weights_and_the_seed_decides(tmp_path):
    a = train(DetectorConfig(**TINY, updates=4), tmp_path / "a")
    train(DetectorConfig(**TINY, updates=2), tmp_path / "b")  # "interrupted" at 2 ...
    b = train(DetectorConfig(**TINY, updates=4), tmp_path / "b")  # ... and resumed
    wa, wb = weights(a), weights(b)
    assert all(torch.equal(wa[k], wb[k]) for k in wa)
    c = train(DetectorConfig(**TINY, updates=4, seed=1), tmp_path / "c")
    assert not all(torch.equal(wa[k], weights(c)[k]) for k in wa)
    with pytest.raises(ConfigError, match="differs in lr"):
        train(DetectorConfig(**TINY, updates=4, lr=1e-2), tmp_path / "a")
    # the training views are the rendered ones, boxes and all
    v = load_views(DetectorConfig(**TINY), tmp_path / "a" / "data", "train")
    assert v.images.shape == (2 * 5 * 4, 36, 64) and len(v.boxes) == len(v.images)
    assert sum(len(x) for x in v.boxes) > 0

    res = evaluate(DetectorConfig(**TINY), tmp_path / "a" / "data", a)
    assert 0.0 <= res["plain"]["ap50"] <= 1.0 and res["plain"]["true_boxes"] > 0

    dest = ship(tmp_path / "a", zoo=tmp_path / "zoo")
    card = json.loads((dest / "card.json").read_text())
    assert card["eval"]["plain"]["true_boxes"] == res["plain"]["true_boxes"]
    assert card["command"] == f"vgai detector train --out {tmp_path / 'a'}"  # no CLI line given
    net, meta = load_detector(dest / "detector.pt")
    assert (meta["height"], meta["width"]) == (36, 64)
    fe = DetectorFrontEnd((36, 256), 36, detector=dest / "detector.pt")
    assert fe(torch.zeros(2, 36, 256, dtype=torch.uint8)).shape == (2, 36)
    assert np.isfinite(fe(torch.full((1, 36, 256), 90, dtype=torch.uint8)).numpy()).all()


def test_vgai_train_learns_behind_the_frozen_shipped_detector(tmp_path):
    from vgai.cli import main
    from vgai_agent.models.detector import shipped_detector
    from vgai_agent.registry import make_controller
    from vgai_train.checkpoint import make_images
    from vgai_world.core.config import FlockConfig
    from vgai_world.core.rollout import rollout

    out = tmp_path / "det"
    assert main(["train", "--arch", "vis-dagnn", "--preset", "ci", "--cnn", "detector",
                 "--features", "72", "--frames", "2", "--width", "64", "--height", "36",
                 "--updates", "3", "--dagger-updates", "2", "--no-eval", "--out", str(out)]) == 0
    state = torch.load(out / "model.pt", weights_only=True)
    first = torch.load(out / "phase0.pt", weights_only=True)
    frozen = torch.load(shipped_detector(), weights_only=True)["state_dict"]
    for k, v in frozen.items():  # the detector is the shipped one, untouched by training
        assert torch.equal(state[f"frontend.detector.{k}"], v)
    assert any(not torch.equal(state[k], first[k]) for k in state if k.startswith("gnn."))
    cfg = FlockConfig(n=8, steps=3)
    ctrl = make_controller("vis-dagnn", cfg, checkpoint=out)
    with make_images(ctrl, cfg) as images:
        traj = rollout(cfg, ctrl, seed=5, images=images)
    assert np.isfinite(traj.actions).all() and np.abs(traj.actions).max() > 0
