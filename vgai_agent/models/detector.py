"""The object-detector front-end (paper Section VI-F and its Appendix): a small single-stage
drone detector, frozen after training, and the paper's 9 box features per camera view.

The paper used a pre-trained YOLO-v3 fine-tuned on annotated renders. Ours is trained here on
MuJoCo's own segmentation renders (``vgai_train/detector.py``, docs/RENDERING.md "The drone
detector"): a few convolutions over one gray camera view, predicting per output cell (stride
``STRIDE``) an objectness logit and a box (CenterNet/YOLO-style: the cell that holds a box's
centre predicts it; offset in the cell, log width and height). No batch norm, so a batch of
one view gives the numbers of any batch.

``box_features`` turns one view's detections (x, y, w, h, c) into the Appendix's 9 numbers,
with the confident area s = w h c and detections sorted by s (largest, i.e. nearest, first):

- 1-3: x, y, s of the largest;
- 4-6: the s-weighted mean x, y of the 3 largest and their summed s / 3;
- 7-9: the s-weighted mean x, y of all detections and their summed s / N_obj.

x, y are the box centre in [-1, 1] of the view (0: the optical axis), w, h fractions of the
view's width and height; a view without detections gives zeros. The paper writes the top-3
sum over i = 1..3 after naming the largest i = 0; we read "averaged top 3 nearest objects"
as the three largest, the largest included.

``DetectorFrontEnd`` (``--cnn detector``) runs the frozen detector on each of a strip's four
views and concatenates their features: 36 per frame. With ``frames`` > 1 it enters the GNN as
[f(t), f(t) - f(t-1), ...], as the CNN's input does, so F = 36 * frames: a detection says
where a neighbour is, the difference how it moves.

``box_offsets`` and ``geometry_features`` read the same detections as geometry instead: each
box's bearing from its column and its range from its width (all drones fly at one altitude and
every camera is level with a fixed world yaw, so a box is a point in the plane), summed into the
perfect-state features' terms over the detected neighbours.
``bench/studies/detector_information.py`` probes how much of the expert's action they hold; no
front-end feeds them to a GNN yet.
"""

from __future__ import annotations

import hashlib
import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch
import torch.nn.functional as fn
from torch import nn

from vgai_world.core.config import ConfigError

log = logging.getLogger(__name__)

STRIDE = 2
"""Pixels per output cell of the detector (an 18 x 32 grid on a 36 x 64 view)."""
BOX_FEATURES = 9
"""Features per camera view (the Appendix's X(t))."""
VIEWS = 4
MEMO_LIMIT = 200_000
"""Strips whose features ``DetectorFrontEnd`` remembers (~30 MB; a 20-episode N = 50
training set holds 100 000): more, and it forgets them all and starts again."""
VIEW_YAW_DEG = (90.0, 0.0, -90.0, 180.0)
"""Azimuth of each view's optical axis, views in CAMERA_ORDER (vgai_world/render/scene.py's
CAMERA_YAW_DEG; a test keeps the two equal)."""
DRONE_WIDTH = 0.37
"""Width (m) a neighbour shows, for its range from its box: the drone is 0.33 m across its
axes and 0.42 m diagonally (scene.py's ARM and ROTOR), and its yaw is fixed, so which width a
camera sees depends on the bearing. The mean keeps the range from that alone within 13 %."""
GEOMETRY_FEATURES = 7
"""``geometry_features`` per frame: sums over detections of r, r/|r|^4 and r/|r|^2 per axis
(r = own position minus the neighbour's, as in the perfect-state features), and the count."""
DETECTOR_FILE = "detector.pt"
"""The shipped detector's weights in ``checkpoints/detector/`` (not ``model.pt``: it is no
controller, so the model zoo does not list it)."""


