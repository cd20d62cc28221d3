"""The training loop: DAgger phases of L1 imitation (eq. 13) with Adam, resumable.

Phase 0 trains on the expert episodes; phase r >= 1 first collects round r with the current
learner mixed with the expert (beta), then trains on the union of all rounds (warm start).
Each update draws ``batch`` windows of consecutive steps (all N agents, their S(t) and images)
and back-propagates through the CNN and the GNN jointly (K-step BPTT for the GRNN). A window's
loss counts only the steps whose K-tap history lies inside it (all of them when it starts at
t = 0, where there is no history), so the truncated batched form equals the deployed one.

Output directory: config.json, data/, train_state.pt (latest, for resuming), phase{r}.pt,
model.pt (final weights), register_bounds.json (the range of its messages on its training
seeds, ``vgai_train.bounds``), curve.csv, curve.png, summary.json.
"""

from __future__ import annotations

import csv
import json
import logging
import signal
import threading
import time
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from vgai_agent.learned import LearnedController
from vgai_agent.models.gnn import DAGNN, delayed_aggregation
from vgai_agent.models.policy import FlockPolicy, build_policy, cpu_flags, stack_window
from vgai_train import ddp
from vgai_train.augment import augment_strips, parse_kinds
from vgai_train.bounds import write_bounds
from vgai_train.cluster import Cluster, ray_runtime
from vgai_train.config import TrainConfig
from vgai_train.data import Dataset, build_dataset, episode_path, generate_round, round_seeds
from vgai_train.plotting import line_plot
from vgai_world.core.config import ConfigError, FlockConfig

log = logging.getLogger(__name__)

EVAL_SEED0 = 1000
"""First held-out evaluation seed; training episodes must stay below it."""
VALIDATION_SEEDS = range(900, 920)
"""Held-out seeds for choices (recipe, which training seed ships, early stops): disjoint from
the training episodes (0..data_seed + trajectories) and the test seeds 1000:1020, which only
report."""


def image_source(flock: FlockConfig, render: dict[str, Any] | None):
    if render is None:
        return None
    from vgai_train.checkpoint import render_config
    from vgai_world.render.renderer import make_image_source

    return make_image_source(flock, render_config(render))


def resolve_render(render: dict[str, Any] | None) -> dict[str, Any]:
    """Full RenderConfig fields (defaults filled in) for config.json."""
    import dataclasses

    from vgai_world.render.renderer import RenderConfig

    return dataclasses.asdict(RenderConfig(**(render or {})))


def cpu_has_bf16() -> bool:
    """Native bf16 matrix units (AMX or AVX-512 BF16) on this CPU."""
    return bool({"amx_bf16", "avx512_bf16"} & cpu_flags())


def resolve_precision(precision: str) -> str:
    if precision == "auto":
        return "bf16" if cpu_has_bf16() else "fp32"
    return precision


