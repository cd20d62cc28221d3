"""A table's cell (``Cell``) and what it is trained and scored in: its configs, run folder name
(``cell_key``), the render of a vision cell, and its training seeds combined."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vgai_train.config import TrainConfig, preset
from vgai_train.experiments.rows import learned_rows
from vgai_train.experiments.tables import Table
from vgai_world.core.config import FlockConfig

FULL_BUDGET = 2000
"""Updates per phase of the shipped perfect-state checkpoints (TrainConfig.updates)."""
ARCH_TRAIN: dict[str, dict[str, Any]] = {"grnn": {"hidden": 128, "readout": (128,)}}
"""Per-architecture training overrides on the paper preset: the shipped GRNNs' H = 128 and
128-unit readout (RESULTS.md: better than the paper-literal H = 64, linear C), so a trained
cell and the shipped default of the same row are the same model."""


@dataclass
class Cell:
    """One (row, column) of a table under one link model."""

    row: str
    comm: str
    value: float | str
    ours: dict[str, Any] | None = None
    """Aggregate of the evaluation (normalized_mean, normalized_std, ...), or None."""
    paper: float | str | None = None
    source: str = ""
    """Where the controller came from: 'no training', 'shipped NAME', 'trained DIR', or why
    the cell is empty."""
    budget: int | None = None
    """Updates per training phase of the weights used (None: no training)."""
    checkpoint: str | None = None
    command: str | None = None
    """The command that trains this cell's weights, where it is not trained (image tables)."""
    cnn_from: str | None = None
    """The weights file its CNN started from (``CNN_FROM``), or None."""
    policy_from: str | None = None
    """The weights file its whole policy started from (a curriculum's stage below), or None."""
    per_seed: list[dict[str, Any]] = field(default_factory=list)
    """One entry per training seed of a learned cell: {seed, checkpoint, source, ours}. The
    cell's ``ours`` combines those that have scores (``combine_seeds``); its ``source``,
    ``checkpoint`` and ``budget`` are the first seed's."""


def combine_seeds(aggs: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """One cell's aggregate over its training seeds: the mean of their means, their sample std
    (``seed_std``), the mean per-episode spread (``normalized_std``) and ``train_seeds`` = how
    many; a single seed's aggregate is returned as it is (``train_seeds`` = 1)."""
    import numpy as np

    if len(aggs) == 1:
        return {**aggs[0], "train_seeds": 1}
    means = [a["normalized_mean"] for a in aggs]
    out = {k: float(np.mean([a[k] for a in aggs])) for k in aggs[0]
           if all(isinstance(a.get(k), int | float) for a in aggs)}
    out.update(normalized_mean=float(np.mean(means)), seed_std=float(np.std(means, ddof=1)),
               seed_means=means, train_seeds=len(aggs))
    return out


def cell_configs(table: Table, dynamics: str, comm: str, value: float, row: str,
                 budget: int) -> tuple[FlockConfig, TrainConfig | None]:
    """The flock config a learned cell trains in (the column's, except for a test-time
    sweep: ``column_flock`` is then the one it is evaluated in) and, for learned rows, its
    training config: the paper preset with the column's overrides, ``ARCH_TRAIN``, ``budget``
    updates per phase, one thread and no built-in evaluation (the runner scores on its own
    seeds)."""
    fo, to = table.overrides(value, row)
    learned = row in learned_rows()
    base, train, _ = preset("paper", row if learned else "dagnn", comm)
    flock = base.replace(dynamics=dynamics, **({} if table.eval_only else fo))
    if not learned:
        return column_flock(table, dynamics, comm, value), None
    train = dataclasses.replace(train, **ARCH_TRAIN.get(row, {}), **to, updates=budget,
                                threads=1, eval_seeds=0)
    return flock, train


def vision_render(train: TrainConfig, comm: str) -> dict[str, Any]:
    """Render overrides of a cell trained here: a vision cell renders as the shipped VGAI
    checkpoint of its row does (36 x 64 gray, not RenderConfig's 72 x 128 default), so a
    swept cell differs from the default column only in the swept value; {} otherwise."""
    from vgai_agent import zoo

    if not train.vision:
        return {}
    ckpt = zoo.shipped().get(f"{train.arch}-{comm}")
    if ckpt is None:
        return {}
    render = zoo.read_config(ckpt).get("render") or {}
    return {k: v for k, v in render.items() if k in ("width", "height", "gray")}


def column_flock(table: Table, dynamics: str, comm: str, value: float) -> FlockConfig:
    """The config a column is evaluated in."""
    fo, _ = table.overrides(value, "local")
    return preset("paper", "dagnn", comm)[0].replace(dynamics=dynamics, **fo)


def relative_path(path: Path) -> str:
    """``path`` relative to the working directory when it lies under it (a command line and a
    run's config that read the same from any checkout), else absolute."""
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def cell_key(flock: FlockConfig, train: TrainConfig, recipe: str = "paper") -> str:
    """Run folder name of a learned cell: arch, link model, the values that differ from the
    paper preset's, the update budget, then the training recipe unless it is the paper's and
    the training seed unless it is 0 (so the tables' seed-0 cells keep their names)."""
    base_flock, base_train, _ = preset("paper", train.arch, flock.comm)
    parts = [flock.comm, train.arch]
    for k in ("v_init", "radius", "k_nn", "n"):
        if getattr(flock, k) != getattr(base_flock, k):
            parts.append(f"{k}{getattr(flock, k):g}")
    for k in ("taps", "features"):
        if getattr(train, k) != getattr(base_train, k) and (k != "features" or train.vision):
            parts.append(f"{k}{getattr(train, k)}")
    parts.append(f"u{train.updates}")
    if recipe != "paper":
        parts.append(recipe)
    if train.seed:
        parts.append(f"seed{train.seed}")
    return "-".join(parts)



def budget_of(ckpt: Path) -> int | None:
    """Updates per phase a checkpoint was trained with (its config.json), None if unreadable."""
    try:
        return int(json.loads((ckpt / "config.json").read_text())["train"]["updates"])
    except (OSError, KeyError, ValueError, json.JSONDecodeError):
        return None


__all__ = ["ARCH_TRAIN", "FULL_BUDGET", "Cell", "budget_of", "cell_configs", "cell_key",
           "column_flock", "combine_seeds", "relative_path", "vision_render"]
