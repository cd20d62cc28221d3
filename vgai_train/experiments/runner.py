"""The runner that fills in a table (``vgai experiment``): one loop over its link models,
columns and rows, each cell made by the table's strategy (``cells_for``), each column
evaluated once; cells to train optionally trained as parallel tasks (``run_on``)."""

from __future__ import annotations

from vgai_train.cluster import Cluster, run_tasks
from vgai_train.config import TrainConfig
from vgai_train.experiments.cell_runs import CellRuns, train_task
from vgai_train.experiments.cells import Cell, column_flock
from vgai_train.experiments.columns import Column, TableCells
from vgai_train.experiments.image_tables import ImageCells
from vgai_train.experiments.param_cells import ParamCells
from vgai_train.experiments.tables import Table


def cells_for(runs: CellRuns, table: Table) -> TableCells:
    """The strategy that makes ``table``'s cells: an image-condition table's (its columns
    are rendering conditions) or a parameter table's."""
    return ImageCells(runs, table) if table.render_param else ParamCells(runs, table)


class Runner(CellRuns):
    """Fills in tables for one setting (``dynamics``): trains what is missing, evaluates,
    caches. ``root``: runs/experiments (per-setting subfolders)."""

    # -- a table ---------------------------------------------------------------------------
    def run_on(self, table: Table, cluster: Cluster) -> list[Cell]:
        """``run``, with the cells to train trained as parallel tasks on ``cluster``: passes
        that only list what is missing, each followed by one wave of trainings (a CNN + DAGNN
        cell waits for the wave that trains the CNN + GRNN cell it starts from), then the
        table as ``run`` makes it. A cell trains as it would serially (its own config and
        threads; a resumed or finished run is picked up), so the table is the same; a task
        whose worker dies is retried and resumes from its run's last checkpoint."""
        if not cluster.enabled or self.dry_run:
            return self.run(table)
        while True:
            self.queue = []
            try:
                self.run(table)
                jobs = self.queue
            finally:
                self.queue = None
            if not jobs:
                return self.run(table)
            walls = run_tasks(train_task, jobs, cluster, f"train {len(jobs)} cells",
                              cpus=max(TrainConfig.from_dict(j.train).threads for j in jobs))
            self.trained += [(j.run, w) for j, w in zip(jobs, walls, strict=True)]

    def run(self, table: Table) -> list[Cell]:
        """Every cell of ``table`` (this runner's rows and link models), trained as allowed
        and evaluated."""
        strategy = cells_for(self, table)
        cells: list[Cell] = []
        comms = [c for c in table.comms if self.comms is None or c in self.comms]
        rows = [r for r in table.rows if self.rows is None or r in self.rows]
        for comm in comms:
            strategy.start(comm, rows)
            for j, value in enumerate(table.values):
                column = Column(column_flock(table, self.dynamics, comm, value),
                                table.render(value))
                made = [strategy.cell(column, row, comm, j, value) for row in rows]
                got = self.evaluate_column(column.flock, column.ctrls, render=column.render,
                                           arch_of=column.arch_of)
                got.update(column.cards)
                for cell in made:
                    strategy.finish(cell, got)
                    cells.append(cell)
        return cells


__all__ = ["Runner", "cells_for"]
