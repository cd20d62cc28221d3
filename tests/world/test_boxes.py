"""Boxes from MuJoCo's segmentation render: where the projection says, hidden drones have none,
and the labelled pixels are the drones' pixels in the image."""

from __future__ import annotations

import math

import numpy as np
import pytest

import vgai_world.render  # noqa: F401  (MUJOCO_GL default before mujoco loads)
from vgai_world.render.boxes import average_precision, iou, match, strip_boxes, view_boxes
from vgai_world.render.renderer import RenderConfig, SwarmRenderer, project
from vgai_world.render.scene import quadrotor_mesh

H, W = 72, 128


@pytest.fixture(scope="module")
def trio():
    with SwarmRenderer(3, RenderConfig(width=W, height=H)) as r:
        yield r


def at(bearing_deg: float, dist: float) -> np.ndarray:
    b = math.radians(bearing_deg)
    return np.array([dist * math.cos(b), dist * math.sin(b)])


FAR = np.array([0.0, -0.05])  # inside drone 0's near clip: invisible to drone 0


@pytest.mark.parametrize("bearing,dist", [(0, 1.5), (20, 2.0), (-25, 1.0), (90, 1.2),
                                          (160, 2.5), (-105, 0.8)])
def test_a_box_sits_where_the_drone_projects(trio, bearing, dist):
    # bearings whose drone lies inside one view (near a view edge it spans two)
    pos = np.stack([np.zeros(2), at(bearing, dist), FAR])
    boxes = strip_boxes(trio.labels(pos)[0])
    k, col, depth = project(pos[1:2], W)
    assert [len(b) for b in boxes] == [int(v == k[0]) for v in range(4)]
    drone, x0, y0, x1, y1, _ = boxes[k[0]][0]
    assert drone == 1
    # the box spans the drone mesh's vertices projected through the pinhole (focal W/2 px
    # both ways, square pixels), to a pixel: columns from project(), rows from the height
    verts = quadrotor_mesh()["vertex"]
    kv, cols, depths = project(verts[:, :2] + pos[1], W)
    assert set(kv.tolist()) == {k[0]}
    rows = H / 2 - W / 2 * verts[:, 2] / depths
    assert abs(x0 - cols.min()) <= 1 and abs(x1 - cols.max()) <= 1
    assert abs(y0 - rows.min()) <= 1 and abs(y1 - rows.max()) <= 1
    assert abs((x0 + x1) / 2 - col[0]) <= 0.1 * (x1 - x0) + 1  # centred on the drone


def test_a_drone_hidden_behind_a_nearer_one_has_no_box(trio):
    near, behind = at(10, 1.0), at(10, 2.5)
    boxes = strip_boxes(trio.labels(np.stack([np.zeros(2), near, behind]))[0])
    assert [b[0] for b in boxes[1]] == [1]  # only the nearer drone, in the front view
    # moved aside, it shows again, where it projects
    aside = at(30, 2.5)
    boxes = strip_boxes(trio.labels(np.stack([np.zeros(2), near, aside]))[0])
    ids = sorted(int(b[0]) for b in boxes[1])
    assert ids == [1, 2]
    _, col, _ = project(aside[None], W)
    b2 = next(b for b in boxes[1] if b[0] == 2)
    assert abs((b2[1] + b2[3]) / 2 - col[0]) <= 0.1 * (b2[3] - b2[1]) + 1


def test_labels_are_the_drone_pixels_of_the_image(trio):
    pos = np.stack([np.zeros(2), at(5, 1.4), at(-170, 2.0)])
    lab = trio.labels(pos)[0]
    img = trio.render(pos)[0].astype(int)
    empty = trio.render(np.stack([np.zeros(2), FAR, FAR + [0, 0.01]]))[0].astype(int)
    changed = np.abs(img - empty) > 0
    drone = lab >= 0
    # every labelled pixel changed; changed pixels outside the labels are at most the
    # anti-aliasing-free edge pixels a sub-pixel offset can flip (none, in practice)
    assert drone.sum() > 50 and changed[drone].mean() > 0.95
    assert (changed & ~drone).sum() <= 0.05 * drone.sum()
    assert set(np.unique(lab)) == {-1, 1, 2}


def test_every_agent_sees_its_neighbours_and_never_itself(trio):
    pos = np.stack([np.zeros(2), at(0, 1.5), at(90, 1.5)])
    lab = trio.labels(pos)
    for i in range(3):
        assert i not in set(np.unique(lab[i]))
        assert set(np.unique(lab[i])) == {-1} | ({0, 1, 2} - {i})


def test_view_boxes_on_a_hand_made_label_image():
    lab = np.full((6, 8), -1)
    lab[1:3, 2:5] = 4
    lab[4, 7] = 0
    got = view_boxes(lab)
    assert got.tolist() == [[0, 7, 4, 8, 5, 1], [4, 2, 1, 5, 3, 6]]
    assert view_boxes(lab, min_pixels=2).tolist() == [[4, 2, 1, 5, 3, 6]]
    with pytest.raises(ValueError, match="4 \\* W"):
        strip_boxes(np.zeros((4, 10)))


def test_iou_match_and_ap():
    a = np.array([[0, 0, 2, 2], [10, 10, 12, 12]])
    b = np.array([[1, 0, 3, 2]])
    assert iou(a, b)[:, 0].tolist() == [pytest.approx(2 / 6), 0.0]
    truth = np.array([[0, 0, 4, 4], [10, 0, 14, 4]])
    pred = np.array([[0, 0, 4, 4], [0, 0, 4, 3.5], [10, 0, 14, 4]])
    hit = match(pred, np.array([0.9, 0.8, 0.3]), truth)
    assert hit.tolist() == [True, False, True]  # the duplicate of a claimed box is a miss
    # ranked hit, miss, hit over 2 true boxes: P = 1 at R = 0.5, 2/3 at R = 1
    ap = average_precision(np.array([0.9, 0.8, 0.3]), hit, 2)
    assert ap["ap"] == pytest.approx(0.5 * 1 + 0.5 * 2 / 3) and ap["max_recall"] == 1.0
