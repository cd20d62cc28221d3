"""The detector front-end: the paper's 9 box features on hand-made boxes, the shipped detector
finding a drone where it is, and the front-end driving a vision controller."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import vgai_world.render  # noqa: F401  (MUJOCO_GL default before mujoco loads)
from vgai_agent.learned import LearnedController
from vgai_agent.models.cnn import CNN_REGISTRY
from vgai_agent.models.detector import (
    DRONE_WIDTH,
    VIEW_YAW_DEG,
    DetectorFrontEnd,
    box_features,
    box_offsets,
    geometry_features,
    shipped_detector,
)
from vgai_agent.models.policy import build_policy
from vgai_world.core.config import ConfigError, FlockConfig

VH, VW = 36, 64


def paper_features(dets: list[tuple[float, float, float, float, float]]) -> list[float]:
    """The Appendix's equations written out directly: dets (cx, cy, w, h, c) in pixels."""
    rows = [((cx / VW) * 2 - 1, (cy / VH) * 2 - 1, (w / VW) * (h / VH) * c)
            for cx, cy, w, h, c in dets]
    rows.sort(key=lambda r: -r[2])
    if not rows:
        return [0.0] * 9

    def avg(rs: list, denom: float) -> list[float]:
        tot = sum(r[2] for r in rs)
        return [sum(r[0] * r[2] for r in rs) / tot, sum(r[1] * r[2] for r in rs) / tot,
                tot / denom]

    return [*rows[0], *avg(rows[:3], 3), *avg(rows, len(rows))]


def features_of(dets, junk: int = 3) -> np.ndarray:
    """box_features of one view holding ``dets`` plus ``junk`` big non-detections (c = 0)."""
    cand = [(cx, cy, w, h) for cx, cy, w, h, _ in dets] + [(30.0, 10.0, 40.0, 30.0)] * junk
    conf = [c for *_, c in dets] + [0.0] * junk
    return box_features(torch.tensor([cand], dtype=torch.float64),
                        torch.tensor([conf], dtype=torch.float64), (VH, VW))[0].numpy()


def test_one_detection_fills_all_three_groups():
    got = features_of([(48.0, 18.0, 8.0, 4.0, 0.5)])
    s = 8 / 64 * 4 / 36 * 0.5
    np.testing.assert_allclose(got, [0.5, 0.0, s, 0.5, 0.0, s / 3, 0.5, 0.0, s], atol=1e-12)


def test_no_detection_is_all_zeros():
    np.testing.assert_array_equal(features_of([]), np.zeros(9))


def test_nearest_top3_and_all_follow_the_confident_area():
    dets = [(32.0, 18.0, 8.0, 4.0, 1.0), (48.0, 18.0, 4.0, 2.0, 0.5),
            (16.0, 9.0, 6.0, 6.0, 0.9), (0.0, 36.0, 2.0, 2.0, 0.4), (60.0, 20.0, 3.0, 3.0, 0.3)]
    got = features_of(dets)
    np.testing.assert_allclose(got, paper_features(dets), atol=1e-12)
    # the largest confident area is the 6 x 6 box (s = 0.0141 > 0.0139 of the 8 x 4 at c = 1)
    assert got[0] == pytest.approx(-0.5) and got[1] == pytest.approx(-0.5)


def test_the_detector_front_end_is_registered_and_checks_its_input():
    entry = CNN_REGISTRY["detector"]
    assert entry.build is DetectorFrontEnd and not entry.trainable
    assert entry.features(5) == 180  # 9 box features x 4 views per frame
    with pytest.raises(ConfigError, match="--features 72"):
        DetectorFrontEnd((VH, 4 * VW), 24, frames=2)
    with pytest.raises(ConfigError, match="--height 36 --width 64"):
        DetectorFrontEnd((72, 4 * 128), 36)
    with pytest.raises(ConfigError, match="--gray"):
        DetectorFrontEnd((VH, 4 * VW, 3), 36)
    from vgai_train.config import TrainConfig

    with pytest.raises(ConfigError, match="--features 180"):
        TrainConfig(arch="vis-grnn", cnn="detector", features=24, frames=5)


def test_the_shipped_detector_finds_a_neighbour_where_it_is():
    from vgai_world.render.renderer import RenderConfig, SwarmRenderer, project

    assert shipped_detector().is_file()
    fe = DetectorFrontEnd((VH, 4 * VW), 36)
    with SwarmRenderer(2, RenderConfig(width=VW, height=VH)) as r:
        for bearing, dist in ((10.0, 1.0), (-100.0, 0.8), (175.0, 1.2)):
            b = math.radians(bearing)
            pos = np.array([[0.0, 0.0], [dist * math.cos(b), dist * math.sin(b)]])
            x = fe(torch.from_numpy(r.render(pos)[:1]))[0].reshape(4, 9).numpy()
            k, col, _ = project(pos[1:], VW)
            assert x[k[0], 2] > 0, (bearing, x)  # found, in the right view
            assert abs(x[k[0], 0] - (col[0] / VW * 2 - 1)) < 0.15  # at its column
            assert abs(x[k[0], 1]) < 0.2  # on the horizon
            others = np.delete(x, k[0], axis=0)
            assert np.all(others == 0), others  # and nothing in the empty sky


