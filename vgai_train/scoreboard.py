"""The scoreboard: per paper table, how many of our cells sit below, within 15 % of, or above
the paper's number (``vgai scoreboard``), read from the tables' JSON (``vgai experiment``).

A cell counts when both numbers exist: ours (``cells[].ours.normalized_mean``) and the paper's
(a number; the paper's '—' and bounds such as '> 4' do not count). Bands, with r = ours /
paper:

* **below**: r < 1, better than the paper;
* **within**: 1 <= r <= 1 + ``TOLERANCE``;
* **above**: r > 1 + ``TOLERANCE``.

The vision (VGAI) rows and the perfect-state rows are counted apart; the position-based row
is left out (it has no learning to compare). ``seeds`` gives the range of training seeds per
cell (``ours.train_seeds``, 1 for a single run).

``gaps`` splits each vision cell above the band into what its GNN costs and what seeing costs:
its *twin* is the same GNN with perfect state in the same table, link model and column (or,
where the perfect-state row has one column only, as Table III's does, that one), and its
*perception excess* is the vision cell's cost minus its twin's, ours beside the paper's. A
twin at or below the paper's with an excess several times the paper's puts the distance in
the images and the CNN, not in the GNN, the expert or the dynamics.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vgai_train.experiments.rows import REFERENCE_ROW, sees_images
from vgai_world.core.config import ConfigError

TOLERANCE = 0.15
"""The issue's bar: a cell 'matches' the paper within 15 % above its number, or below it."""
ROMAN = ("II", "III", "IV", "V", "VI", "VII", "VIII", "IX")


@dataclass
class Line:
    """One table's count, for one kind of row (vision or perfect state)."""

    table: str
    kind: str
    below: int = 0
    within: int = 0
    above: int = 0
    seeds: list[int] = field(default_factory=list)
    """Training seeds of each counted cell."""
    worst: tuple[float, str] | None = None
    """(ours / paper, 'row comm value') of the cell farthest above the paper."""

    @property
    def cells(self) -> int:
        return self.below + self.within + self.above

    def add(self, ratio: float, where: str, seeds: int) -> None:
        if ratio < 1.0:
            self.below += 1
        elif ratio <= 1.0 + TOLERANCE:
            self.within += 1
        else:
            self.above += 1
        self.seeds.append(seeds)
        if self.worst is None or ratio > self.worst[0]:
            self.worst = (ratio, where)


def kind_of(row: str) -> str | None:
    """'vision', 'state', or None for the rows the board leaves out."""
    if sees_images(row):  # Table IX's front-ends included
        return "vision"
    return None if row == REFERENCE_ROW else "state"


def count(docs: Iterable[dict[str, Any]]) -> list[Line]:
    """One Line per (table, kind) present in ``docs`` (tables' JSON), in the paper's order."""
    lines: dict[tuple[str, str], Line] = {}
    for doc in docs:
        for c in doc.get("cells", []):
            kind, paper, ours = kind_of(c["row"]), c.get("paper"), c.get("ours")
            if kind is None or ours is None or not isinstance(paper, int | float) or paper <= 0:
                continue
            line = lines.setdefault((doc["table"], kind), Line(doc["table"], kind))
            line.add(ours["normalized_mean"] / paper, f"{c['row']} {c['comm']} {c['value']}",
                     int(ours.get("train_seeds", 1)))
    order = {t: i for i, t in enumerate(ROMAN)}
    return sorted(lines.values(), key=lambda ln: (ln.kind != "vision", order.get(ln.table, 99)))


@dataclass
class Gap:
    """One vision cell above the band, with its perfect-state twin (None: the table has none)."""

    table: str
    where: str
    ours: float
    paper: float
    twin_ours: float | None = None
    twin_paper: float | None = None

    @property
    def excess(self) -> tuple[float, float] | None:
        """(ours, the paper's) perception excess: vision cost minus the twin's."""
        if self.twin_ours is None or self.twin_paper is None:
            return None
        return self.ours - self.twin_ours, self.paper - self.twin_paper


def twin_row(row: str) -> str:
    """The perfect-state row with a vision row's GNN (``vis-grnn`` -> ``grnn``)."""
    return "dagnn" if row.endswith("dagnn") else "grnn"