def window_batch(policy: FlockPolicy, data: Dataset, idx: torch.Tensor, t0: torch.Tensor,
                 win: int, taps: int
                 ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """The batch's windows: (observations (B, W, N, ...), S(t) (B, W, N, N), labels in units
    of action_scale (B, W, N, 2), the counted steps (B, W): those whose ``taps``-tap history
    lies inside the window, or all of a window that starts at t = 0)."""
    sl = [torch.arange(int(a), int(a) + win) for a in t0]
    obs = torch.stack([stack_window(data.obs[e], s, policy.frames)
                       for e, s in zip(idx, sl, strict=True)])
    gso = torch.stack([data.gso[e, s] for e, s in zip(idx, sl, strict=True)])
    tgt = torch.stack([data.expert[e, s] for e, s in zip(idx, sl, strict=True)])
    return obs, gso, tgt / policy.action_scale, window_mask(t0, win, taps)


def window_mask(t0: torch.Tensor, win: int, taps: int) -> torch.Tensor:
    """(B, W) the counted steps of windows starting at ``t0``: those whose ``taps``-tap
    history lies inside the window, or all of a window that starts at t = 0."""
    return (torch.arange(win)[None, :] >= taps - 1) | (t0[:, None] == 0)


def window_loss(policy: FlockPolicy, data: Dataset, idx: torch.Tensor, t0: torch.Tensor,
                win: int, train: TrainConfig, gen: torch.Generator,
                aux_scale: torch.Tensor | None = None, denom: float | None = None
                ) -> torch.Tensor:
    """Mean L1 error (units of action_scale) over the counted steps of the batch's windows,
    plus ``train.aux_state`` times the privileged feature loss when ``aux_scale`` is given.
    ``denom``: divide the error sum by it instead of taking the mean (a data-parallel shard of
    a larger batch: ``ddp``)."""
    k = train.taps
    obs, gso, tgt, mask = window_batch(policy, data, idx, t0, win, k)
    if train.augment and policy.vision:
        obs = augment_strips(obs, parse_kinds(train.augment), train.augment_p, gen,
                             noise_max=train.augment_noise)
    x = policy.features(obs)  # (B, W, N, F)
    aux = x.new_zeros(())
    if aux_scale is not None:
        sl = [torch.arange(int(a), int(a) + win) for a in t0]
        state = torch.stack([data.state[e, s] for e, s in zip(idx, sl, strict=True)])
        aux = (x[..., : state.shape[-1]] - state / aux_scale).abs().mean()
    if isinstance(policy.gnn, DAGNN):
        z = delayed_aggregation(x, gso, k).flatten(-2)  # (B, W, N, KF)
        z, tgt = z[mask].flatten(0, 1), tgt[mask].flatten(0, 1)
        if train.max_rows and len(z) > train.max_rows:
            pick = torch.randperm(len(z), generator=gen)[: train.max_rows]
            z, tgt = z[pick], tgt[pick]
        pred = policy.gnn.net(z)
    else:
        pred = policy.gnn.forward_seq(x, gso, train.tbptt or k)[mask]
        tgt = tgt[mask]
    err = (pred - tgt).abs()
    return (err.mean() if denom is None else err.sum() / denom) + train.aux_state * aux


class WindowLoss(torch.nn.Module):
    """``window_loss`` as a module's forward, for DistributedDataParallel to wrap (its
    parameters are the policy's)."""

    def __init__(self, policy: FlockPolicy) -> None:
        super().__init__()
        self.policy = policy

    def forward(self, *args: Any, **kwargs: Any) -> torch.Tensor:
        return window_loss(self.policy, *args, **kwargs)


def load_gnn(policy: FlockPolicy, weights: Path) -> torch.Tensor:
    """Start ``policy``'s GNN from a perfect-state run's weights; returns that run's feature
    scales (its StateFrontEnd.scale), the units the privileged targets are given in."""
    if not weights.is_file():
        raise ConfigError(f"init_gnn={weights}: no such weights file (e.g. the model.pt of a "
                          f"finished dagnn or grnn run)")
    state = torch.load(weights, map_location="cpu", weights_only=True)
    if "frontend.scale" not in state:
        raise ConfigError(f"init_gnn={weights}: not a perfect-state (dagnn / grnn) model")
    gnn = {k.removeprefix("gnn."): v for k, v in state.items() if k.startswith("gnn.")}
    try:
        policy.gnn.load_state_dict(gnn)
    except RuntimeError as e:
        raise ConfigError(f"init_gnn={weights}: its GNN does not fit this run's (same GNN "
                          f"kind, --taps, --mlp / --hidden / --readout and --features 6 "
                          f"needed): {e}") from None
    log.info("GNN initialised from %s", weights)
    return state["frontend.scale"].float()


def load_policy(policy: FlockPolicy, weights: Path) -> None:
    """Start all of ``policy`` from a trained policy's weights file (``init_policy``), cast to
    the policy's dtypes (shipped weights are stored in fp16)."""
    if not weights.is_file():
        raise ConfigError(f"init_policy={weights}: no such weights file (e.g. "
                          f"checkpoints/dagnn-disk/model.pt)")
    state = torch.load(weights, map_location="cpu", weights_only=True)
    own = policy.state_dict()
    try:
        policy.load_state_dict({k: v.to(own[k].dtype) if k in own else v
                                for k, v in state.items()})
    except RuntimeError as e:
        raise ConfigError(f"init_policy={weights}: does not fit this run's policy (same "
                          f"--arch, --taps, --features, --mlp / --hidden / --readout needed): "
                          f"{e}") from None
    log.info("policy initialised from %s", weights)


FRONT_END = ("frontend.", "feature_norm.")
"""state_dict prefixes of a vision policy's CNN part (what init_cnn copies)."""


def load_frontend(policy: FlockPolicy, weights: Path) -> None:
    """Start ``policy``'s CNN (and feature norm) from another vision run's weights file."""
    if not policy.vision:
        raise ConfigError("init_cnn is for the vision architectures")
    if not weights.is_file():
        raise ConfigError(f"init_cnn={weights}: no such weights file (e.g. runs/vgai_grnn/"
                          f"phase0.pt of a finished vision run)")
    state = torch.load(weights, map_location="cpu", weights_only=True)
    parts = {k: v for k, v in state.items() if k.startswith(FRONT_END)}
    if not parts:
        raise ConfigError(f"init_cnn={weights}: holds no CNN front-end weights")
    try:
        missing = policy.load_state_dict(parts, strict=False).missing_keys
    except RuntimeError as e:
        raise ConfigError(f"init_cnn={weights}: its CNN does not fit this run's (same --cnn, "
                          f"--features, --frames, image size and --feature-norm needed): {e}"
                          ) from None
    if any(k.startswith(FRONT_END) for k in missing):
        raise ConfigError(f"init_cnn={weights}: CNN weights incomplete ({missing})")
    log.info("CNN front-end initialised from %s", weights)


def sample_windows(gen: torch.Generator, batch: int, episodes: int, steps: int, win: int,
                   early_frac: float = 0.0) -> tuple[torch.Tensor, torch.Tensor]:
    """(episode, first step) of ``batch`` windows: starts uniform over the episode, except a
    fraction ``early_frac`` drawn from the first ``win`` steps (TrainConfig.early_frac)."""
    idx = torch.randint(episodes, (batch,), generator=gen)
    t0 = torch.randint(steps - win + 1, (batch,), generator=gen)
    if early_frac:
        early = torch.rand(batch, generator=gen) < early_frac
        t0 = torch.where(early, torch.randint(min(win, steps - win + 1), (batch,),
                                              generator=gen), t0)
    return idx, t0


def feature_spread(policy: FlockPolicy, data: Dataset, t: int = 1) -> float:
    """How far apart the team's CNN features are at step ``t`` of the first episode: mean
    distance of x_i(t) from the team mean over mean |x_i(t)|. Near 0 means the CNN has collapsed
    to a constant and the GNN can only learn the labels' median (RESULTS.md)."""
    with torch.no_grad():
        x = policy.features(stack_window(data.obs[0], torch.tensor([t]), policy.frames)[0])
    return float((x - x.mean(0)).norm(dim=1).mean() / x.norm(dim=1).mean().clamp_min(1e-12))


RUNTIME_ONLY = ("threads", "eval_seeds", "log_every", "precision")
"""Train fields a resumed run may change: they do not define the model or its data."""


def _identity(meta: dict[str, Any]) -> dict[str, Any]:
    """What must match to resume: the train fields with defaults filled in (a run written
    before a field existed resumes under its default), runtime-only fields aside."""
    train = TrainConfig.from_dict(meta["train"]).to_dict()
    return {**meta, "train": {k: v for k, v in train.items() if k not in RUNTIME_ONLY}}


def _write_config(out: Path, meta: dict[str, Any]) -> None:
    path = out / "config.json"
    if path.exists():
        old = json.loads(path.read_text())
        if _identity(old) != _identity(meta):
            diff = sorted(f"{sec}.{k}" for sec, d in meta.items() if isinstance(d, dict)
                          for k in set(d) | set(old.get(sec) or {})
                          if (old.get(sec) or {}).get(k) != d.get(k))
            raise ConfigError(f"{out} holds a run with a different config "
                              f"({', '.join(diff) or 'image shape'}); pass a new --out, or the "
                              f"same options to resume it")
    out.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(meta, indent=2))


