"""One column of a table in the making (``Column``) and the per-cell strategy the one table
loop (``Runner.run``) runs for a table (``TableCells``): Tables II-VII's cells
(``param_cells``) or the image-condition Tables VIII and IX's (``image_tables``)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from vgai_train.experiments.cells import Cell
from vgai_world.core.config import FlockConfig


@dataclass
class Column:
    """One column under one link model: the config and rendering it is evaluated in, and what
    its cells hand to that evaluation."""

    flock: FlockConfig
    render: dict[str, Any]
    """RenderConfig overrides of the column's vision rows ({} but in an image table)."""
    ctrls: dict[str, Path | None] = field(default_factory=dict)
    """Controller name -> its checkpoint (None: no training), evaluated together."""
    arch_of: dict[str, str] = field(default_factory=dict)
    """Controller name -> the registered controller it is, where the name is not one."""
    cards: dict[str, dict[str, Any]] = field(default_factory=dict)
    """Controller name -> a shipped checkpoint's card numbers, which stand in for its
    evaluation."""


class TableCells(Protocol):
    """How a kind of table makes its cells: the table loop calls ``start`` once per link
    model, ``cell`` per (column, row) in order, evaluates the column's controllers, then
    ``finish`` per cell with the column's scores."""

    def start(self, comm: str, rows: Sequence[str]) -> None: ...

    def cell(self, column: Column, row: str, comm: str, j: int, value: float | str) -> Cell: ...

    def finish(self, cell: Cell, got: dict[str, dict[str, Any]]) -> None: ...


__all__ = ["Column", "TableCells"]
