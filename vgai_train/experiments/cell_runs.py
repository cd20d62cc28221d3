"""A setting's learned cells: where their weights come from (a shipped checkpoint, a shipped
cell, an earlier run, else a training run), their training as a cluster task, and the scoring of
a column through the evaluation cache."""

from __future__ import annotations

import dataclasses
import json
import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vgai_train.config import TrainConfig
from vgai_train.experiments.cells import (
    budget_of,
    cell_configs,
    cell_key,
    relative_path,
    vision_render,
)
from vgai_train.experiments.eval_cache import eval_key
from vgai_train.experiments.rows import CNN_FROM, row_name
from vgai_train.experiments.shipped import STARTS, ship_cell, shipped_cell, shipped_match
from vgai_train.experiments.tables import Table
from vgai_world.core.config import DYNAMICS, ConfigError, FlockConfig

log = logging.getLogger(__name__)


def starts_in_zoo(train: TrainConfig) -> dict[str, str]:
    """The start weights (``init_cnn``, ``init_gnn``, ``init_policy``) of a shipped run that
    no longer exist where it was trained (a ``runs/`` folder of another machine), each moved to
    the zoo's checkpoint of the same folder name: the same run, shipped (in fp16 where its card
    says so, which its card checks against fp32). One with no such checkpoint stays as it is:
    scoring the cell does not need it, and training a seed from it stops with the trainer's
    error naming the missing file."""
    from vgai_agent import zoo

    out = {}
    for field_ in STARTS:
        path = getattr(train, field_)
        if not path or Path(path).is_file():
            continue
        ckpt = zoo.shipped().get(Path(path).parent.name)
        if ckpt is None:
            log.warning("%s=%s is not here and the zoo has no %s: the cell's other seeds "
                        "cannot be trained until it is", field_, path, Path(path).parent.name)
            continue
        out[field_] = relative_path(ckpt / Path(path).name)
    return out


def own_config(flock: FlockConfig, train: TrainConfig) -> TrainConfig:
    """A paper-recipe cell's training config at ``train``'s seed: the shipped checkpoint's own
    (its budget and options) when the cell is one the zoo ships, at whichever seed it shipped
    (its other seeds are then runs of that config: the shipped seed is the checkpoint, seed 0
    a shipped cell or run like any other); else ``train``."""
    from vgai_agent import zoo

    shipped = shipped_match(flock, train, any_seed=True)
    if shipped is None:
        return train
    own = TrainConfig.from_dict(zoo.read_config(shipped)["train"])
    return dataclasses.replace(own, seed=train.seed, threads=train.threads,
                               eval_seeds=train.eval_seeds, **starts_in_zoo(own))