@dataclass
class TrainState:
    """What a run resumes from (``train_state.pt``): the model, the optimizer, the batch
    generator, where training stands and the curve so far."""

    policy: FlockPolicy
    opt: torch.optim.Optimizer
    gen: torch.Generator
    path: Path
    phase: int = 0
    update: int = 0
    curve: list[dict[str, Any]] = field(default_factory=list)
    wall: float = 0.0
    ranks: ddp.Ranks = ddp.SINGLE
    """This process's place in a data-parallel run: only rank 0 saves."""

    def load(self) -> None:
        st = torch.load(self.path, map_location="cpu", weights_only=False)
        self.policy.load_state_dict(st["model"])
        self.opt.load_state_dict(st["opt"])
        self.gen.set_state(st["gen"])
        self.phase, self.update, self.curve, self.wall = (st["phase"], st["update"], st["curve"],
                                                          st["wall"])

    def save(self, phase: int, update: int) -> None:
        if not self.ranks.main:
            return
        tmp = self.path.with_suffix(".tmp")
        torch.save({"model": self.policy.state_dict(), "opt": self.opt.state_dict(),
                    "gen": self.gen.get_state(), "phase": phase, "update": update,
                    "curve": self.curve, "wall": self.wall}, tmp)
        tmp.replace(self.path)


