"""Evaluate controllers on shared initial states and report normalized cost (paper Section VI).

What we report: for each seed, a controller's cost (eq. 2, see vgai_world.core.cost) divided by the
centralized expert's cost on the same initial state; the table gives the mean and standard
deviation of that ratio over seeds (the paper's "normalized cost"), the mean raw cost, the mean
final velocity spread (RMS deviation from the flock's mean velocity at the last step, m/s) and the
fraction of seeds on which the flock converged (final spread at most 10% of the initial one).
"""

from __future__ import annotations

import logging
import sys
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vgai_train.cluster import Cluster, run_tasks
from vgai_train.progress import Progress
from vgai_world.core.config import FlockConfig
from vgai_world.core.controller import Controller
from vgai_world.core.cost import velocity_spread
from vgai_world.core.init import sample_initial_state
from vgai_world.core.rollout import ImageSource, Trajectory, rollout

log = logging.getLogger(__name__)

CONVERGED_FRACTION = 0.1
"""A flock has converged when its final velocity spread is <= 10% of its initial spread."""


@dataclass
class SeedResult:
    seed: int
    cost: float
    normalized: float
    final_spread: float
    initial_spread: float

    @property
    def converged(self) -> bool:
        return self.final_spread <= CONVERGED_FRACTION * self.initial_spread


@dataclass
class ControllerSummary:
    name: str
    per_seed: list[SeedResult] = field(default_factory=list)

    def aggregate(self) -> dict[str, float]:
        r = np.array([s.normalized for s in self.per_seed])
        return {
            "normalized_mean": float(r.mean()),
            "normalized_std": float(r.std()),
            "cost_mean": float(np.mean([s.cost for s in self.per_seed])),
            "final_spread_mean": float(np.mean([s.final_spread for s in self.per_seed])),
            "converged_fraction": float(np.mean([s.converged for s in self.per_seed])),
        }


@contextmanager
def torch_threads(n: int | None) -> Iterator[None]:
    """Run the block with torch's intra-op thread count at ``n``, then restore it."""
    torch = sys.modules.get("torch")  # not loaded: no learned controller here
    if n is None or torch is None:
        yield
        return
    if n < 1:
        raise ValueError(f"threads must be >= 1 (got {n})")
    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def evaluate(
    cfg: FlockConfig,
    controllers: Sequence[Controller],
    seeds: Sequence[int],
    image_source: Callable[[], ImageSource] | None = None,
    save_dir: Path | None = None,
    keep_images: bool = False,
    progress: bool | None = None,
    sources: Mapping[str, Callable[[], ImageSource]] | None = None,
    threads: int | None = 1,
) -> list[ControllerSummary]:
    """Roll every controller out from the same initial state of each seed; the centralized
    expert is always run too, as the normaliser.

    Camera images come from ``sources[controller.name]`` when given (a vision checkpoint must
    see the strips it was trained on), else from the shared ``image_source`` factory. Each
    source's degradation stream restarts at every seed, so a seed's images do not depend on
    which seeds ran before it.

    ``threads`` pins torch's intra-op threads for the rollouts (None leaves torch's setting). A
    CNN's sums run in a thread-count-dependent order, so a vision controller's cost moves in the
    third digit between 1 and 2 threads; 1 is what every agent process uses
    (vgai_agent.node.pin_torch_threads) and what the shipped cards were evaluated with, so the
    default reproduces both exactly on any machine's core count.
    """
    from vgai_world.core.expert import CentralizedController

    expert = CentralizedController.from_config(cfg)
    summaries = {c.name: ControllerSummary(c.name) for c in controllers}
    live: dict[str, ImageSource] = {}
    shared: ImageSource | None = None

    def source_for(c: Controller) -> ImageSource | None:
        nonlocal shared
        if not (keep_images or c.needs_images):
            return None
        if sources is not None and c.name in sources:
            if c.name not in live:
                live[c.name] = sources[c.name]()
            return live[c.name]
        if image_source is None:
            return None
        if shared is None:
            shared = image_source()
        return shared

    with torch_threads(threads):
        try:
            for seed in Progress(list(seeds), "eval", enabled=progress):
                for c, r in zip(controllers, seed_results(cfg, expert, controllers, seed,
                                                          source_for, keep_images, save_dir),
                                strict=True):
                    summaries[c.name].per_seed.append(r)
        finally:
            for src in [*live.values(), *([shared] if shared is not None else [])]:
                if hasattr(src, "close"):
                    src.close()
    return list(summaries.values())


def seed_results(cfg: FlockConfig, expert: Controller, controllers: Sequence[Controller],
                 seed: int, source_for: Callable[[Controller], ImageSource | None],
                 keep_images: bool = False, save_dir: Path | None = None) -> list[SeedResult]:
    """One seed of ``evaluate``: the expert and every controller (in order) from the seed's
    initial state; the serial loop and a parallel task both run exactly this."""
    init = sample_initial_state(cfg, seed)
    ref = rollout(cfg, expert, seed=seed, init=init)
    spread0 = float(np.sqrt(velocity_spread(init.velocities)))
    out = []
    for c in controllers:
        if c.name == expert.name and not keep_images:
            traj = ref
        else:
            src = source_for(c)
            if src is not None and hasattr(src, "reset_degradation"):
                src.reset_degradation(seed)
            traj = rollout(cfg, c, seed=seed, init=init, images=src, keep_images=keep_images)
        out.append(SeedResult(seed=seed, cost=traj.cost, normalized=traj.cost / ref.cost,
                              final_spread=traj.final_spread, initial_spread=spread0))
        if save_dir is not None:
            _save(traj, cfg, save_dir)
    return out