class CellRuns:
    """A setting's (``dynamics``) learned cells: their weights found in the zoo or in earlier
    runs, else trained where this call may (``weights``), and columns scored through the
    evaluation cache (``evaluate_column``). ``root``: runs/experiments (per-setting
    subfolders). ``Runner`` runs whole tables on top of it."""

    def __init__(self, dynamics: str, root: Path, budget: int, seeds: Sequence[int],
                 train_rows: Sequence[str] = ("dagnn", "grnn"), rows: Sequence[str] | None = None,
                 comms: Sequence[str] | None = None, dry_run: bool = False,
                 ship: bool = False, cnn_budget: int | None = None,
                 train_seeds: Sequence[int] = (0,), recipe: str = "paper") -> None:
        from vgai_train.recipes import get_recipe

        if dynamics not in DYNAMICS:
            raise ConfigError(f"dynamics={dynamics!r}: use one of {DYNAMICS}")
        for name, b in (("budget", budget), ("cnn_budget", cnn_budget)):
            if b is not None and b < 1:
                raise ConfigError(f"{name}={b}: updates per training phase, at least 1")
        self.dynamics, self.budget, self.seeds = dynamics, budget, list(seeds)
        self.cnn_budget = cnn_budget or budget
        """Budget of the ``CNN_FROM`` cell a CNN + DAGNN cell starts its CNN from: a short
        DAGNN run can then start from a CNN that has learned (a CNN + GRNN's CNN learns only
        after a few hundred updates, RESULTS.md "VGG + GRNN, plain sky, at half the
        budget")."""
        self.root = Path(root) / dynamics
        self.train_rows, self.rows, self.comms = tuple(train_rows), rows, comms
        self.dry_run, self.ship = dry_run, ship
        if not train_seeds or any(not isinstance(t, int) or t < 0 for t in train_seeds):
            raise ConfigError(f"train_seeds={list(train_seeds)}: give training seeds >= 0, "
                              f"e.g. 0:3")
        self.train_seeds = list(dict.fromkeys(train_seeds))
        """Training seeds of every learned cell (TrainConfig.seed); each is a run of its own."""
        self.recipe = get_recipe(recipe)
        """The training recipe of the vision cells (``vgai_train.recipes``)."""
        self.shipped: list[str] = []
        """Cells this runner copied into the zoo (``ship``)."""
        self.trained: list[tuple[str, float]] = []
        """(run folder, wall seconds) of every run trained by this runner."""
        self.queue: list[TrainJob] | None = None
        """While ``run_on`` collects: the cells to train (each trained as a task), which a
        pass then only lists instead of training them one after the other."""

    # -- learned cells ----------------------------------------------------------------------
    def weights(self, flock: FlockConfig, train: TrainConfig, recipe: str | None = None
                ) -> tuple[Path | None, str, int | None]:
        """(checkpoint DIR or None, source, budget) of a learned cell trained under ``recipe``
        (default: this runner's; it names the run folder of a vision cell); trains it if
        allowed."""
        ckpt = shipped_match(flock, train)
        if ckpt is not None:
            return ckpt, f"shipped {ckpt.name}", budget_of(ckpt)
        key = cell_key(flock, train, (recipe or self.recipe.name) if train.vision else "paper")
        cell = shipped_cell(self.dynamics, key)
        if cell is not None:
            return cell, f"shipped cell {key}", train.updates
        run = self.root / key
        if not (run / "model.pt").is_file():
            if train.arch not in self.train_rows:
                return None, "not trained (budget)", None
            if self.dry_run:
                return None, f"would train {run}", None
            if self.queue is not None:
                job = TrainJob(str(run), flock.to_dict(), train.to_dict(),
                               vision_render(train, flock.comm))
                if job not in self.queue:
                    self.queue.append(job)
                return None, f"to train {run}", None
            self.train_cell(run, flock, train)
        if self.ship and not self.dry_run:
            cell = ship_cell(run, self.dynamics, key)
            if cell is not None:
                self.shipped.append(str(cell))
                return cell, f"shipped cell {key}", train.updates
        return run, f"trained {run}", train.updates

    def train_cell(self, run: Path, flock: FlockConfig, train: TrainConfig,
                   render: dict[str, Any] | None = None) -> Path:
        """Train (or resume) one cell's run under its lock, recorded in ``trained``;
        ``render``: RenderConfig overrides, by default ``vision_render``'s."""
        from vgai_train.run_lock import RunLock
        from vgai_train.trainer import train_run

        if render is None:
            render = vision_render(train, flock.comm)
        log.info("training %s (%d updates per phase) ...", run, train.updates)
        t0 = time.monotonic()
        with RunLock(run):
            train_run(run, flock, train, render)
        wall = time.monotonic() - t0
        self.trained.append((str(run), wall))
        log.info("trained %s in %.0f s", run, wall)
        return run

    def cnn_warm_start(self, table: Table, comm: str, value: float, train: TrainConfig
                       ) -> tuple[TrainConfig, str]:
        """``train`` with its CNN started from the same column's ``CNN_FROM`` cell (that
        cell's weights as the table uses them, trained first where this call may), and ''; or
        ``train`` unchanged and why the cell stays empty."""
        if train.init_cnn or train.init_gnn:
            return train, ""
        src = CNN_FROM[train.arch]
        f, t = cell_configs(table, self.dynamics, comm, value, src, self.cnn_budget)
        assert t is not None
        # one front-end per column, shared by every training seed and recipe of the cell: the
        # paper-recipe CNN + GRNN cell of training seed 0
        ckpt, _, _ = self.weights(f, own_config(f, t), recipe="paper")
        if ckpt is None:
            return train, f"not trained (needs the column's {row_name(src)} cell first)"
        return dataclasses.replace(train, init_cnn=relative_path(ckpt / "model.pt")), ""

    def curriculum_start(self, flock: FlockConfig, train: TrainConfig
                         ) -> tuple[TrainConfig, str | None, str]:
        """(config, recipe, why) of one training seed's run under this recipe's curriculum
        over v_init: above the lowest stage, ``train`` with its whole policy started from the
        same cell at the highest stage below ``flock.v_init`` (trained first where this call
        may), under this recipe; at or below the lowest stage, ``train`` under
        ``curriculum_base`` (that recipe's run, not another). Without a curriculum:
        (``train``, None, ''). ``why`` is non-empty, and the cell stays empty, when a stage
        below is not trained."""
        stages = self.recipe.curriculum
        if not stages or not train.vision:
            return train, None, ""
        below = [v for v in stages if v < flock.v_init]
        if not below:
            return train, self.recipe.curriculum_base, ""
        f_prev = flock.replace(v_init=below[-1])
        t_prev, recipe, why = self.curriculum_start(f_prev, train)
        if why:
            return train, None, why
        ckpt, _, _ = self.weights(f_prev, t_prev, recipe=recipe)
        if ckpt is None:
            key = cell_key(f_prev, t_prev, recipe or self.recipe.name)
            return train, None, f"not trained (needs its v_init = {below[-1]:g} stage {key} first)"
        return (dataclasses.replace(train, init_cnn="",
                                    init_policy=relative_path(ckpt / "model.pt")), None, "")

    def seed_variants(self, flock: FlockConfig, train: TrainConfig
                      ) -> list[tuple[int, TrainConfig]]:
        """(training seed, config) of each run of a learned cell: ``train`` under this
        runner's recipe at each of its training seeds. A cell that is a shipped checkpoint
        under the paper's recipe retrains the checkpoint's own config (its budget and options)
        at the other seeds, so its seeds differ in the seed only (``own_config``)."""
        base = own_config(flock, train) if self.recipe.name == "paper" else train
        base = self.recipe.apply(base)
        return [(s, dataclasses.replace(base, seed=s)) for s in self.train_seeds]

    # -- evaluation -----------------------------------------------------------------------
    def evaluate_column(self, flock: FlockConfig, ctrls: dict[str, Path | None],
                        render: dict[str, Any] | None = None,
                        arch_of: dict[str, str] | None = None) -> dict[str, dict[str, Any]]:
        """Aggregates per row for one column: cached ones read back, the rest evaluated
        together on the same initial states (the expert always runs as the normaliser).
        ``render``: RenderConfig overrides of the vision rows (env, degrade); ``arch_of``:
        the registered controller of a row whose name is not one (Table IX's)."""
        from vgai_agent.registry import make_controller
        from vgai_train.evaluate import evaluate

        cache = self.root / "eval"
        out: dict[str, dict[str, Any]] = {}
        todo: dict[str, Path | None] = {}
        for row, ckpt in ctrls.items():
            key = eval_key(flock, row, str(ckpt) if ckpt else None, self.seeds, render)
            path = cache / f"{key}.json"
            if path.is_file():
                out[row] = json.loads(path.read_text())["aggregate"]
            else:
                todo[row] = ckpt
        if not todo or self.dry_run or self.queue is not None:
            return out
        built = [make_controller((arch_of or {}).get(row, row), flock, checkpoint=ckpt)
                 for row, ckpt in todo.items()]
        for c, row in zip(built, todo, strict=True):
            c.name = row
        sources = None
        if any(c.needs_images for c in built):
            from vgai_train.checkpoint import image_sources

            sources = image_sources(flock, built, env=(render or {}).get("env"),
                                    degrade=(render or {}).get("degrade"), keep_images=False)
        t0 = time.monotonic()
        sums = evaluate(flock, built, self.seeds, sources=sources)
        log.info("evaluated %s on %d seeds in %.0f s", ", ".join(todo), len(self.seeds),
                 time.monotonic() - t0)
        cache.mkdir(parents=True, exist_ok=True)
        for s in sums:
            agg = s.aggregate()
            ckpt = todo[s.name]
            key = eval_key(flock, s.name, str(ckpt) if ckpt else None, self.seeds, render)
            (cache / f"{key}.json").write_text(json.dumps({
                "flock": flock.to_dict(), "controller": s.name, "render": render or {},
                "checkpoint": str(ckpt) if ckpt else None, "seeds": self.seeds,
                "aggregate": agg, "per_seed": [r.normalized for r in s.per_seed]}, indent=1))
            out[s.name] = agg
        return out


@dataclass(frozen=True)
class TrainJob:
    """One cell to train, as a task: its run folder and configs (picklable, small)."""

    run: str
    flock: dict[str, Any]
    train: dict[str, Any]
    render: dict[str, Any] | None


def train_task(job: TrainJob) -> float:
    """Train (or resume) one cell under its run's lock (a task of ``Runner.run_on``); its wall
    seconds."""
    from vgai_train.run_lock import RunLock
    from vgai_train.trainer import train_run

    t0 = time.monotonic()
    with RunLock(Path(job.run)):
        train_run(Path(job.run), FlockConfig.from_dict(job.flock),
                  TrainConfig.from_dict(job.train), job.render)
    return time.monotonic() - t0



__all__ = ["CellRuns", "TrainJob", "train_task"]