class BoxDetector(nn.Module):
    """Gray view (B, H, W) uint8 (or float on 0..255) -> (B, 5, H/2, W/2): objectness logit,
    centre offset logits (x, y) in the cell, log width and height in units of STRIDE."""

    def __init__(self, channels: Sequence[int] = (16, 24, 24, 24, 24),
                 dilations: Sequence[int] = (1, 1, 2, 4, 8)) -> None:
        super().__init__()
        if len(channels) != len(dilations) or len(channels) < 2:
            raise ValueError("BoxDetector: one dilation per conv layer, at least 2 layers")
        layers: list[nn.Module] = []
        cin = 1
        for j, (c, d) in enumerate(zip(channels, dilations, strict=True)):
            # layer 1 downsamples to the output grid; the dilated ones widen the receptive
            # field to ~65 px, as wide as a drone 0.3 m away, without further striding
            layers += [nn.Conv2d(cin, c, 3, stride=STRIDE if j == 1 else 1, padding=d,
                                 dilation=d), nn.ReLU()]
            cin = c
        self.body = nn.Sequential(*layers)
        self.head = nn.Conv2d(cin, 5, 1)
        with torch.no_grad():  # objectness starts at p = 0.01 (RetinaNet's prior): ~1 % of
            self.head.bias[0] = -4.6  # the cells hold a drone, so the focal loss starts sane
        self.channels, self.dilations = tuple(channels), tuple(dilations)

    def forward(self, views: torch.Tensor) -> torch.Tensor:
        x = views.float().unsqueeze(1) / 255.0 - 0.5
        return self.head(self.body(x))


def decode(out: torch.Tensor, thresh: float = 0.3) -> tuple[torch.Tensor, torch.Tensor]:
    """Dense decoding of ``BoxDetector`` output (B, 5, h, w): every cell's box (B, h*w, 4)
    as [cx, cy, w, h] in pixels and its confidence (B, h*w), zero unless the cell is a local
    maximum of objectness (3 x 3, CenterNet's peak NMS) with probability >= ``thresh``."""
    prob = torch.sigmoid(out[:, 0])
    peak = fn.max_pool2d(prob.unsqueeze(1), 3, stride=1, padding=1).squeeze(1) == prob
    conf = torch.where(peak & (prob >= thresh), prob, torch.zeros_like(prob))
    b, _, h, w = out.shape
    rows = torch.arange(h, dtype=out.dtype).view(1, h, 1)
    cols = torch.arange(w, dtype=out.dtype).view(1, 1, w)
    cx = (cols + torch.sigmoid(out[:, 1])) * STRIDE
    cy = (rows + torch.sigmoid(out[:, 2])) * STRIDE
    bw = torch.exp(out[:, 3].clamp(-6, 6)) * STRIDE
    bh = torch.exp(out[:, 4].clamp(-6, 6)) * STRIDE
    boxes = torch.stack([cx, cy, bw, bh], dim=-1).reshape(b, h * w, 4)
    return boxes, conf.reshape(b, h * w)


