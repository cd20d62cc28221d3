"""The paper's image-condition tables (``vgai experiment VIII|IX``): columns are a rendering
condition, not a flock parameter.

- Table VIII (Section VI-E): the shipped vision controllers, trained on clean images, tested
  under a degradation (``RenderConfig.degrade``): evaluation only, every row a fixed shipped
  checkpoint (``Table.fixed``).
- Table IX (Section VI-F): front-end (DroNet, VGG, the drone detector) x GNN (DAGNN, GRNN)
  per environment (``RenderConfig.env``). Each row is a recipe (``row_recipe``): the shipped
  checkpoint of its GNN, with the front-end swapped where the row's differs and the column's
  environment rendered in training. A cell uses, in order: for the plain-sky column of the
  DroNet rows the shipped checkpoint itself; its shipped cell
  (``checkpoints/experiments/<setting>/<key>/``, copied there by ``--ship`` when at most
  2 MiB); a finished run of its recipe in ``runs/experiments/<setting>/<key>/``; for the
  DroNet rows' mountain column, the shipped (plain-trained) checkpoint evaluated in the
  mountains, labelled as that transfer, unless ``--train-vision`` trains it; otherwise it
  trains the run (``--train-vision``, at the runner's ``--budget``) or stays empty as "not
  trained (budget)" with the command that would train it.
- Both tables' reference rows (position-based, DAGNN, GRNN: ``STATE_ROWS``) see no images, so
  the rendering condition cannot change them: each is the setting's default cell (the one of
  Tables II-VII's default column, found or trained as those are) scored once without
  rendering, and the same number stands in every column.

A shipped checkpoint stands in for a cell only in the setting it was trained in: in the
published code's setting the paper-trained ``vis-*`` checkpoints are neither Table VIII's rows
nor Table IX's plain-sky DroNet cells (they would be scored under dynamics they never saw).

Every cell is evaluated with its column's rendering condition on the runner's seeds and
cached like the other tables' cells (the cache key includes the rendering overrides).

With training seeds (``--train-seeds 0:3``) every learned cell reports the mean and std
across them as Tables II-VII do. A cell whose weights are a shipped checkpoint is scored at
each of those seeds as its card's seed record (``ship --record-seeds``) gives their weights
(``shipped.seed_checkpoints``); nothing is trained for it. A cell that is a run of its row's
recipe (trained here, or its shipped cell) has one run per seed, ``<key>-seed<S>`` for
S > 0 (``run_key``), found or trained as seed 0's is, each at its own seed only: a swapped
front-end's DAGNN starts every seed from seed 0's CNN, as Tables II-VII share one front-end
per column. A cell whose weights are the plain-trained checkpoint tested in the mountains
(the transfer) trains nothing either: its seeds are that checkpoint's recorded ones.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from vgai_train.config import TrainConfig, preset
from vgai_train.experiments.cell_runs import CellRuns
from vgai_train.experiments.cells import (
    Cell,
    budget_of,
    cell_configs,
    column_flock,
    combine_seeds,
    relative_path,
)
from vgai_train.experiments.columns import Column
from vgai_train.experiments.rows import CNN_FROM
from vgai_train.experiments.shipped import (
    card_result,
    seed_checkpoints,
    ship_cell,
    shipped_cell,
)
from vgai_train.experiments.tables import Table, frontend_rows
from vgai_world.core.config import FlockConfig

log = logging.getLogger(__name__)

def row_recipe(row: str) -> tuple[str, str]:
    """(front-end, architecture) of an image table's row: a swapped front-end's
    (``Table.frontend_rows``), else the row's own architecture with the default CNN (Table
    IX's DroNet rows are the vis-* rows)."""
    from vgai_agent.models.cnn import DEFAULT_CNN

    swapped = frontend_rows().get(row)
    return (swapped.cnn, swapped.arch) if swapped else (DEFAULT_CNN, row)

STATE_ROWS = ("local", "dagnn", "grnn")
"""Rows that see no images: the same cell in every column of an image-condition table."""

RECIPE_BASE = {"vis-dagnn": "vis-grnn", "vis-grnn": "vis-grnn"}
"""Whose shipped training config a swapped-front-end row starts from: the paper's recipe
(end-to-end imitation + DAgger, ``vis-grnn-<comm>``), with the architecture set to the row's.
The shipped CNN + DAGNN's privileged recipe (an auxiliary loss on the CNN's first 6 features,
GNN warm start) is DroNet-specific: the detector's features are fixed box statistics."""


def _cnn_from(row: str) -> str | None:
    """The row whose CNN a Table IX cell starts from (``rows.CNN_FROM``), for the swapped
    learned front-ends only: a frozen one's (the detector's) features are fixed and need no
    warm start, and the default CNN + DAGNN is the shipped privileged recipe, which learns
    from scratch."""
    from vgai_agent.models.cnn import DEFAULT_CNN, front_end

    cnn = row_recipe(row)[0]
    return CNN_FROM.get(row) if cnn != DEFAULT_CNN and front_end(cnn).trainable else None