def train_run(out: Path, flock: FlockConfig, train: TrainConfig,
              render: dict[str, Any] | None = None, cluster: Cluster | None = None
              ) -> dict[str, Any]:
    """Generate data, train all phases and score the result; resumes what ``out`` holds.
    Ctrl-C during training finishes the current update, saves the state and raises
    KeyboardInterrupt: the same call then resumes there. ``cluster`` (enabled): each round's
    episodes are collected as Ray tasks (``data.generate_round``), the same files as serially;
    one Ray runtime serves all the rounds."""
    out = Path(out)
    torch.set_num_threads(train.threads)
    ranks = ddp.from_env()
    ddp.check(ranks, train.batch, train.arch.endswith("dagnn"), train.max_rows)
    meta, images = _setup(out, flock, train, render, write=ranks.main)
    st, aux_scale = _init_state(out, train, meta)
    st.ranks = ranks
    with ExitStack() as stack:
        if ranks.main and cluster is not None and cluster.enabled and _missing(out, train):
            # started once, not per round: the workers keep their renderers between rounds
            stack.enter_context(ray_runtime(cluster))
        else:
            cluster = None
        return _rounds(out, flock, train, meta, images, st, aux_scale, cluster)


def _missing(out: Path, train: TrainConfig) -> bool:
    """Whether some episode of the run is not on disk yet."""
    return any(not episode_path(out / "data", rnd, s).exists()
               for rnd in range(train.rounds + 1)
               for s in round_seeds(train.data_seed, train.n_expert, train.n_dagger, rnd))


