"""A table's cells as Markdown (``to_markdown``: ours and the paper's per column, where each
row's weights came from, the commands that train what is missing) and as JSON (``to_json``)."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from vgai_train.experiments.cells import Cell, budget_of, relative_path
from vgai_train.experiments.rows import CNN_FROM, row_name
from vgai_train.experiments.tables import Table


def _fmt(agg: dict[str, Any] | None) -> str:
    """'mean ± std over the episodes' of one training run; of several, 'mean ± std across the
    training seeds [n seeds; episodes ± the mean per-episode std]'."""
    if agg is None:
        return "—"
    n = agg.get("train_seeds", 1)
    if n > 1:
        return (f"{agg['normalized_mean']:.2f} ± {agg['seed_std']:.2f} [{n} seeds; episodes "
                f"± {agg['normalized_std']:.2f}]")
    return f"{agg['normalized_mean']:.2f} ± {agg['normalized_std']:.2f}"


def _training_note(table: Table, row_cells: dict[float | str, Cell]) -> str:
    """A row's training column: one budget label, or (when its columns differ) each label
    after the columns it holds for, in column order."""
    by_label: dict[str, list[str]] = {}
    for v in table.values:
        if row_cells[v].source != "n/a":
            by_label.setdefault(_budget_label(row_cells[v]), []).append(table.label(v))
    if len(by_label) <= 1:
        return next(iter(by_label), "")
    return "; ".join(f"{', '.join(cols)}: {label}" for label, cols in by_label.items())


def to_markdown(table: Table, dynamics: str, cells: Sequence[Cell], command: str,
                seeds: Sequence[int]) -> str:
    """The table as Markdown: per link model, one row per controller, ours (paper) per column,
    then where each learned cell's weights came from and their budget."""
    lines = [f"### Table {table.name}: {table.title} — setting `{dynamics}`", "",
             f"```bash\n{command}\n```", "",
             f"Normalized cost (mean ± std over seeds {seeds[0]}:{seeds[-1] + 1}), the paper's "
             f"number in parentheses. A cell trained from n > 1 training seeds shows the mean "
             f"and std across its seeds, then [n seeds; the per-episode std].", ""]
    for comm in dict.fromkeys(c.comm for c in cells):
        mine = [c for c in cells if c.comm == comm]
        lines += [f"**{comm}**", "",
                  "| controller | " + " | ".join(table.label(v) for v in table.values)
                  + " | training |",
                  "|---|" + "---|" * len(table.values) + "---|"]
        for row in dict.fromkeys(c.row for c in mine):
            rc = {c.value: c for c in mine if c.row == row}
            vals = []
            for v in table.values:
                c = rc[v]
                if c.source == "n/a":
                    vals.append("n/a" + (f" ({_paper(c.paper)})" if c.paper is not None
                                         else ""))
                    continue
                vals.append(_fmt(c.ours) + f" ({_paper(c.paper)})")
            lines.append(f"| {row_name(row)} | " + " | ".join(vals) + " | "
                         + _training_note(table, rc) + " |")
        lines.append("")
    if table.note:
        lines += [table.note, ""]
    # a run that starts from another run's CNN comes after it
    todo = sorted((c for c in cells if c.command), key=lambda c: "--init-cnn" in c.command)
    if todo:
        lines += ["The command that trains each cell not trained here (what `--train-vision` "
                  "runs, on one core at `--budget 500`: ~15 min for a detector cell, ~20 min "
                  "for DroNet with bf16 on an AVX-512 BF16 CPU and ~50 min in fp32, VGG "
                  "~2.5x DroNet, ~3 h in fp32):", "", "```bash"]
        lines += [f"# {row_name(c.row)}, {table.label(c.value)}\n{c.command}" for c in todo]
        lines += ["```", ""]
    return "\n".join(lines)


def _paper(v: float | str | None) -> str:
    """A paper's entry: a number, a bound the paper wrote as text ('> 4'), or '—'."""
    return "—" if v is None else v if isinstance(v, str) else f"{v:.2f}"


def _budget_label(c: Cell) -> str:
    if c.row == "local":
        return "none"
    if c.checkpoint is None:
        return "to train" if c.source.startswith("would train") else c.source
    kind = ("shipped cell" if c.source.startswith("shipped cell") else
            "shipped" if c.source.startswith("shipped") else "trained here")
    if len(c.per_seed) > 1:
        have = sum(e.get("ours") is not None for e in c.per_seed)
        kind += (f", {len(c.per_seed)} training seeds" if have == len(c.per_seed) else
                 f", {have} of {len(c.per_seed)} training seeds scored")
    if "transfer" in c.source:
        kind += ", trained on plain (transfer)"
    if c.policy_from:
        kind += f", started from {Path(c.policy_from).parent.name}"
    elif c.cnn_from and Path(c.cnn_from).parent.parent.name == "frontends":
        kind += f", CNN from the shared front-end {Path(c.cnn_from).parent.name}"
    elif c.cnn_from and c.source.startswith(("trained", "shipped cell")):
        kind += f", CNN from {row_name(CNN_FROM[c.row])}"
        src_budget = budget_of(Path(c.cnn_from).parent)
        if src_budget is not None and src_budget != c.budget:
            kind += f" at {src_budget} updates/phase"
    return f"{kind}, {c.budget} updates/phase" if c.budget else kind


def to_json(table: Table, dynamics: str, cells: Sequence[Cell], command: str,
            seeds: Sequence[int], budget: int, recipe: str = "paper") -> dict[str, Any]:
    return {"table": table.name, "title": table.title, "dynamics": dynamics,
            "command": command, "seeds": list(seeds), "budget_updates_per_phase": budget,
            "recipe": recipe,
            "param": table.param, "values": list(table.values),
            "cells": [{**dataclasses.asdict(c), "checkpoint": relative_path(Path(c.checkpoint))
                       if c.checkpoint else None} for c in cells]}



__all__ = ["to_json", "to_markdown"]
