"""Bounding boxes of the drones in each camera view, from a segmentation render (pure numpy).

``SwarmRenderer.labels`` gives, per pixel of a strip, the index of the drone it shows (-1:
none). A drone's box in view k is the tight box around *its visible pixels* in that view
(a modal box): a drone hidden behind a nearer one has no pixel and no box, one partly hidden
gets the box of the part that shows, one outside the view has none. Boxes smaller than
``min_pixels`` visible pixels are dropped: at 36 x 64 a drone beyond ~5 m is one or two
pixels, which no detector (and no IoU of 0.5) can resolve.

Box rows: ``(drone, x0, y0, x1, y1, pixels)`` in pixels of the view, edges exclusive
(``x1 - x0`` is the width), ``view`` in CAMERA_ORDER.
"""

from __future__ import annotations

import numpy as np

BOX_FIELDS = ("drone", "x0", "y0", "x1", "y1", "pixels")


def view_boxes(labels: np.ndarray, min_pixels: int = 1) -> np.ndarray:
    """Boxes (M, 6) int of one view's label image (H, W) (drone index or -1 per pixel),
    sorted by drone index."""
    lab = np.asarray(labels)
    if lab.ndim != 2:
        raise ValueError(f"labels of one view are (H, W); got shape {lab.shape}")
    if min_pixels < 1:
        raise ValueError(f"min_pixels={min_pixels}: a box needs at least one pixel")
    ys, xs = np.nonzero(lab >= 0)
    if not len(xs):
        return np.zeros((0, 6), np.int64)
    ids = lab[ys, xs].astype(np.int64)
    drones, inv, counts = np.unique(ids, return_inverse=True, return_counts=True)
    m = len(drones)
    x0 = np.full(m, np.iinfo(np.int64).max)
    y0 = x0.copy()
    x1 = np.full(m, -1)
    y1 = x1.copy()
    np.minimum.at(x0, inv, xs)
    np.minimum.at(y0, inv, ys)
    np.maximum.at(x1, inv, xs)
    np.maximum.at(y1, inv, ys)
    out = np.stack([drones, x0, y0, x1 + 1, y1 + 1, counts], axis=1)
    return out[counts >= min_pixels]


def strip_boxes(labels: np.ndarray, views: int = 4, min_pixels: int = 1) -> list[np.ndarray]:
    """Per view of a strip's labels (H, views * W): ``view_boxes`` of each view."""
    lab = np.asarray(labels)
    if lab.ndim != 2 or lab.shape[1] % views:
        raise ValueError(f"a strip's labels are (H, {views} * W); got shape {lab.shape}")
    w = lab.shape[1] // views
    return [view_boxes(lab[:, k * w:(k + 1) * w], min_pixels) for k in range(views)]


def iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pairwise IoU (len(a), len(b)) of boxes given as (..., 4) [x0, y0, x1, y1] (any unit,
    edges exclusive)."""
    a = np.asarray(a, np.float64).reshape(-1, 4)
    b = np.asarray(b, np.float64).reshape(-1, 4)
    ix = np.clip(np.minimum(a[:, None, 2], b[None, :, 2])
                 - np.maximum(a[:, None, 0], b[None, :, 0]), 0, None)
    iy = np.clip(np.minimum(a[:, None, 3], b[None, :, 3])
                 - np.maximum(a[:, None, 1], b[None, :, 1]), 0, None)
    inter = ix * iy
    area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    union = area_a[:, None] + area_b[None, :] - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1), 0.0)


def average_precision(scores: np.ndarray, matched: np.ndarray, n_truth: int) -> dict[str, float]:
    """VOC-style AP (all-point interpolation) of detections over a whole test set: ``scores``
    their confidences, ``matched`` whether each hit an unclaimed true box at the IoU threshold
    (``match``), ``n_truth`` the number of true boxes."""
    if n_truth < 1:
        raise ValueError("average precision needs at least one true box")
    order = np.argsort(-np.asarray(scores, np.float64), kind="stable")
    tp = np.asarray(matched, bool)[order]
    ctp, cfp = np.cumsum(tp), np.cumsum(~tp)
    recall = ctp / n_truth
    precision = ctp / np.maximum(ctp + cfp, 1)
    # precision envelope, then the area under the step curve
    mrec = np.concatenate([[0.0], recall, [recall[-1] if len(recall) else 0.0]])
    mpre = np.concatenate([[1.0], precision, [0.0]])
    mpre = np.maximum.accumulate(mpre[::-1])[::-1]
    ap = float(np.sum((mrec[1:] - mrec[:-1]) * mpre[1:]))
    return {"ap": ap, "max_recall": float(recall[-1]) if len(recall) else 0.0}


def match(pred: np.ndarray, scores: np.ndarray, truth: np.ndarray, thresh: float = 0.5
          ) -> np.ndarray:
    """Greedy matching of one image's predictions (P, 4) to its true boxes (T, 4), highest
    score first: a prediction is a hit if its best IoU with a still unclaimed true box is
    >= ``thresh``. Returns (P,) bool in the order of ``pred``."""
    hit = np.zeros(len(pred), bool)
    if not len(pred) or not len(truth):
        return hit
    ious = iou(pred, truth)
    free = np.ones(len(truth), bool)
    for p in np.argsort(-np.asarray(scores), kind="stable"):
        cand = np.where(free, ious[p], -1.0)
        t = int(np.argmax(cand))
        if cand[t] >= thresh:
            hit[p], free[t] = True, False
    return hit


__all__ = ["BOX_FIELDS", "average_precision", "iou", "match", "strip_boxes", "view_boxes"]