def box_features(boxes: torch.Tensor, conf: torch.Tensor, view_hw: tuple[int, int]
                 ) -> torch.Tensor:
    """The 9 features of each view from its candidate boxes (B, M, 4) [cx, cy, w, h] in
    pixels and confidences (B, M), zero for a candidate that is no detection -> (B, 9)."""
    vh, vw = view_hw
    x = boxes[..., 0] / vw * 2 - 1
    y = boxes[..., 1] / vh * 2 - 1
    det = conf > 0
    s = boxes[..., 2] / vw * boxes[..., 3] / vh * conf * det
    k = min(3, s.shape[1])
    order = torch.argsort(s, dim=1, descending=True, stable=True)
    xs, ys, ss = (torch.gather(v, 1, order) for v in (x, y, s))
    n_obj = det.sum(dim=1).clamp_min(1).to(s.dtype)

    def wmean(v: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
        tot = w.sum(dim=1)
        return torch.where(tot > 0, (v * w).sum(dim=1) / torch.where(tot > 0, tot, 1), 0)

    first = torch.stack([xs[:, 0] * (ss[:, 0] > 0), ys[:, 0] * (ss[:, 0] > 0), ss[:, 0]], 1)
    top = torch.stack([wmean(xs[:, :k], ss[:, :k]), wmean(ys[:, :k], ss[:, :k]),
                       ss[:, :k].sum(dim=1) / 3], 1)
    every = torch.stack([wmean(x, s), wmean(y, s), s.sum(dim=1) / n_obj], 1)
    return torch.cat([first, top, every], dim=1)


def box_offsets(boxes: torch.Tensor, conf: torch.Tensor, view_hw: tuple[int, int],
                yaw_deg: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Where each detection of one view (boxes (B, M, 4) [cx, cy, w, h] in pixels,
    confidences (B, M)) lies relative to the camera in the world's plane: (B, M, 2) offsets in
    metres, zero where there is no detection, and the detection mask (B, M). A 90 deg view's
    focal length is half its width, so the column gives right/depth and the width in pixels
    ``DRONE_WIDTH`` * focal / depth."""
    _, vw = view_hw
    focal = vw / 2
    det = conf > 0
    depth = DRONE_WIDTH * focal / boxes[..., 2].clamp_min(0.5)
    right = (boxes[..., 0] - focal) / focal * depth
    th = torch.deg2rad(torch.tensor(yaw_deg, dtype=boxes.dtype))
    fwd = torch.stack([torch.cos(th), torch.sin(th)])
    rgt = torch.stack([torch.sin(th), -torch.cos(th)])
    off = depth[..., None] * fwd + right[..., None] * rgt
    return off * det[..., None], det


def geometry_features(offsets: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """``GEOMETRY_FEATURES`` from the offsets (B, M, 2) of the detected neighbours (mask
    (B, M)): sums of r, r/|r|^4, r/|r|^2 with r = -offset, then the count -> (B, 7)."""
    r = -offsets * mask[..., None]
    d2 = (r * r).sum(-1).clamp_min(1e-6)
    w = mask.to(r.dtype)
    return torch.cat([r.sum(1), (r / (d2 ** 2)[..., None] * w[..., None]).sum(1),
                      (r / d2[..., None] * w[..., None]).sum(1), w.sum(1, keepdim=True)], 1)


def stack_frames(x: torch.Tensor) -> torch.Tensor:
    """Per-frame features (B, frames, F), frame 0 the newest, as they enter the GNN:
    [f(t), f(t) - f(t-1), ...] -> (B, frames * F)."""
    return torch.cat([x[:, :1], x[:, :1] - x[:, 1:]], dim=1).flatten(1)


def load_detector(path: Path) -> tuple[BoxDetector, dict[str, Any]]:
    """(detector in eval mode, its metadata: view size, threshold, training) from a file
    written by ``vgai detector train`` / ``ship``."""
    try:
        doc = torch.load(path, map_location="cpu", weights_only=True)
        meta = dict(doc["meta"])
        net = BoxDetector(meta["channels"], meta["dilations"])
        net.load_state_dict({k: v.float() for k, v in doc["state_dict"].items()})
    except FileNotFoundError:
        raise ConfigError(f"{path}: no detector weights; train them with `vgai detector train` "
                          f"and `vgai detector ship`, or restore checkpoints/detector/"
                          f"{DETECTOR_FILE} from git") from None
    except (OSError, KeyError, RuntimeError, TypeError, ValueError) as e:
        raise ConfigError(f"{path}: not a vgai detector file ({type(e).__name__}: {e})"
                          ) from None
    return net.eval(), meta


def shipped_detector() -> Path:
    """The shipped detector's weights file (``checkpoints/detector/detector.pt`` of the zoo)."""
    from vgai_agent.zoo import zoo_dirs

    for root in zoo_dirs():
        if (root / "detector" / DETECTOR_FILE).is_file():
            return root / "detector" / DETECTOR_FILE
    return zoo_dirs()[0] / "detector" / DETECTOR_FILE


class DetectorFrontEnd(nn.Module):
    """Frozen detector + the 9 box features of each of the strip's 4 views (``--cnn
    detector``): uint8 strips (B, H, 4W) or stacks (B, frames, H, 4W) -> (B, 36 * frames)."""

    def __init__(self, image_shape: tuple[int, ...], out_features: int = 36, frames: int = 1,
                 detector: str | Path | None = None) -> None:
        super().__init__()
        if len(image_shape) != 2:
            raise ConfigError(f"the detector front-end reads gray strips; image shape "
                              f"{tuple(image_shape)} is colour: render with --gray")
        if image_shape[1] % VIEWS:
            raise ConfigError(f"strip width {image_shape[1]} is not {VIEWS} camera views")
        want = VIEWS * BOX_FEATURES * frames
        if out_features != want:
            raise ConfigError(f"features={out_features}: the detector front-end gives "
                              f"{BOX_FEATURES} per view x {VIEWS} views x {frames} frames = "
                              f"{want}; pass --features {want}")
        self.frames, self.view_hw = frames, (int(image_shape[0]), int(image_shape[1]) // VIEWS)
        self.path = Path(detector) if detector else shipped_detector()
        self.detector = BoxDetector()
        self.thresh = 0.3
        self.memo: dict[bytes, torch.Tensor] = {}
        """Strip digest -> its 36 features (``unique_frame_features``)."""
        self.load_pretrained()

    def load_pretrained(self) -> None:
        """(Re)load the frozen detector's weights; ``make_cnn`` calls it after its init."""
        net, meta = load_detector(self.path)
        trained = (int(meta["height"]), int(meta["width"]))
        if trained != self.view_hw:
            raise ConfigError(f"the detector {self.path} was trained on {trained[0]} x "
                              f"{trained[1]} views; these are {self.view_hw[0]} x "
                              f"{self.view_hw[1]}: render with --height {trained[0]} --width "
                              f"{trained[1]}")
        self.detector = net
        self.thresh = float(meta.get("thresh", 0.3))
        self.memo.clear()
        for p in self.detector.parameters():
            p.requires_grad_(False)

    def train(self, mode: bool = True) -> DetectorFrontEnd:
        super().train(mode)
        self.detector.eval()  # frozen: never in training mode
        return self

    def detections(self, strips: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, H, 4W) -> ``decode``'s candidate boxes (B * 4, M, 4) and confidences
        (B * 4, M), view k of strip b at row 4 b + k, views in CAMERA_ORDER."""
        b, h, w4 = strips.shape
        vw = w4 // VIEWS
        views = strips.reshape(b, h, VIEWS, vw).permute(0, 2, 1, 3).reshape(b * VIEWS, h, vw)
        # fp32 even under the policy's bf16 autocast: a detection is a threshold decision,
        # and the detector was scored in fp32
        with torch.no_grad(), torch.autocast("cpu", enabled=False):
            return decode(self.detector(views.float().contiguous()), self.thresh)

    def frame_features(self, strips: torch.Tensor) -> torch.Tensor:
        """(B, H, 4W) -> (B, 36): the 9 features of each view, views in CAMERA_ORDER."""
        boxes, conf = self.detections(strips)
        with torch.no_grad():
            feats = box_features(boxes, conf, self.view_hw)
        return feats.reshape(len(strips), VIEWS * BOX_FEATURES)

    def geometry_frame_features(self, strips: torch.Tensor) -> torch.Tensor:
        """(B, H, 4W) -> (B, 7): ``geometry_features`` over the detections of all 4 views."""
        b = len(strips)
        boxes, conf = self.detections(strips)
        m = boxes.shape[1]
        boxes, conf = boxes.reshape(b, VIEWS, m, 4), conf.reshape(b, VIEWS, m)
        with torch.no_grad():
            parts = [box_offsets(boxes[:, k], conf[:, k], self.view_hw, VIEW_YAW_DEG[k])
                     for k in range(VIEWS)]
            return geometry_features(torch.cat([o for o, _ in parts], 1),
                                     torch.cat([d for _, d in parts], 1))

    def unique_frame_features(self, strips: torch.Tensor) -> torch.Tensor:
        """``frame_features`` of each distinct strip once, and of a strip seen before (in
        ``memo``) not again: a training window's stacks share most frames (8 steps of 5
        frames hold 12 distinct ones per agent), training draws its windows from a fixed set
        of episodes, and the frozen detector is the cost (~1 ms a view on one core, 35x
        DroNet's per strip stack). Features are a function of the strip alone (no batch
        norm), so a remembered one is the one a fresh pass gives."""
        flat = strips.reshape(len(strips), -1)
        uniq, inv = torch.unique(flat, dim=0, return_inverse=True)
        keys = [hashlib.blake2b(row.numpy().tobytes(), digest_size=16).digest()
                for row in uniq]
        todo = [i for i, k in enumerate(keys) if k not in self.memo]
        if todo:
            fresh = self.frame_features(uniq[todo].reshape(-1, *strips.shape[1:]))
            if len(self.memo) + len(todo) > MEMO_LIMIT:
                self.memo.clear()
            self.memo.update(zip((keys[i] for i in todo), fresh, strict=True))
        return torch.stack([self.memo[k] for k in keys])[inv]

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        if self.frames == 1:
            return self.unique_frame_features(images)
        b, f = images.shape[:2]
        x = self.unique_frame_features(images.reshape(b * f, *images.shape[2:])).reshape(b, f, -1)
        return stack_frames(x)


__all__ = ["BOX_FEATURES", "DETECTOR_FILE", "DRONE_WIDTH", "GEOMETRY_FEATURES", "STRIDE",
           "VIEW_YAW_DEG", "BoxDetector", "DetectorFrontEnd", "box_features", "box_offsets",
           "decode", "geometry_features", "load_detector", "shipped_detector", "stack_frames"]