def _rounds(out: Path, flock: FlockConfig, train: TrainConfig, meta: dict[str, Any],
            images: Any, st: TrainState, aux_scale: torch.Tensor | None,
            cluster: Cluster | None) -> dict[str, Any]:
    """``train_run``'s rounds: each collects its episodes, then trains its phase."""
    ranks = st.ranks
    paths: list[Path] = []
    for rnd in range(train.rounds + 1):
        seeds = round_seeds(train.data_seed, train.n_expert, train.n_dagger, rnd)
        learner = None
        if rnd > 0 and st.phase <= rnd and ranks.main:
            learner = LearnedController(st.policy, train.arch, flock.gso, flock.ts, meta,
                                        flock.u_gain, flock.u_limit)
        t_gen = time.monotonic()
        new = None
        if ranks.main:  # the others read what it wrote (ddp)
            new = generate_round(out / "data", flock, seeds, rnd, learner, train.beta, images,
                                 keep_images=train.vision, cluster=cluster,
                                 render=meta["render"], threads=train.threads)
        paths += ddp.broadcast(ranks, new)
        if st.phase > rnd:
            continue
        st.wall += time.monotonic() - t_gen
        data = build_dataset(paths, flock.gso, train.vision, with_state=train.aux_state > 0)
        if train.aux_state and aux_scale is None:
            aux_scale = data.state.flatten(0, 2).std(dim=0).clamp_min(1e-3)
        _train_phase(st, data, train, rnd, aux_scale if train.aux_state else None)
        del data  # the next round's dataset holds these episodes again: never both at once
        if ranks.main:
            torch.save(st.policy.state_dict(), out / f"phase{rnd}.pt")
        st.phase, st.update = rnd + 1, 0
        st.save(st.phase, st.update)
    if ranks.main:
        torch.save(st.policy.state_dict(), out / "model.pt")
        _write_curve(out, st.curve)
        # the range its messages take on its training seeds, for --clip-registers (issue 32)
        write_bounds(out)  # its training seeds (bounds.calibration_seeds)
    ddp.barrier(ranks)  # nobody leaves (and reads model.pt) before rank 0 wrote it
    return {"wall_s": st.wall, "curve": st.curve, "meta": meta, "rank": ranks.rank}


def _setup(out: Path, flock: FlockConfig, train: TrainConfig, render: dict[str, Any] | None,
           write: bool = True) -> tuple[dict[str, Any], Any]:
    """Check the config, write (or check against) ``out``/config.json (``write``: rank 0 of a
    data-parallel run); (meta, image source)."""
    if train.data_seed + train.total_trajectories > EVAL_SEED0:
        raise ConfigError(f"training seeds reach {train.data_seed + train.total_trajectories - 1}"
                          f": keep them below the evaluation seeds ({EVAL_SEED0}+)")
    render = resolve_render(render) if train.vision else None
    if render is not None and render.get("degrade", "none") != "none":
        raise ConfigError("degrade is a test-time condition (paper VI-E): train on clean images "
                          "and pass the degradation to vgai eval")
    images = image_source(flock, render)
    image_shape = None
    if images is not None:
        from vgai_world.core.init import sample_initial_state

        image_shape = list(images(sample_initial_state(flock, 0).positions).shape[1:])
    meta = {"flock": flock.to_dict(), "train": train.to_dict(), "render": render,
            "image_shape": image_shape}
    if write:
        _write_config(out, meta)
    return meta, images


def _init_state(out: Path, train: TrainConfig, meta: dict[str, Any]
                ) -> tuple[TrainState, torch.Tensor | None]:
    """The policy (seeded, optionally started from other runs' weights), Adam and the batch
    generator, resumed from ``out``/train_state.pt if there is one; and the aux-loss scales."""
    torch.manual_seed(train.seed)
    shape = tuple(meta["image_shape"] or ()) or None
    policy = build_policy(train.arch, train.model_dict(), shape)
    policy.set_precision(resolve_precision(train.precision))
    if train.init_cnn:
        load_frontend(policy, Path(train.init_cnn))
    aux_scale = load_gnn(policy, Path(train.init_gnn)) if train.init_gnn else None
    if train.init_policy:
        if train.init_cnn or train.init_gnn:
            raise ConfigError("init_policy loads the whole policy: drop init_cnn / init_gnn")
        load_policy(policy, Path(train.init_policy))
    if train.aux_state and not train.vision:
        raise ConfigError("aux_state is for the vision architectures")
    opt = torch.optim.Adam(policy.parameters(), lr=train.lr,
                           betas=(train.adam_beta1, train.adam_beta2))
    st = TrainState(policy, opt, torch.Generator().manual_seed(train.seed),
                    out / "train_state.pt")
    if st.path.exists():
        st.load()
        log.info("resuming %s at phase %d, update %d", out, st.phase, st.update)
    return st, aux_scale