def test_a_box_is_read_as_a_bearing_and_a_range_in_the_world_plane():
    from vgai_world.render.scene import CAMERA_ORDER, CAMERA_YAW_DEG

    assert VIEW_YAW_DEG == tuple(CAMERA_YAW_DEG[c] for c in CAMERA_ORDER)
    # a box 8 px wide on the rear view's axis, one at its right edge column, one non-detection
    boxes = torch.tensor([[[32.0, 18.0, 8.0, 2.0], [64.0, 18.0, 8.0, 2.0], [5.0, 5.0, 9.0, 9.0]]],
                         dtype=torch.float64)
    off, det = box_offsets(boxes, torch.tensor([[0.9, 0.5, 0.0]], dtype=torch.float64),
                           (VH, VW), 180.0)
    depth = DRONE_WIDTH * 32 / 8
    np.testing.assert_allclose(off[0].numpy(), [[-depth, 0.0], [-depth, depth], [0.0, 0.0]],
                               atol=1e-12)  # the rear view's right is the world's +y
    assert det[0].tolist() == [True, True, False]
    g = geometry_features(off, det)[0].numpy()
    r = -off[0, :2].numpy()
    d2 = (r ** 2).sum(1, keepdims=True)
    np.testing.assert_allclose(g, [*r.sum(0), *(r / d2 ** 2).sum(0), *(r / d2).sum(0), 2.0],
                               rtol=1e-9)


def test_the_shipped_detector_reads_where_a_lone_neighbour_is():
    from vgai_world.render.renderer import RenderConfig, SwarmRenderer

    fe = DetectorFrontEnd((VH, 4 * VW), 36)
    with SwarmRenderer(2, RenderConfig(width=VW, height=VH)) as r:
        for bearing, dist in ((10.0, 1.0), (-100.0, 0.8), (175.0, 1.2)):
            b = math.radians(bearing)
            rel = np.array([dist * math.cos(b), dist * math.sin(b)])
            g = fe.geometry_frame_features(torch.from_numpy(r.render(np.array([[0.0, 0.0],
                                                                             rel]))[:1]))[0]
            assert g[6] == 1, g  # one detection
            est = -g[:2].numpy()  # r = own - neighbour's position
            seen = math.degrees(math.atan2(est[1], est[0]))
            assert abs((seen - bearing + 180) % 360 - 180) < 10, (bearing, seen)
            assert abs(np.linalg.norm(est) / dist - 1) < 0.35, (dist, est)


def test_the_detector_front_end_drives_a_vision_controller():
    from vgai_world.core.rollout import rollout
    from vgai_world.render.renderer import RenderConfig, make_image_source

    cfg = FlockConfig(n=6, steps=4)
    model = {"cnn": "detector", "features": 72, "frames": 2, "taps": 3, "mlp": [32],
             "hidden": 16, "c_taps": 1, "readout": [], "feature_norm": True}
    torch.manual_seed(0)
    policy = build_policy("vis-grnn", model, (VH, 4 * VW)).eval()
    ctrl = LearnedController(policy, "vis-grnn", cfg.gso, cfg.ts, {"render": {
        "width": VW, "height": VH}}, cfg.u_gain, cfg.u_limit)
    with make_image_source(cfg, RenderConfig(width=VW, height=VH)) as images:
        traj = rollout(cfg, ctrl, seed=3, images=images)
    assert traj.actions.shape == (4, 6, 2) and np.isfinite(traj.actions).all()
    assert np.abs(traj.actions).max() > 0
    # the features the GNN got are the detector's: a frozen front-end, no trainable weight
    assert not any(p.requires_grad for p in policy.frontend.parameters())


def test_shared_frames_are_detected_once_with_the_same_features():
    from vgai_world.core.init import sample_initial_state
    from vgai_world.render.renderer import RenderConfig, SwarmRenderer

    cfg = FlockConfig(n=6)
    with SwarmRenderer(6, RenderConfig(width=VW, height=VH)) as r:
        a = r.render(sample_initial_state(cfg, 0).positions)
        b = r.render(sample_initial_state(cfg, 1).positions)
        c = r.render(sample_initial_state(cfg, 2).positions)
    # 12 stacks of 2 frames holding 12 distinct strips: [a_i, b_i] and [b_i, b_i]
    stacks = torch.from_numpy(np.concatenate([np.stack([a, b], 1), np.stack([b, b], 1)]))
    fe = DetectorFrontEnd((VH, 4 * VW), 72, frames=2)
    got = fe(stacks)
    each = torch.stack([fe.frame_features(stacks[:, k]) for k in range(2)], 1)  # no sharing
    want = torch.cat([each[:, 0], each[:, 0] - each[:, 1]], 1)
    np.testing.assert_allclose(got.numpy(), want.numpy(), atol=1e-6)
    assert (want[:, :36].abs().sum(1) > 0).all()  # every agent detects someone
    # a strip seen before is not detected again, and gives the features it gave: a second
    # pass runs no detector, a batch with 6 new strips and 6 known ones runs it on the 6
    assert len(fe.memo) == 12
    seen: list[int] = []
    run = fe.frame_features
    fe.frame_features = lambda x: (seen.append(len(x)), run(x))[1]
    np.testing.assert_array_equal(fe(stacks).numpy(), got.numpy())
    assert seen == []
    mixed = torch.from_numpy(np.stack([c, a], 1))  # [c_i, a_i]
    out = fe(mixed)
    assert seen == [6] and len(fe.memo) == 18
    np.testing.assert_allclose(out[:, :36].numpy(), run(mixed[:, 0]).numpy(), atol=1e-6)
    np.testing.assert_allclose(out[:, 36:].numpy(), (run(mixed[:, 0]) - each[:6, 0]).numpy(),
                               atol=1e-6)
