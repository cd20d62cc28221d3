"""Imitation data: expert rollouts and DAgger rounds (Section VI-A), stored one file per episode.

Round 0 rolls the centralized expert out for ``n_expert`` episodes; round r >= 1 rolls out the
mixed policy u = beta * expert + (1 - beta) * learner (each saturated) for ``n_dagger`` more.
Every step stores the visited state, the delivered graph, the expert's label on that state
(the centralized action, saturated at +-30) and, for VGAI, the agents' camera strips.

Files: ``DIR/data/round{r}/ep{seed:06d}.npz`` (compressed), written atomically, so an interrupted
generation resumes by skipping the episodes already on disk, and a rendered strip is never
rendered twice (DAgger rounds and re-runs read it back).
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from vgai_train.progress import Progress
from vgai_world.core.config import FlockConfig
from vgai_world.core.constants import U_MAX
from vgai_world.core.controller import Controller, StepInput
from vgai_world.core.dynamics import saturate
from vgai_world.core.expert import CentralizedController, centralized_action, relative_features
from vgai_world.core.graph import shift_operator
from vgai_world.core.rollout import ImageSource, rollout

log = logging.getLogger(__name__)


def mixed_action(u_expert: np.ndarray, u_learner: np.ndarray, beta: float,
                 limit: float = U_MAX) -> np.ndarray:
    """DAgger's mixed policy: beta * expert + (1 - beta) * learner, each saturated first (at
    the command limit ``limit``, ``FlockConfig.u_limit``)."""
    return beta * saturate(u_expert, limit) + (1.0 - beta) * saturate(u_learner, limit)


@dataclass
class Episode:
    """One stored trajectory with expert labels."""

    positions: np.ndarray  # (T+1, N, 2)
    velocities: np.ndarray  # (T+1, N, 2)
    adj: np.ndarray  # (T, N, N) delivered links
    expert: np.ndarray  # (T, N, 2) saturated centralized action on the visited state
    applied: np.ndarray  # (T, N, 2) the action actually applied
    images: np.ndarray | None  # (T, N, H, W[, 3]) uint8
    seed: int
    round: int
    beta: float


def collect_episode(cfg: FlockConfig, seed: int, learner: Controller | None = None,
                    beta: float = 1.0, images: ImageSource | None = None,
                    keep_images: bool = False, rnd: int = 0) -> Episode:
    """Roll out the expert (learner None) or the DAgger mixture, recording expert labels."""
    labels: list[np.ndarray] = []

    def hook(t: int, step: StepInput, u: np.ndarray) -> np.ndarray:
        ue = centralized_action(step.positions, step.velocities, cfg.cutoff, cfg.potential_kind,
                                cfg.grad_scale)
        labels.append(saturate(ue, cfg.u_limit))
        return ue if learner is None else mixed_action(ue, u, beta, cfg.u_limit)

    ctrl = learner if learner is not None else CentralizedController.from_config(cfg)
    traj = rollout(cfg, ctrl, seed, images=images, keep_images=keep_images, action_hook=hook)
    return Episode(traj.positions, traj.velocities, traj.adj, np.stack(labels).astype(np.float32),
                   traj.actions, traj.images, seed, rnd, 1.0 if learner is None else beta)


def save_episode(path: Path, ep: Episode) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = dict(positions=ep.positions, velocities=ep.velocities,
                  adj=np.packbits(ep.adj, axis=-1), expert=ep.expert, applied=ep.applied,
                  meta=np.array(json.dumps({"seed": ep.seed, "round": ep.round,
                                            "beta": ep.beta})))
    if ep.images is not None:
        arrays["images"] = ep.images
    tmp = path.with_suffix(".tmp.npz")
    # compressed: camera strips are mostly sky and ground (46 MB -> 4.6 MB per N = 50 episode
    # at 36 x 64, 2.5 s to write once, 0.8 s to read), so DAgger rounds and re-runs keep every
    # rendered strip on disk instead of re-rendering it
    np.savez_compressed(tmp, **arrays)
    os.replace(tmp, path)


def load_episode(path: Path) -> Episode:
    with np.load(path) as z:
        meta = json.loads(str(z["meta"]))
        n = z["positions"].shape[1]
        return Episode(z["positions"], z["velocities"],
                       np.unpackbits(z["adj"], axis=-1, count=n).astype(bool), z["expert"],
                       z["applied"], z["images"] if "images" in z.files else None,
                       meta["seed"], meta["round"], meta["beta"])


def round_seeds(data_seed: int, n_expert: int, n_dagger: int, rnd: int) -> list[int]:
    """Episode seeds of round ``rnd``: consecutive from data_seed, never reused across rounds."""
    if rnd == 0:
        return list(range(data_seed, data_seed + n_expert))
    start = data_seed + n_expert + (rnd - 1) * n_dagger
    return list(range(start, start + n_dagger))


def generate_round(data_dir: Path, cfg: FlockConfig, seeds: list[int], rnd: int,
                   learner: Controller | None, beta: float, images: ImageSource | None,
                   keep_images: bool) -> list[Path]:
    """Collect the round's episodes not on disk yet; returns all of the round's files."""
    paths = [data_dir / f"round{rnd}" / f"ep{s:06d}.npz" for s in seeds]
    todo = [(s, p) for s, p in zip(seeds, paths, strict=True) if not p.exists()]
    if todo:
        who = "expert" if learner is None else f"DAgger beta={beta}"
        log.info("round %d: collecting %d/%d episodes (%s)", rnd, len(todo), len(seeds), who)
        for s, p in Progress(todo, f"round {rnd} ({who})"):
            save_episode(p, collect_episode(cfg, s, learner, beta, images, keep_images, rnd))
    return paths


@dataclass
class Dataset:
    """Training tensors of E episodes with the same N and T."""

    obs: torch.Tensor  # (E, T, N, 6) float32 features, or (E, T, N, H, W[, 3]) uint8 images
    gso: torch.Tensor  # (E, T, N, N) float32 S(t)
    expert: torch.Tensor  # (E, T, N, 2) float32 labels
    state: torch.Tensor | None = None  # (E, T, N, 6) perfect-state features (vision + aux)

    @property
    def episodes(self) -> int:
        return self.obs.shape[0]

    @property
    def steps(self) -> int:
        return self.obs.shape[1]


def build_dataset(paths: list[Path], gso: str, vision: bool,
                  loader: Callable[[Path], Episode] = load_episode,
                  with_state: bool = False) -> Dataset:
    """Stack episodes; ``with_state`` also keeps the perfect-state features of a vision run
    (privileged training targets, TrainConfig.aux_state)."""
    obs, ss, us, st = [], [], [], []
    for p in paths:
        ep = loader(p)
        t_len = ep.expert.shape[0]
        f = None
        if not vision or with_state:
            f = torch.from_numpy(np.stack([
                relative_features(ep.positions[t], ep.velocities[t], ep.adj[t])
                for t in range(t_len)])).float()
            st.append(f)
        if vision:
            if ep.images is None:
                raise ValueError(f"{p} has no images: it was generated for a perfect-state run")
            obs.append(torch.from_numpy(ep.images))
        else:
            obs.append(f)
        ss.append(torch.from_numpy(np.stack([shift_operator(a, gso) for a in ep.adj])).float())
        us.append(torch.from_numpy(ep.expert).float())
    return Dataset(torch.stack(obs), torch.stack(ss), torch.stack(us),
                   torch.stack(st) if vision and with_state else None)
