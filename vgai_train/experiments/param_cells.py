"""The cells of Tables II-VII, whose columns are a flock or training parameter: each learned
cell is trained in its column's config (``cell_configs``), at each of the runner's training
seeds, its weights found or trained by ``CellRuns.weights``; a CNN + DAGNN cell starts its CNN
from a shared front-end or its column's CNN + GRNN cell (``CNN_FROM``)."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

from vgai_train.experiments.cell_runs import CellRuns
from vgai_train.experiments.cells import (
    Cell,
    cell_configs,
    combine_seeds,
    relative_path,
    vision_render,
)
from vgai_train.experiments.columns import Column
from vgai_train.experiments.rows import CNN_FROM, REFERENCE_ROW
from vgai_train.experiments.shipped import card_result, shipped_match
from vgai_train.experiments.tables import Table


class ParamCells:
    """``TableCells`` of a parameter table for ``runs``."""

    def __init__(self, runs: CellRuns, table: Table) -> None:
        self.runs, self.table = runs, table

    def start(self, comm: str, rows: Sequence[str]) -> None:
        pass  # every cell is its column's own

    def cell(self, column: Column, row: str, comm: str, j: int, value: float | str) -> Cell:
        table, runs = self.table, self.runs
        cell = Cell(row, comm, value, paper=table.paper[comm][row][j])
        if not table.has(row, value):
            cell.source = "n/a"
            return cell
        if row == REFERENCE_ROW:
            cell.source = "no training"
            column.ctrls[row] = None
            return cell
        f2, train = cell_configs(table, runs.dynamics, comm, value, row, runs.budget)
        assert train is not None and (table.eval_only or f2 == column.flock)
        shared = runs.recipe.frontend_for(train, vision_render(train, comm))
        if shared is not None:
            train = dataclasses.replace(train, init_cnn=relative_path(shared))
            cell.cnn_from = train.init_cnn
        elif (row in CNN_FROM
              and shipped_match(f2, runs.recipe.apply(train), any_seed=True) is None):
            train, why = runs.cnn_warm_start(table, comm, value, train)
            if why:
                cell.source = why
                return cell
            cell.cnn_from = train.init_cnn
        for i, (seed, tr) in enumerate(runs.seed_variants(f2, train)):
            name = row if i == 0 else f"{row}@seed{seed}"
            tr, recipe, why = runs.curriculum_start(f2, tr)
            if i == 0 and tr.init_policy:
                cell.policy_from = tr.init_policy
            ckpt, source, budget = (runs.weights(f2, tr, recipe=recipe) if not why
                                    else (None, why, None))
            if i == 0:
                cell.source, cell.budget = source, budget
                cell.checkpoint = str(ckpt) if ckpt else None
            card = (card_result(ckpt, column.flock, runs.seeds)
                    if ckpt is not None and tr.vision else None)
            if card is not None:
                column.cards[name] = card
                source += " (its card's evaluation)"
                if i == 0:
                    cell.source = source
            elif ckpt is not None:
                column.ctrls[name] = ckpt
                column.arch_of[name] = row
            cell.per_seed.append({"seed": seed, "source": source,
                                  "checkpoint": relative_path(ckpt) if ckpt else None,
                                  "name": name})
        return cell

    def finish(self, cell: Cell, got: dict[str, dict[str, Any]]) -> None:
        for entry in cell.per_seed:
            entry["ours"] = got.get(entry.pop("name"))
        scored = [e["ours"] for e in cell.per_seed if e["ours"] is not None]
        cell.ours = combine_seeds(scored) if scored else got.get(cell.row)


__all__ = ["ParamCells"]