def _train_phase(st: TrainState, data: Dataset, train: TrainConfig, rnd: int,
                 aux_scale: torch.Tensor | None) -> None:
    """Phase ``rnd``'s updates on ``data`` from where ``st`` stands; a curve row and a resumable
    state every ``log_every`` updates (and at a Ctrl-C, after the update it interrupted)."""
    policy = st.policy
    fresh = rnd == 0 and st.update == 0 and not train.init_policy
    if fresh and not policy.vision:
        policy.frontend.scale.copy_(data.obs.flatten(0, 2).std(dim=0).clamp_min(1e-3))
    if fresh and hasattr(policy, "image_mean"):
        mean = sum(ep.flatten(0, 1).double().mean(0) for ep in data.obs) / data.episodes
        policy.image_mean.copy_(mean.float())
    policy.train()
    win = train.window or data.steps
    if win > data.steps:
        raise ConfigError(f"window={win} > episode steps={data.steps}")
    t_last, losses = time.monotonic(), []
    n_updates = train.phase_updates(rnd)
    ranks = st.ranks
    model = ddp.wrap(WindowLoss(policy), ranks)
    with deferred_sigint() as sigint:
        while st.update < n_updates:
            idx, t0 = sample_windows(st.gen, train.batch, data.episodes, data.steps, win,
                                     train.early_frac)
            if ranks.parallel:  # this rank's shard of the global batch (ddp)
                denom = (float(window_mask(t0, win, train.taps).sum()) * data.expert.shape[2]
                         * data.expert.shape[3] / ranks.world)
                sl = slice(ranks.rank, None, ranks.world)
                loss = model(data, idx[sl], t0[sl], win, train, st.gen, aux_scale, denom)
            else:
                loss = window_loss(policy, data, idx, t0, win, train, st.gen, aux_scale)
            for group in st.opt.param_groups:  # from the update count, so a resume agrees
                group["lr"] = train.lr_at(st.update, n_updates)
            st.opt.zero_grad()
            loss.backward()
            st.opt.step()
            st.update += 1
            losses.append(ddp.mean(ranks, loss) * policy.action_scale)
            if st.update % train.log_every == 0 or st.update == n_updates:
                now = time.monotonic()
                st.wall += now - t_last
                t_last = now
                done = sum(train.phase_updates(p) for p in range(rnd))
                st.curve.append({"phase": rnd, "update": st.update, "step": done + st.update,
                                 "loss": float(np.mean(losses)), "wall_s": round(st.wall, 2)})
                losses = []
                if ranks.main:
                    spread = (f", CNN feature spread {feature_spread(policy, data):.3f}"
                              if policy.vision else "")
                    log.info("phase %d update %d/%d L1 %.3f m/s^2 (%.0f s)%s", rnd,
                             st.update, n_updates, st.curve[-1]["loss"], st.wall, spread)
                st.save(rnd, st.update)
            if sigint.requested:
                st.wall += time.monotonic() - t_last
                st.save(rnd, st.update)
                raise KeyboardInterrupt


class _Sigint:
    requested = False


@contextmanager
def deferred_sigint():
    """Within the block a Ctrl-C (SIGINT) only sets ``.requested`` (a second one interrupts at
    once); outside it, and off the main thread, nothing changes."""
    flag = _Sigint()
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return

    def handler(signum: int, frame: Any) -> None:
        if flag.requested:
            raise KeyboardInterrupt
        flag.requested = True

    old = signal.signal(signal.SIGINT, handler)
    try:
        yield flag
    finally:
        signal.signal(signal.SIGINT, old)


def _write_curve(out: Path, curve: list[dict[str, Any]]) -> None:
    with open(out / "curve.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["phase", "update", "step", "loss", "wall_s"])
        w.writeheader()
        w.writerows(curve)
    if curve:
        series = {}
        for ph in sorted({r["phase"] for r in curve}):
            rows = [r for r in curve if r["phase"] == ph]
            series[f"phase {ph}"] = (np.array([r["step"] for r in rows]),
                                     np.array([r["loss"] for r in rows]))
        line_plot(out / "curve.png", series, "update", "train L1 (m/s^2)")
