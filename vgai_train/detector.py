"""The drone detector's data, training, evaluation and shipping (``vgai detector``).

Data (``make_data``): flock states of N drones drawn by the project's initial-state sampler
(``sample_initial_state``, step 0) and the centralized expert's rollout from it (the other
``steps``), one episode seed at a time; each state rendered by ``SwarmRenderer`` (every
drone's four views, gray, the size the VGAI recipe trains at) in every environment, and
labelled from the same renderer's segmentation pass (``SwarmRenderer.labels``) with the boxes
of ``vgai_world/render/boxes.py``. Files ``DIR/data/<env>/ep<seed>.npz``, written atomically:
an interrupted generation resumes by skipping what is on disk.

Training (``train``): Adam on views drawn uniformly from the training episodes of every
environment; loss = focal objectness on the cell that holds each box's centre + L1 on the
box's offset and log size there. ``DIR/train_state.pt`` every ``log_every`` updates holds the
weights, Adam's state and the sampler's RNG, so an interrupted run resumes to the weights of
an uninterrupted one (tested); ``DIR/detector.pt`` is the result.

Evaluation (``evaluate``): on the held-out episodes, per environment, VOC AP at IoU 0.5
(all-point interpolation), and precision / recall at the deployed threshold, recall also by
the drone's distance.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from vgai_world.core.config import ConfigError

log = logging.getLogger(__name__)

BOXES_COLUMNS = ("state", "agent", "view", "drone", "x0", "y0", "x1", "y1", "pixels")
"""Columns of an episode file's ``boxes`` array."""


def _tuple(value: Any, name: str, kind: type) -> tuple:
    if isinstance(value, str):
        value = [v for v in value.replace(" ", "").split(",") if v]
    try:
        return tuple(kind(v) for v in value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name}={value!r}: give a comma list, e.g. "
                          f"{'plain,mountain' if kind is str else '0,5,15'}") from None