def _shipped(name: str, dynamics: str | None = None) -> Path | None:
    """The shipped checkpoint ``name``; with ``dynamics``, only if it was trained in that
    setting."""
    from vgai_agent import zoo

    ckpt = zoo.shipped().get(name)
    if ckpt is None or dynamics is None:
        return ckpt
    trained_in = FlockConfig.from_dict(zoo.read_config(ckpt)["flock"]).dynamics
    return ckpt if trained_in == dynamics else None


def recipe(row: str, comm: str, env: str, dynamics: str, budget: int | None = None,
           seed: int = 0) -> tuple[FlockConfig, TrainConfig, dict[str, Any]]:
    """(flock, train, render) a Table IX cell trains with: the shipped recipe of its row,
    its front-end, the column's environment, one thread, no built-in evaluation; ``budget``:
    updates per phase, both phases (as the other tables' cells), instead of the recipe's;
    ``seed``: the training seed (not the one the shipped recipe happens to ship)."""
    from vgai_agent import zoo
    from vgai_agent.models.cnn import DEFAULT_CNN, front_end

    cnn, arch = row_recipe(row)
    entry = front_end(cnn)
    base = arch if cnn == DEFAULT_CNN else RECIPE_BASE[arch]
    ckpt = _shipped(f"{base}-{comm}")
    flock = preset("paper", arch, comm)[0].replace(dynamics=dynamics)
    if ckpt is None:  # no shipped recipe: the paper preset at the VGAI recipe's image size
        train = dataclasses.replace(preset("paper", arch, comm)[1], frames=5,
                                    dagger_updates=500)
        render: dict[str, Any] = {"width": 64, "height": 36}
    else:
        meta = zoo.read_config(ckpt)
        train = TrainConfig.from_dict({**meta["train"], "arch": arch})
        render = {k: v for k, v in (meta.get("render") or {}).items()
                  if k in ("width", "height", "gray")}
        if train.init_gnn:  # the shipped GNN warm start, wherever it was trained
            dagnn = _shipped(f"dagnn-{comm}")
            train = dataclasses.replace(train, init_gnn=relative_path(dagnn / "model.pt")
                                        if dagnn else "")
    changes: dict[str, Any] = {"cnn": cnn, "threads": 1, "eval_seeds": 0, "seed": seed}
    if budget is not None:
        changes.update(updates=budget, dagger_updates=0)
    if cnn != DEFAULT_CNN:  # a swapped front-end: drop the default CNN's warm starts
        changes.update(aux_state=0.0, init_gnn="", init_cnn="")
        fixed = entry.features(train.frames)
        if fixed is not None:  # its entry fixes F
            changes.update(features=fixed, feature_norm=True)
        elif base != arch or train.features == 6:
            changes["features"] = 24
            changes["feature_norm"] = True
        if not entry.trainable:  # a frozen one reads the raw strips
            changes["center"] = False
    train = dataclasses.replace(train, **changes)
    return flock, train, {**render, "env": env}


def run_key(flock: FlockConfig, train: TrainConfig, render: dict[str, Any]) -> str:
    """Run folder name of a Table IX cell: link model, arch, front-end, environment, budget,
    and the training seed unless it is 0 (so the seed-0 cells keep their names)."""
    key = f"{flock.comm}-{train.arch}-{train.cnn}-{render['env']}-u{train.updates}"
    return f"{key}-seed{train.seed}" if train.seed else key


def train_command(flock: FlockConfig, train: TrainConfig, render: dict[str, Any], out: Path
                  ) -> str:
    """The ``vgai train`` command line of a cell: every value that differs from the paper
    preset (train and flock) and from RenderConfig's defaults."""
    from vgai_world.render.render_config import RenderConfig

    p_flock, p_train, _ = preset("paper", train.arch, flock.comm)
    flags = [f"--arch {train.arch}", f"--comm {flock.comm}", "--preset paper"]

    def add(name: str, v: Any, default: Any) -> None:
        if v == default or name in ("arch", "comm"):
            return
        f = "--" + name.replace("_", "-")
        if isinstance(v, bool):
            flags.append(f if v else f"--no-{name.replace('_', '-')}")
        elif isinstance(v, tuple | list):
            flags.append(f"{f} {','.join(map(str, v))}")
        else:
            flags.append(f"{f} {v}")

    for k, v in flock.to_dict().items():
        if k != "seed":
            add(k, v, p_flock.to_dict().get(k))
    defaults = dataclasses.asdict(RenderConfig())
    for k, v in render.items():
        add(k, v, defaults.get(k))
    for k, v in train.to_dict().items():
        add(k, v, p_train.to_dict().get(k))
    return f"vgai train {' '.join(flags)} --out {out}"


