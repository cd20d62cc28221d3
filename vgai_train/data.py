"""Imitation data: expert rollouts and DAgger rounds (Section VI-A), stored one file per episode.

Round 0 rolls the centralized expert out for ``n_expert`` episodes; round r >= 1 rolls out the
mixed policy u = beta * expert + (1 - beta) * learner (each saturated) for ``n_dagger`` more.
Every step stores the visited state, the delivered graph, the expert's label on that state
(the centralized action, saturated at +-30) and, for VGAI, the agents' camera strips.

Files: ``DIR/data/round{r}/ep{seed:06d}.npz`` (compressed), written atomically, so an interrupted
generation resumes by skipping the episodes already on disk, and a rendered strip is never
rendered twice (DAgger rounds and re-runs read it back).

On Ray (``generate_round(..., cluster=...)``, ``vgai train --workers N``): one task per missing
episode (``episode_task``). A worker rolls the episode out and writes its file itself, so the
strips go from the worker to the data folder and never through the driver or the object store
(on several nodes, ``--out`` must be on a shared file system, as for ``--ddp``); a task
returns only the path. A DAgger round's learner (its policy module) is put in the object store
once per round (``run_tasks(shared=...)``), each worker unpickles it once. An episode depends
on its seed, the round's weights and the configs only, and is written under its seed's name,
so the files, and the dataset stacked from them in seed order, are those of the serial loop
bit for bit whatever order the tasks complete in (tests/train/test_cluster_data.py).
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from vgai_train import episode_cache
from vgai_train.cluster import Cluster, run_tasks, worker_memo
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
    # per-process name: a retried task (its first worker killed mid-write) or a straggling
    # duplicate never writes into another's half-written file
    tmp = path.with_suffix(f".{os.getpid()}.tmp.npz")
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


def episode_path(data_dir: Path, rnd: int, seed: int) -> Path:
    return Path(data_dir) / f"round{rnd}" / f"ep{seed:06d}.npz"


def generate_round(data_dir: Path, cfg: FlockConfig, seeds: list[int], rnd: int,
                   learner: Controller | None, beta: float, images: ImageSource | None,
                   keep_images: bool, cluster: Cluster | None = None,
                   render: dict[str, Any] | None = None, threads: int | None = None
                   ) -> list[Path]:
    """Collect the round's episodes not on disk yet; returns all of the round's files.

    With an enabled ``cluster``, one Ray task per missing episode (module docstring):
    ``render`` (the run's resolved RenderConfig fields, None without images) and ``threads``
    (torch's intra-op threads, as the serial loop runs with) let a worker build the same image
    source and learner; ``learner`` must then be a ``LearnedController`` (or None)."""
    paths = [episode_path(data_dir, rnd, s) for s in seeds]
    shared = _shared_store(cfg, rnd, learner, render, keep_images)
    if shared is not None and (got := episode_cache.fetch(*shared, seeds, paths)):
        log.info("round %d: %d expert episodes from the episode store %s", rnd, got, shared[0])
    todo = [(s, p) for s, p in zip(seeds, paths, strict=True) if not p.exists()]
    if todo:
        who = "expert" if learner is None else f"DAgger beta={beta}"
        log.info("round %d: collecting %d/%d episodes (%s)", rnd, len(todo), len(seeds), who)
        if cluster is not None and cluster.enabled:
            spec = EpisodeSpec(str(data_dir), cfg.to_dict(), rnd, beta, render, keep_images,
                               threads, None if learner is None else learner.arch,
                               None if learner is None else learner.meta)
            policy = None if learner is None else learner.policy
            run_tasks(episode_task, [(spec, s) for s, _ in todo], cluster,
                      f"round {rnd} ({who})", shared=policy)
        else:
            for s, p in Progress(todo, f"round {rnd} ({who})"):
                save_episode(p, collect_episode(cfg, s, learner, beta, images, keep_images, rnd))
        # what a writer killed mid-file left (its task was retried, or this rerun redid it)
        for stale in paths[0].parent.glob("*.tmp.npz"):
            stale.unlink(missing_ok=True)
    if shared is not None:  # also a run's episodes from before the store was set
        episode_cache.store(*shared, seeds, paths)
    return paths


def _shared_store(cfg: FlockConfig, rnd: int, learner: Controller | None,
                  render: dict[str, Any] | None, keep_images: bool) -> tuple[Path, str] | None:
    """(store, key) where the round's episodes may come from and go to the shared expert
    episode store (``episode_cache``): round 0 of the expert, the store set, and, with images, the
    render fields known (a caller's own image source without them is not keyed)."""
    root = episode_cache.cache_root()
    if root is None or rnd != 0 or learner is not None or (keep_images and render is None):
        return None
    return root, episode_cache.cache_key(cfg, render, keep_images)


@dataclass(frozen=True)
class EpisodeSpec:
    """What a worker needs to collect a round's episodes like the serial loop: the data
    folder, the flock config, the round, beta, the resolved render fields (None: no images),
    torch's thread count, and for a DAgger round the learner's architecture and run meta
    (its weights come as the call's shared object). Small and picklable."""

    data_dir: str
    cfg: dict[str, Any]
    rnd: int
    beta: float
    render: dict[str, Any] | None
    keep_images: bool
    threads: int | None
    arch: str | None = None
    meta: dict[str, Any] | None = None

    def key(self) -> str:
        """What a worker's image source depends on (it keeps one across rounds)."""
        return json.dumps([self.cfg, self.render], sort_keys=True)


_WORKER: dict[str, Any] = {}
"""A worker's image source, built for the last (flock, render) it served (its later episodes
and rounds reuse it, as the serial loop reuses the run's)."""


def episode_task(job: tuple[EpisodeSpec, int], policy: Any) -> str:
    """One episode of a round, collected and written to its file (a Ray task of
    ``generate_round``); returns the path. ``policy``: the round's learner weights (a
    ``FlockPolicy``, shared by every task of the round), None for the expert round."""
    from vgai_train.evaluate import torch_threads

    spec, seed = job
    cfg = FlockConfig.from_dict(spec.cfg)
    images = None
    if spec.render is not None:
        if _WORKER.get("key") != spec.key():
            old = _WORKER.pop("images", None)
            if old is not None and hasattr(old, "close"):
                old.close()
            from vgai_train.checkpoint import render_config
            from vgai_world.render.renderer import make_image_source

            _WORKER.update(key=spec.key(),
                           images=make_image_source(cfg, render_config(spec.render)))
        images = _WORKER["images"]
    learner = None
    if policy is not None:
        from vgai_agent.learned import LearnedController

        # one controller per worker and round, as the serial loop has one per round (the
        # key holds the policy itself: a module compares by identity)
        learner = worker_memo("episode_learner", (policy, spec.arch, spec.key()),
                              lambda: LearnedController(policy, spec.arch, cfg.gso, cfg.ts,
                                                        spec.meta, cfg.u_gain, cfg.u_limit))
    path = episode_path(Path(spec.data_dir), spec.rnd, seed)
    with torch_threads(spec.threads):
        save_episode(path, collect_episode(cfg, seed, learner, spec.beta, images,
                                           spec.keep_images, spec.rnd))
    return str(path)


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
    (privileged training targets, TrainConfig.aux_state).

    Each episode is written into tensors allocated once for all of them, so the peak memory is
    the dataset plus one episode (stacking a list of them needed twice the dataset: 80
    episodes of 72 x 128 strips are 15 GB)."""
    if not paths:
        raise ValueError("no episodes to build a dataset from")
    out: dict[str, torch.Tensor] = {}
    for i, p in enumerate(paths):
        ep = loader(p)
        t_len = ep.expert.shape[0]
        f = None
        if not vision or with_state:
            f = torch.from_numpy(np.stack([
                relative_features(ep.positions[t], ep.velocities[t], ep.adj[t])
                for t in range(t_len)])).float()
        if vision and ep.images is None:
            raise ValueError(f"{p} has no images: it was generated for a perfect-state run")
        parts = {"obs": torch.from_numpy(ep.images) if vision else f,
                 "gso": torch.from_numpy(np.stack([shift_operator(a, gso)
                                                   for a in ep.adj])).float(),
                 "expert": torch.from_numpy(ep.expert).float()}
        if vision and with_state:
            parts["state"] = f
        for name, x in parts.items():
            if name not in out:
                out[name] = x.new_empty((len(paths), *x.shape))
            elif x.shape != out[name].shape[1:]:
                raise ValueError(f"{p}: its {name} has shape {tuple(x.shape)}, {paths[0]}'s "
                                 f"{tuple(out[name].shape[1:])}: the episodes of one dataset "
                                 f"need the same N, T and image size")
            out[name][i] = x
    return Dataset(out["obs"], out["gso"], out["expert"], out.get("state"))