@dataclass(frozen=True)
class EvalSpec:
    """What a worker needs to build an evaluation's controllers and renderers itself: the
    flock config, (controller name, checkpoint path or None) in order, the rendering
    conditions and the output options. Small and picklable; checkpoints travel as paths."""

    cfg: dict
    controllers: tuple[tuple[str, str | None], ...]
    env: str | None = None
    degrade: str | None = None
    keep_images: bool = False
    threads: int | None = 1
    save_dir: str | None = None
    learned_options: tuple[tuple[str, Any], ...] = ()
    """``make_controller`` options of the learned controllers only (``registry.is_learned``):
    the defences ``trim`` and ``clip_registers`` of ``vgai eval``."""


_WORKER: dict[str, Any] = {}
"""A worker process's controllers, expert and renderers, built for the last ``EvalSpec`` it
ran (its later seeds of the same evaluation reuse them, as the serial loop does)."""


def build_controllers(cfg: FlockConfig, specs: Sequence[tuple[str, str | None]],
                      learned_options: Mapping[str, Any] | None = None) -> list[Controller]:
    """The controllers named in ``specs`` (name, checkpoint path or None), the learned ones
    with ``learned_options`` (``EvalSpec.learned_options``)."""
    from vgai_agent.registry import is_learned, make_controller

    return [make_controller(name, cfg, checkpoint=None if ckpt is None else Path(ckpt),
                            **(dict(learned_options or {}) if is_learned(name) else {}))
            for name, ckpt in specs]


def eval_task(job: tuple[EvalSpec, int]) -> list[SeedResult]:
    """One seed of an ``EvalSpec`` (a parallel task: ``vgai_train.cluster.run_tasks``)."""
    from vgai_train.checkpoint import image_sources
    from vgai_world.core.expert import CentralizedController

    spec, seed = job
    if _WORKER.get("spec") != spec:
        for src in _WORKER.get("sources", {}).values():
            if hasattr(src, "close"):
                src.close()
        cfg = FlockConfig.from_dict(spec.cfg)
        from vgai_world.render.scene import use_radio_scene

        use_radio_scene(cfg.link_model.terrain.enabled, spec.env)
        controllers = build_controllers(cfg, spec.controllers, dict(spec.learned_options))
        factories = image_sources(cfg, controllers, env=spec.env, degrade=spec.degrade,
                                  keep_images=spec.keep_images)
        _WORKER.clear()
        _WORKER.update(spec=spec, cfg=cfg, controllers=controllers, factories=factories,
                       sources={}, expert=CentralizedController.from_config(cfg))
    w = _WORKER

    def source_for(c: Controller) -> ImageSource | None:
        if c.name not in w["factories"]:
            return None
        if c.name not in w["sources"]:
            w["sources"][c.name] = w["factories"][c.name]()
        return w["sources"][c.name]

    with torch_threads(spec.threads):
        return seed_results(w["cfg"], w["expert"], w["controllers"], seed, source_for,
                            spec.keep_images,
                            None if spec.save_dir is None else Path(spec.save_dir))


def evaluate_tasks(spec: EvalSpec, seeds: Sequence[int], cluster: Cluster,
                   progress: bool | None = None) -> list[ControllerSummary]:
    """``evaluate`` of ``spec`` with one task per seed on ``cluster`` (``vgai eval
    --workers N``): the same numbers as the serial loop, in seed order."""
    per_seed = run_tasks(eval_task, [(spec, s) for s in seeds], cluster, "eval", progress)
    summaries = [ControllerSummary(name) for name, _ in spec.controllers]
    for results in per_seed:
        for summary, r in zip(summaries, results, strict=True):
            summary.per_seed.append(r)
    return summaries


def _save(traj: Trajectory, cfg: FlockConfig, save_dir: Path) -> None:
    path = save_dir / f"{traj.controller}_seed{traj.seed}.npz"
    traj.save(path, cfg)
    log.debug("saved %s", path)


def format_table(summaries: Sequence[ControllerSummary], cfg: FlockConfig, n_seeds: int) -> str:
    head = (f"N={cfg.n} comm={cfg.comm} steps={cfg.steps} v_init={cfg.v_init} "
            f"seeds={n_seeds}  (normalized cost = cost / centralized cost, per seed)")
    rows = [f"{'controller':<14}{'norm. cost':>12}{'± std':>9}{'cost':>11}"
            f"{'final spread':>14}{'converged':>11}"]
    for s in summaries:
        a = s.aggregate()
        rows.append(f"{s.name:<14}{a['normalized_mean']:>12.3f}{a['normalized_std']:>9.3f}"
                    f"{a['cost_mean']:>11.3f}{a['final_spread_mean']:>12.3f} m/s"
                    f"{a['converged_fraction']:>10.0%}")
    return "\n".join([head, *rows])


def to_json(summaries: Sequence[ControllerSummary], cfg: FlockConfig) -> dict:
    return {
        "config": cfg.to_dict(),
        "controllers": {
            s.name: {
                "aggregate": s.aggregate(),
                "per_seed": [dict(seed=r.seed, cost=r.cost, normalized=r.normalized,
                                  final_spread=r.final_spread, converged=r.converged)
                             for r in s.per_seed],
            }
            for s in summaries
        },
    }