def gaps(docs: Iterable[dict[str, Any]]) -> list[Gap]:
    """Every vision cell of ``docs`` above the band, worst first, with its twin's numbers."""
    out = []
    for doc in docs:
        state: dict[tuple[str, str], dict[Any, tuple[float, float]]] = {}
        for c in doc.get("cells", []):
            if (kind_of(c["row"]) == "state" and c.get("ours")
                    and isinstance(c.get("paper"), int | float)):
                state.setdefault((c["row"], c["comm"]), {})[c["value"]] = (
                    c["ours"]["normalized_mean"], c["paper"])
        for c in doc.get("cells", []):
            paper, ours = c.get("paper"), c.get("ours")
            if (kind_of(c["row"]) != "vision" or ours is None
                    or not isinstance(paper, int | float) or paper <= 0):
                continue
            mean = ours["normalized_mean"]
            if mean <= paper * (1.0 + TOLERANCE):
                continue
            cols = state.get((twin_row(c["row"]), c["comm"]), {})
            twin = cols.get(c["value"]) or (next(iter(cols.values())) if len(cols) == 1
                                             else None)
            out.append(Gap(doc["table"], f"{c['row']} {c['comm']} {c['value']}", mean, paper,
                           *(twin or (None, None))))
    return sorted(out, key=lambda g: -g.ours / g.paper)


def gaps_markdown(found: Sequence[Gap]) -> str:
    """The gaps as a Markdown table, then one line of totals."""
    out = ["| table | cell | ours / paper | ratio | perfect-state twin, ours / paper | "
           "perception excess, ours / paper | excess ratio |", "|---|---|---|---|---|---|---|"]
    ratios, gnn_ok = [], 0
    for g in found:
        ex = g.excess
        twin = f"{g.twin_ours:.2f} / {g.twin_paper:.2f}" if ex else "—"
        excess = f"{ex[0]:.2f} / {ex[1]:.2f}" if ex else "—"
        factor = ""
        if ex and ex[1] > 0:
            ratios.append(ex[0] / ex[1])
            factor = f"{ex[0] / ex[1]:.1f}×"
        if ex and g.twin_ours <= g.twin_paper * (1.0 + TOLERANCE):
            gnn_ok += 1
        out.append(f"| {g.table} | {g.where} | {g.ours:.2f} / {g.paper:.2f} | "
                   f"{g.ours / g.paper:.2f} | {twin} | {excess} | {factor} |")
    with_twin = sum(g.excess is not None for g in found)
    median = sorted(ratios)[len(ratios) // 2] if ratios else float("nan")
    out.append("")
    out.append(f"{len(found)} vision cells above the band; {with_twin} have a perfect-state "
               f"twin, and in {gnn_ok} of them the twin is within 15 % of the paper's or below "
               f"it; the median perception excess is {median:.1f}× the paper's.")
    return "\n".join(out)


def load(folder: Path, stems: Sequence[str] | None = None) -> list[dict[str, Any]]:
    """The tables' JSON in ``folder`` (``table-<T>.json``, the paper recipe's), or ``stems``."""
    paths = ([folder / f"{s}.json" for s in stems] if stems else
             [folder / f"table-{t}.json" for t in ROMAN if (folder / f"table-{t}.json").is_file()])
    if not paths:
        raise ConfigError(f"{folder}: no table-<T>.json here; pass the folder vgai experiment "
                          f"wrote (--out/<dynamics>, e.g. docs/experiments/paper)")
    docs = []
    for p in paths:
        try:
            docs.append(json.loads(p.read_text()))
        except (OSError, json.JSONDecodeError) as e:
            raise ConfigError(f"{p}: not a table's JSON ({e}); rewrite it with vgai "
                              f"experiment") from None
    return docs


def to_markdown(lines: Sequence[Line]) -> str:
    head = ["| table | rows | cells | below the paper | within 15 % | above | training seeds "
            "per cell | worst cell (ours / paper) |", "|---|---|---|---|---|---|---|---|"]
    out = list(head)
    totals: dict[str, Line] = {}
    for ln in lines:
        out.append(_row(ln.table, ln))
        tot = totals.setdefault(ln.kind, Line("all", ln.kind))
        tot.below, tot.within, tot.above = (tot.below + ln.below, tot.within + ln.within,
                                            tot.above + ln.above)
        tot.seeds += ln.seeds
        if ln.worst and (tot.worst is None or ln.worst[0] > tot.worst[0]):
            tot.worst = (ln.worst[0], f"{ln.table}: {ln.worst[1]}")
    out += [_row("**all**", t) for t in totals.values()]
    return "\n".join(out)


def _row(name: str, ln: Line) -> str:
    lo, hi = min(ln.seeds), max(ln.seeds)
    seeds = f"{lo}" if lo == hi else f"{lo}–{hi} ({sum(s > 1 for s in ln.seeds)} cells > 1)"
    worst = f"{ln.worst[1]}: {ln.worst[0]:.2f}" if ln.worst else ""
    kind = "VGAI" if ln.kind == "vision" else "perfect state"
    return (f"| {name} | {kind} | {ln.cells} | {ln.below} | {ln.within} | {ln.above} | {seeds} "
            f"| {worst} |")


__all__ = ["TOLERANCE", "Gap", "Line", "count", "gaps", "gaps_markdown", "kind_of", "load",
           "to_markdown", "twin_row"]