class ImageCells:
    """``TableCells`` of an image-condition table (``Table.render_param`` set) for ``runs``:
    weights as the module docstring says, evaluated per column under its rendering
    condition; the reference rows' cells scored once per link model (``start``)."""

    def __init__(self, runs: CellRuns, table: Table) -> None:
        self.runs, self.table = runs, table
        self.state: dict[str, Cell] = {}

    def start(self, comm: str, rows: Sequence[str]) -> None:
        self.state = _state_cells(self.runs, self.table, comm,
                                  [r for r in rows if r in STATE_ROWS])

    def cell(self, column: Column, row: str, comm: str, j: int, value: float | str) -> Cell:
        from vgai_agent import zoo

        runs, table = self.runs, self.table
        cell = Cell(row, comm, value, paper=table.paper[comm][row][j])
        if row in STATE_ROWS:  # the same scored cell in every column
            return dataclasses.replace(self.state[row], value=value, paper=cell.paper)
        ckpt, cell.source, cell.budget, cell.command = _weights(runs, table, row, comm, value)
        cell.checkpoint = str(ckpt) if ckpt else None
        if ckpt is None:
            if runs.train_seeds != [0] and cell.source.startswith("would train"):
                self._seeds_of_runs(cell, column, comm, value, None)  # what a run trains
            return cell
        if _cnn_from(row) and cell.source.startswith(("trained", "shipped cell")):
            cell.cnn_from = zoo.read_config(ckpt)["train"].get("init_cnn") or None
        column.arch_of[row] = row_recipe(row)[1]
        card = card_result(ckpt, column.flock, runs.seeds) if not column.render else None
        if card is not None:
            column.cards[row] = card
            cell.source += " (its card's evaluation)"
        else:
            column.ctrls[row] = ckpt
        zoo_dirs = {p.resolve() for p in zoo.shipped().values()}
        if runs.train_seeds != [0] and Path(ckpt).resolve() in zoo_dirs:
            self._seeds_of_shipped(cell, column, Path(ckpt))
        elif runs.train_seeds != [0] and "transfer" not in cell.source:
            self._seeds_of_runs(cell, column, comm, value, Path(ckpt))
        return cell

    def _seeds_of_runs(self, cell: Cell, column: Column, comm: str, value: Any,
                       ckpt: Path | None) -> None:
        """A cell that is a run of its row's recipe at the runner's training seeds: seed 0
        is ``ckpt`` (scored under the row's own name; None in a dry run that would train
        it), every other seed its own run, found or trained as seed 0's (``_weights``); one
        that is not trained stays unscored and says why."""
        for seed in self.runs.train_seeds:
            if seed == 0:
                weights, source = ckpt, cell.source
            else:
                weights, source, _, _ = _weights(self.runs, self.table, cell.row, comm,
                                                 value, seed=seed)
            name = cell.row if seed == 0 else f"{cell.row}@seed{seed}"
            if weights is not None and seed != 0:
                column.ctrls[name] = weights
                column.arch_of[name] = row_recipe(cell.row)[1]
            cell.per_seed.append({"seed": seed, "source": source, "name": name,
                                  "checkpoint": relative_path(weights) if weights else None})

    def _seeds_of_shipped(self, cell: Cell, column: Column, ckpt: Path) -> None:
        """A shipped checkpoint's cell at the runner's training seeds: each seed's weights as
        its card records them (``seed_checkpoints``), scored in the column's condition under
        its own name; a seed the card does not record, or whose weights this checkout lacks,
        stays unscored and says so."""
        have = seed_checkpoints(ckpt, self.runs.dynamics)
        for seed in self.runs.train_seeds:
            weights = have.get(seed)
            name = cell.row if weights == ckpt else f"{cell.row}@seed{seed}"
            if weights is None:
                source = (f"training seed {seed} of {ckpt.name} is not in this checkout"
                          if seed in have else
                          f"{ckpt.name}'s card records no training seed {seed} "
                          f"(it has {sorted(have)})")
            else:
                source = "shipped" if weights == ckpt else f"seed run {relative_path(weights)}"
                if name != cell.row:  # the shipped seed is the row's own evaluation
                    column.ctrls[name] = weights
                    column.arch_of[name] = column.arch_of[cell.row]
            cell.per_seed.append({"seed": seed, "source": source, "name": name,
                                  "checkpoint": relative_path(weights) if weights else None})

    def finish(self, cell: Cell, got: dict[str, dict[str, Any]]) -> None:
        if cell.row not in STATE_ROWS:
            cell.ours = got.get(cell.row)
        for entry in cell.per_seed:
            entry["ours"] = got.get(entry.pop("name"))
        scored = [e["ours"] for e in cell.per_seed if e["ours"] is not None]
        if scored:
            cell.ours = combine_seeds(scored)
        if cell.ours is None and cell.budget is None and cell.checkpoint:
            cell.budget = budget_of(Path(cell.checkpoint))