@dataclass
class DetectorConfig:
    """The drone detector: its data, network and training (``vgai detector``)."""

    envs: tuple[str, ...] = ("plain", "mountain")
    """Environments rendered, comma list (each gets its own data and test scores)."""
    n: int = 50
    """Drones per flock state (the paper's N)."""
    width: int = 64
    """Camera view width in pixels (the shipped VGAI recipe's 36 x 64)."""
    height: int = 36
    """Camera view height in pixels."""
    train_seed: int = 0
    """First training episode seed; episodes train_seed .. train_seed + train_episodes - 1."""
    train_episodes: int = 16
    """Training episodes (flock initial states, each rolled out by the expert)."""
    test_seed: int = 3000
    """First held-out episode seed (away from training 0.. and evaluation 1000..)."""
    test_episodes: int = 3
    """Held-out episodes, scored per environment."""
    steps: tuple[int, ...] = (0, 5, 15, 40, 99)
    """Steps of each expert rollout that are rendered (0: the sampled initial state)."""
    min_pixels: int = 3
    """Drones with fewer visible pixels in a view get no box (at 36 x 64 a drone beyond
    ~5 m is one or two pixels: nothing a detector or an IoU of 0.5 can resolve)."""
    channels: tuple[int, ...] = (16, 24, 24, 24, 24)
    """Conv widths of the detector (BoxDetector)."""
    dilations: tuple[int, ...] = (1, 1, 2, 4, 8)
    """Dilation of each conv (receptive field ~65 px)."""
    updates: int = 3000
    """Adam updates."""
    batch: int = 64
    """Camera views per update."""
    lr: float = 2e-3
    """Adam learning rate."""
    seed: int = 0
    """Seed of the weight initialisation and of the view sampler."""
    thresh: float = 0.3
    """Detection threshold on objectness deployed in the front-end (and for P / R)."""
    threads: int = 1
    """torch CPU threads."""
    log_every: int = 100
    """Updates between curve rows and resumable checkpoints."""

    def __post_init__(self) -> None:
        self.envs = _tuple(self.envs, "envs", str)
        self.steps = _tuple(self.steps, "steps", int)
        self.channels = _tuple(self.channels, "channels", int)
        self.dilations = _tuple(self.dilations, "dilations", int)
        self.validate()

    def validate(self) -> None:
        from vgai_world.render.scene import ENVIRONMENTS

        bad = [e for e in self.envs if e not in ENVIRONMENTS]
        if bad or not self.envs:
            raise ConfigError(f"envs={','.join(self.envs)!r}: use a comma list of "
                              f"{', '.join(ENVIRONMENTS)}")
        for name in ("n", "width", "height", "train_episodes", "test_episodes", "min_pixels",
                     "updates", "batch", "threads", "log_every"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 1:
                raise ConfigError(f"{name}={v!r}: must be an integer >= 1")
        if self.n < 2:
            raise ConfigError(f"n={self.n}: a drone needs neighbours to see; use n >= 2")
        if not self.steps or min(self.steps) < 0:
            raise ConfigError(f"steps={self.steps}: non-negative rollout steps, e.g. 0,5,15")
        if len(self.channels) != len(self.dilations) or len(self.channels) < 2:
            raise ConfigError("channels and dilations: one dilation per conv, at least 2 convs")
        test = range(self.test_seed, self.test_seed + self.test_episodes)
        if set(test) & set(range(self.train_seed, self.train_seed + self.train_episodes)):
            raise ConfigError(f"test seeds {test.start}:{test.stop} overlap the training "
                              f"seeds; move --test-seed")
        if not (self.lr > 0 and 0 < self.thresh < 1):
            raise ConfigError(f"lr={self.lr}, thresh={self.thresh}: lr > 0, 0 < thresh < 1")

    def to_dict(self) -> dict[str, Any]:
        return {k: list(v) if isinstance(v, tuple) else v
                for k, v in dataclasses.asdict(self).items()}

    @property
    def data_identity(self) -> dict[str, Any]:
        """What the rendered files depend on (a resumed run must not mix two datasets)."""
        d = self.to_dict()
        return {k: d[k] for k in ("n", "width", "height", "steps", "min_pixels")}

    def seeds(self, split: str) -> list[int]:
        if split == "train":
            return list(range(self.train_seed, self.train_seed + self.train_episodes))
        return list(range(self.test_seed, self.test_seed + self.test_episodes))


# -- data ------------------------------------------------------------------------------------
def episode_states(cfg: DetectorConfig, seed: int) -> np.ndarray:
    """(len(steps), N, 2) positions: the sampled initial state and the expert's rollout."""
    from vgai_train.config import preset
    from vgai_world.core.expert import CentralizedController
    from vgai_world.core.rollout import rollout

    flock = preset("paper", "dagnn")[0].replace(n=cfg.n, steps=max(max(cfg.steps), 1))
    traj = rollout(flock, CentralizedController.from_config(flock), seed)
    return traj.positions[list(cfg.steps)]


def render_episode(cfg: DetectorConfig, env: str, seed: int, renderer: Any = None
                   ) -> dict[str, np.ndarray]:
    """One episode's arrays: images (S, N, H, 4W) uint8, boxes (M, 9) (BOXES_COLUMNS),
    positions (S, N, 2)."""
    from vgai_world.render.boxes import strip_boxes
    from vgai_world.render.renderer import RenderConfig, SwarmRenderer

    states = episode_states(cfg, seed)
    own = renderer is None
    r = renderer or SwarmRenderer(cfg.n, RenderConfig(width=cfg.width, height=cfg.height,
                                                      env=env))
    try:
        images, rows = [], []
        for s, pos in enumerate(states):
            images.append(r.render(pos))
            for i, lab in enumerate(r.labels(pos)):
                for k, b in enumerate(strip_boxes(lab, min_pixels=cfg.min_pixels)):
                    rows += [[s, i, k, *row] for row in b.tolist()]
    finally:
        if own:
            r.close()
    return {"images": np.stack(images), "positions": states,
            "boxes": np.array(rows, np.int32).reshape(-1, len(BOXES_COLUMNS))}


def _episode_path(data: Path, env: str, seed: int) -> Path:
    return data / env / f"ep{seed:06d}.npz"


def make_data(cfg: DetectorConfig, data: Path) -> None:
    """Render every missing episode file (train and test seeds, every env) under ``data``."""
    from vgai_train.progress import Progress
    from vgai_world.render.renderer import RenderConfig, SwarmRenderer

    data.mkdir(parents=True, exist_ok=True)
    ident = data / "identity.json"
    if ident.is_file() and json.loads(ident.read_text()) != cfg.data_identity:
        raise ConfigError(f"{data} holds renders of another config "
                          f"({ident.read_text().strip()}); use another --out")
    ident.write_text(json.dumps(cfg.data_identity))
    todo = [(env, s) for env in cfg.envs for s in cfg.seeds("train") + cfg.seeds("test")
            if not _episode_path(data, env, s).is_file()]
    by_env: dict[str, SwarmRenderer] = {}
    try:
        for env, seed in Progress(todo, "render detector data"):
            if env not in by_env:
                by_env[env] = SwarmRenderer(cfg.n, RenderConfig(width=cfg.width,
                                                                height=cfg.height, env=env))
            ep = render_episode(cfg, env, seed, by_env[env])
            path = _episode_path(data, env, seed)
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(".tmp.npz")
            np.savez_compressed(tmp, **ep)
            os.replace(tmp, path)
    finally:
        for r in by_env.values():
            r.close()
    log.info("detector data in %s: %d episode files rendered now", data, len(todo))


@dataclass
class Views:
    """Camera views of some episodes: images (V, H, W) uint8 and each view's true boxes
    (x0, y0, x1, y1), with the drone's distance from the camera, per view."""

    images: np.ndarray
    boxes: list[np.ndarray]
    distances: list[np.ndarray]


def load_views(cfg: DetectorConfig, data: Path, split: str, envs: tuple[str, ...] | None = None
               ) -> Views:
    """Every view of the ``split`` ('train' / 'test') episodes of ``envs`` (default all)."""
    imgs, boxes, dists = [], [], []
    w = cfg.width
    for env in envs or cfg.envs:
        for seed in cfg.seeds(split):
            path = _episode_path(data, env, seed)
            if not path.is_file():
                raise ConfigError(f"{path}: missing; run `vgai detector data` (or train, which "
                                  f"renders what is missing) with the same --out")
            with np.load(path) as z:
                im, bx, pos = z["images"], z["boxes"], z["positions"]
            s_, n, h, w4 = im.shape
            # (S, N, H, 4, W) -> views in (state, agent, view) order
            imgs.append(im.reshape(s_, n, h, 4, w).transpose(0, 1, 3, 2, 4).reshape(-1, h, w))
            key = (bx[:, 0] * n + bx[:, 1]) * 4 + bx[:, 2]
            order = np.argsort(key, kind="stable")
            bx, key = bx[order], key[order]
            starts = np.searchsorted(key, np.arange(s_ * n * 4 + 1))
            d = np.hypot(*(pos[bx[:, 0], bx[:, 3]] - pos[bx[:, 0], bx[:, 1]]).T)
            for v in range(s_ * n * 4):
                boxes.append(bx[starts[v]:starts[v + 1], 4:8].astype(np.float32))
                dists.append(d[starts[v]:starts[v + 1]])
    return Views(np.concatenate(imgs), boxes, dists)


# -- training --------------------------------------------------------------------------------
def targets(boxes: list[np.ndarray], grid: tuple[int, int]
            ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Per view, the cell holding each box's centre is positive: (B, h, w) objectness, (B, 4,
    h, w) regression targets [offset logit x, y as offsets in the cell, log w, log h / STRIDE]
    and (B, h, w) positive mask. Two boxes in one cell: the larger is the target."""
    from vgai_agent.models.detector import STRIDE

    gh, gw = grid
    obj = torch.zeros(len(boxes), gh, gw)
    reg = torch.zeros(len(boxes), 4, gh, gw)
    area = torch.zeros(len(boxes), gh, gw)
    for b, bx in enumerate(boxes):
        for x0, y0, x1, y1 in bx.tolist():
            cx, cy = (x0 + x1) / 2 / STRIDE, (y0 + y1) / 2 / STRIDE
            c, r = min(int(cx), gw - 1), min(int(cy), gh - 1)
            a = (x1 - x0) * (y1 - y0)
            if a <= area[b, r, c]:
                continue
            area[b, r, c] = a
            obj[b, r, c] = 1.0
            reg[b, :, r, c] = torch.tensor([cx - c, cy - r, np.log((x1 - x0) / STRIDE),
                                            np.log((y1 - y0) / STRIDE)])
    return obj, reg, obj > 0


def loss_fn(out: torch.Tensor, obj: torch.Tensor, reg: torch.Tensor, pos: torch.Tensor
            ) -> tuple[torch.Tensor, dict[str, float]]:
    """Focal objectness (gamma 2, alpha 0.25, per positive) + L1 box regression."""
    logit = out[:, 0]
    p = torch.sigmoid(logit)
    ce = torch.nn.functional.binary_cross_entropy_with_logits(logit, obj, reduction="none")
    pt = torch.where(obj > 0, p, 1 - p)
    alpha = torch.where(obj > 0, 0.25, 0.75)
    npos = pos.sum().clamp_min(1)
    l_obj = (alpha * (1 - pt) ** 2 * ce).sum() / npos
    offs = torch.sigmoid(out[:, 1:3])
    pred = torch.cat([offs, out[:, 3:5]], dim=1)
    l_box = ((pred - reg).abs().sum(dim=1) * pos).sum() / npos
    return l_obj + l_box, {"obj": float(l_obj.detach()), "box": float(l_box.detach())}


def train(cfg: DetectorConfig, out: Path, command: str = "") -> Path:
    """Render what is missing, train (resuming ``out/train_state.pt``) and write
    ``out/detector.pt`` (``command``, the command line, goes into its metadata for the card);
    returns its path."""
    from vgai_agent.models.detector import STRIDE, BoxDetector
    from vgai_train.progress import Progress

    out.mkdir(parents=True, exist_ok=True)
    conf_path = out / "config.json"
    if conf_path.is_file():
        old = json.loads(conf_path.read_text())
        runtime = ("threads", "log_every", "updates")  # more updates: train on
        diff = sorted(k for k in set(old) | set(cfg.to_dict()) if k not in runtime
                      and old.get(k) != cfg.to_dict().get(k))
        if diff:
            raise ConfigError(f"{out} was trained with another config (differs in "
                              f"{', '.join(diff)}); use another --out or the same flags")
    conf_path.write_text(json.dumps(cfg.to_dict(), indent=1))
    make_data(cfg, out / "data")
    views = load_views(cfg, out / "data", "train")
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    net = BoxDetector(cfg.channels, cfg.dilations)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
    rng = np.random.default_rng([cfg.seed, 0xDE7])
    done, wall0, curve = 0, 0.0, []
    state_path = out / "train_state.pt"
    if state_path.is_file():
        st = torch.load(state_path, map_location="cpu", weights_only=False)
        net.load_state_dict(st["model"])
        opt.load_state_dict(st["opt"])
        rng.bit_generator.state = st["rng"]
        done, wall0, curve = st["done"], st["wall_s"], st["curve"]
        log.info("resuming %s at update %d", out, done)
    grid = (cfg.height // STRIDE, cfg.width // STRIDE)
    t0 = time.monotonic()
    bar = Progress(range(done, cfg.updates), "train detector", total=cfg.updates - done)
    acc: list[dict[str, float]] = []
    for u in bar:
        idx = rng.integers(0, len(views.images), cfg.batch)
        obj, reg, pos = targets([views.boxes[i] for i in idx], grid)
        pred = net(torch.from_numpy(views.images[idx]))
        loss, parts = loss_fn(pred, obj, reg, pos)
        opt.zero_grad()
        loss.backward()
        opt.step()
        acc.append(parts)
        if (u + 1) % cfg.log_every == 0 or u + 1 == cfg.updates:
            row = {"update": u + 1, "wall_s": round(wall0 + time.monotonic() - t0, 1),
                   **{k: round(float(np.mean([a[k] for a in acc])), 5) for k in acc[0]}}
            acc = []
            curve.append(row)
            bar.set_note(f"obj {row['obj']:.3f} box {row['box']:.3f}")
            tmp = state_path.with_suffix(".tmp")
            torch.save({"model": net.state_dict(), "opt": opt.state_dict(),
                        "rng": rng.bit_generator.state, "done": u + 1,
                        "wall_s": row["wall_s"], "curve": curve}, tmp)
            os.replace(tmp, state_path)
    with (out / "curve.csv").open("w") as f:
        keys = list(curve[0]) if curve else ["update"]
        f.write(",".join(keys) + "\n")
        f.writelines(",".join(str(r[k]) for k in keys) + "\n" for r in curve)
    meta = {"width": cfg.width, "height": cfg.height, "thresh": cfg.thresh,
            "channels": list(cfg.channels), "dilations": list(cfg.dilations),
            "updates": cfg.updates, "wall_s": curve[-1]["wall_s"] if curve else 0.0,
            "config": cfg.to_dict(), "command": command}
    path = out / "detector.pt"
    torch.save({"state_dict": net.state_dict(), "meta": meta}, path)
    return path


# -- evaluation ------------------------------------------------------------------------------
DISTANCE_BINS = (1.5, 3.0, np.inf)
"""Recall is also reported for true boxes of drones within 1.5 m (the link radius), between
1.5 and 3 m, and beyond."""


def evaluate(cfg: DetectorConfig, data: Path, weights: Path, ap_thresh: float = 0.05
             ) -> dict[str, dict[str, Any]]:
    """Per environment: AP at IoU 0.5 over detections with objectness >= ``ap_thresh``, and
    precision / recall at the deployed threshold, recall by distance."""
    from vgai_agent.models.detector import decode, load_detector
    from vgai_world.render.boxes import average_precision, match

    net, meta = load_detector(weights)
    thresh = float(meta["thresh"])
    res: dict[str, dict[str, Any]] = {}
    for env in cfg.envs:
        views = load_views(cfg, data, "test", (env,))
        scores, hits, n_truth = [], [], 0
        tp = fp = 0
        bins = np.zeros((len(DISTANCE_BINS), 2))  # (found, total) per distance bin
        with torch.no_grad():
            for a in range(0, len(views.images), 256):
                out = net(torch.from_numpy(views.images[a:a + 256]))
                boxes, conf = decode(out, ap_thresh)
                for j in range(len(out)):
                    keep = conf[j] > 0
                    c = conf[j][keep].numpy()
                    b = boxes[j][keep].numpy()
                    xyxy = np.stack([b[:, 0] - b[:, 2] / 2, b[:, 1] - b[:, 3] / 2,
                                     b[:, 0] + b[:, 2] / 2, b[:, 1] + b[:, 3] / 2], 1)
                    truth, dist = views.boxes[a + j], views.distances[a + j]
                    n_truth += len(truth)
                    h = match(xyxy, c, truth)
                    scores.append(c)
                    hits.append(h)
                    dep = c >= thresh
                    hd = match(xyxy[dep], c[dep], truth)
                    tp += int(hd.sum())
                    fp += int((~hd).sum())
                    found = _found(xyxy[dep], c[dep], truth)
                    which = np.searchsorted(DISTANCE_BINS, dist)
                    np.add.at(bins, (which, 0), found)
                    np.add.at(bins, (which, 1), 1)
        ap = average_precision(np.concatenate(scores), np.concatenate(hits), n_truth)
        res[env] = {"ap50": round(ap["ap"], 4), "max_recall": round(ap["max_recall"], 4),
                    "precision": round(tp / max(tp + fp, 1), 4),
                    "recall": round(tp / max(n_truth, 1), 4), "thresh": thresh,
                    "true_boxes": n_truth, "views": len(views.images),
                    "recall_by_distance": {
                        label: round(f / t, 4) if t else None
                        for label, (f, t) in zip(_bin_labels(), bins, strict=True)}}
    return res


def _bin_labels() -> list[str]:
    """'<= 1.5 m', '1.5-3 m', '> 3 m' for DISTANCE_BINS."""
    edges = [0.0, *DISTANCE_BINS]
    return [f"<= {b:g} m" if a == 0 else f"> {a:g} m" if not np.isfinite(b) else
            f"{a:g}-{b:g} m" for a, b in zip(edges[:-1], edges[1:], strict=True)]


def _found(pred: np.ndarray, scores: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Per true box, whether the greedy matching at IoU 0.5 claimed it."""
    from vgai_world.render.boxes import iou

    found = np.zeros(len(truth), bool)
    if not len(pred) or not len(truth):
        return found
    ious = iou(pred, truth)
    for p in np.argsort(-scores, kind="stable"):
        cand = np.where(found, -1.0, ious[p])
        t = int(np.argmax(cand))
        if cand[t] >= 0.5:
            found[t] = True
    return found


def format_eval(res: dict[str, dict[str, Any]]) -> str:
    """The evaluation as a Markdown table."""
    bins = list(next(iter(res.values()))["recall_by_distance"])
    lines = ["| env | AP@0.5 | precision | recall | " + " | ".join(f"recall {b}" for b in bins)
             + " | true boxes (views) |",
             "|---|---|---|---|" + "---|" * len(bins) + "---|"]
    for env, r in res.items():
        rb = [f"{v:.2f}" if v is not None else "—" for v in r["recall_by_distance"].values()]
        lines.append(f"| {env} | {r['ap50']:.3f} | {r['precision']:.3f} | {r['recall']:.3f} | "
                     + " | ".join(rb) + f" | {r['true_boxes']} ({r['views']}) |")
    return "\n".join(lines)


def ship(run: Path, zoo: Path | None = None) -> Path:
    """Copy ``run/detector.pt`` into ``<zoo>/detector/`` with its held-out scores as
    ``card.json`` and ``README.md`` (data, command, wall time)."""
    import platform
    import shutil

    from vgai_agent.models.detector import DETECTOR_FILE, load_detector
    from vgai_agent.zoo import zoo_dir

    weights = run / "detector.pt"
    _, meta = load_detector(weights)
    cfg = DetectorConfig(**meta["config"])
    command = meta.get("command") or f"vgai detector train --out {run}"
    scores = evaluate(cfg, run / "data", weights)
    dest = (zoo or zoo_dir()) / "detector"
    dest.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(weights, dest / DETECTOR_FILE)
    card = {"name": "detector", "command": command, "config": cfg.to_dict(),
            "wall_s": meta["wall_s"], "machine": f"{platform.machine()}, "
            f"{os.cpu_count()} CPUs, torch {torch.__version__}",
            "data": {"train_seeds": [cfg.seeds("train")[0], cfg.seeds("train")[-1] + 1],
                     "test_seeds": [cfg.seeds("test")[0], cfg.seeds("test")[-1] + 1],
                     "steps": list(cfg.steps), "envs": list(cfg.envs), "n": cfg.n,
                     "views_per_env": {"train": len(cfg.seeds("train")) * len(cfg.steps)
                                       * cfg.n * 4,
                                       "test": len(cfg.seeds("test")) * len(cfg.steps)
                                       * cfg.n * 4}},
            "eval": scores}
    (dest / "card.json").write_text(json.dumps(card, indent=1))
    (dest / "README.md").write_text(
        f"# detector: the drone detector of the `--cnn detector` front-end\n\n"
        f"A {len(cfg.channels)}-conv single-stage detector (CenterNet-style, stride 2) on one "
        f"gray {cfg.height} x {cfg.width} camera view, trained on MuJoCo segmentation renders "
        f"(docs/RENDERING.md, \"The drone detector\"). Frozen; not a controller.\n\n"
        f"```bash\n{command}\n```\n\n"
        f"Data: N = {cfg.n} flock states, expert rollouts of seeds "
        f"{card['data']['train_seeds'][0]}:{card['data']['train_seeds'][1]} at steps "
        f"{', '.join(map(str, cfg.steps))}, every drone's four views, in "
        f"{', '.join(cfg.envs)}; boxes of drones with >= {cfg.min_pixels} visible pixels. "
        f"{cfg.updates} Adam updates of {cfg.batch} views, lr {cfg.lr}, seed {cfg.seed}, "
        f"{cfg.threads} thread(s): {meta['wall_s'] / 60:.1f} min on {card['machine']} "
        f"(shared with other jobs).\n\n"
        f"Held-out seeds {card['data']['test_seeds'][0]}:{card['data']['test_seeds'][1]} "
        f"(threshold {meta['thresh']} for precision / recall):\n\n{format_eval(scores)}\n")
    return dest


__all__ = ["BOXES_COLUMNS", "DetectorConfig", "Views", "episode_states", "evaluate",
           "format_eval", "load_views", "make_data", "render_episode", "ship", "targets",
           "train"]