def _state_cells(runner: CellRuns, table: Table, comm: str, rows: list[str]
                 ) -> dict[str, Cell]:
    """The reference rows' cells (``STATE_ROWS``), scored once: the setting's default cell of
    each (``CellRuns.weights``, as Tables II-VII find or train it), evaluated without
    rendering in the config every column of an image table shares."""
    value = table.values[0]
    flock = column_flock(table, runner.dynamics, comm, value)
    out: dict[str, Cell] = {}
    ctrls: dict[str, Path | None] = {}
    for row in rows:
        cell = out[row] = Cell(row, comm, value)
        if row == "local":
            cell.source, ctrls[row] = "no training", None
            continue
        f2, train = cell_configs(table, runner.dynamics, comm, value, row, runner.budget)
        assert train is not None and f2 == flock
        ckpt, cell.source, cell.budget = runner.weights(f2, train)
        cell.checkpoint = str(ckpt) if ckpt else None
        if ckpt is not None:
            ctrls[row] = ckpt
    got = runner.evaluate_column(flock, ctrls) if ctrls else {}
    for row, cell in out.items():
        cell.ours = got.get(row)
    return out


def _weights(runner: CellRuns, table: Table, row: str, comm: str, value: Any,
             budget: int | None = None, seed: int = 0
             ) -> tuple[Path | None, str, int | None, str | None]:
    """(checkpoint, source, budget, command that would train it) of one cell, trained (where
    the runner may) at ``budget`` updates per phase, by default the runner's; ``seed`` > 0:
    that training seed's run of the row's recipe (never a shipped checkpoint: those are
    ``ImageCells._seeds_of_shipped``'s)."""
    budget = budget or runner.budget

    if row in table.fixed:  # Table VIII: the shipped checkpoint, whatever the column
        name = f"{table.fixed[row]}-{comm}"
        ckpt = _shipped(name, runner.dynamics)
        if ckpt is None:
            why = (f"not shipped for this setting ({name} is trained in another)"
                   if _shipped(name) else f"not shipped ({name})")
            return None, why, None, None
        return ckpt, f"shipped {name}", budget_of(ckpt), None
    flock, train, render = recipe(row, comm, value, runner.dynamics, budget, seed)
    warm = _cnn_from(row)
    if warm:  # that row's weights, trained first where allowed
        src, _, _, _ = _weights(runner, table, warm, comm, value, runner.cnn_budget)
        if src is None:  # where its run will be, for the command
            src = runner.root / run_key(*recipe(warm, comm, value,
                                                runner.dynamics, runner.cnn_budget))
        train = dataclasses.replace(train, init_cnn=relative_path(src / "model.pt"))
    run = runner.root / run_key(flock, train, render)
    from vgai_agent.models.cnn import DEFAULT_CNN

    cnn, arch = row_recipe(row)
    ckpt = (_shipped(f"{arch}-{comm}", runner.dynamics) if cnn == DEFAULT_CNN and not seed
            else None)
    if ckpt is not None and value == "plain":
        return ckpt, f"shipped {ckpt.name}", budget_of(ckpt), None
    cell = shipped_cell(runner.dynamics, run.name)
    if cell is not None:
        return cell, f"shipped cell {run.name}", train.updates, None
    if (run / "model.pt").is_file():
        return (*_ship(runner, run), train.updates, None)
    command = train_command(flock, train, render, run)
    if ckpt is not None and arch not in runner.train_rows:
        # no run trained in this environment: the plain-trained weights, tested here
        return ckpt, f"shipped {ckpt.name}, trained on plain (transfer)", \
            budget_of(ckpt), command
    if arch not in runner.train_rows:
        return None, "not trained (budget)", None, command
    if runner.dry_run:
        return None, f"would train {run}", None, command
    runner.train_cell(run, flock, train, render)
    return (*_ship(runner, run), train.updates, None)


def _ship(runner: CellRuns, run: Path) -> tuple[Path, str]:
    """(weights, source) of a finished run: where the runner ships (``--ship``, cells of at
    most 2 MiB) its copy in the zoo's cells, else the run; the evaluation cache is keyed by
    the weights' hash, so both score the same."""
    if runner.ship and not runner.dry_run:
        cell = ship_cell(run, runner.dynamics, run.name)
        if cell is not None:
            runner.shipped.append(str(cell))
            return cell, f"shipped cell {run.name}"
    return run, f"trained {run}"


__all__ = ["RECIPE_BASE", "STATE_ROWS", "ImageCells", "recipe", "row_recipe", "run_key",
           "train_command"]
