"""Put newly scored cells of a table into its published copy (docs/experiments/<setting>/) and
into RESULTS.md, without re-running the cells that are not on this machine.

    vgai experiment V --rows vis-dagnn --columns 1,2 --train-vision   # trains, scores, writes
    python scripts/splice_rows.py V runs/experiments/paper/table-V.json

A table in RESULTS.md is one `vgai experiment` call's Markdown. When a later call scores only
some cells (``--rows``, ``--columns``, ``--comm``), this replaces exactly those cells (same row,
link model and column, and scored; a cell of a row the table has gained since is added) in
docs/experiments/<setting>/table-<T>.json, rewrites its
Markdown from the merged cells with ``to_markdown`` (so the training column and commands stay
what the runner says), and swaps that table's block in RESULTS.md for the new Markdown. The
published block keeps its own command line.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from vgai_train.experiments import TABLES, Cell, to_markdown

ROOT = Path(__file__).resolve().parent.parent


def _cells(doc: dict) -> list[Cell]:
    fields = {f.name for f in dataclasses.fields(Cell)}
    return [Cell(**{k: v for k, v in c.items() if k in fields}) for c in doc["cells"]]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("table", choices=tuple(TABLES))
    ap.add_argument("new", type=Path, nargs="+", help="table JSON(s) of the later call(s)")
    ap.add_argument("--results", type=Path, default=ROOT / "RESULTS.md")
    ap.add_argument("--docs", type=Path, default=ROOT / "docs" / "experiments",
                    help="the published tables, one folder per setting")
    args = ap.parse_args()
    docs = {p: json.loads(p.read_text()) for p in args.new}
    wrong = [str(p) for p, d in docs.items() if d.get("table") != args.table]
    if wrong:
        sys.exit(f"error: {', '.join(wrong)} is not table {args.table}; pass that table's JSON")
    new_cells = [c for d in docs.values() for c in _cells(d) if c.ours is not None]
    dyn = {d["dynamics"] for d in docs.values()}
    if len(dyn) != 1:
        sys.exit(f"error: the new tables mix settings {sorted(dyn)}; splice one at a time")
    dynamics = dyn.pop()
    pub = args.docs / dynamics / f"table-{args.table}.json"
    doc = json.loads(pub.read_text())
    other = [f"{p} ({d.get('seeds')})" for p, d in docs.items() if d.get("seeds") != doc["seeds"]]
    if other:  # one table, one set of evaluation seeds: a mean over others is not its cell
        sys.exit(f"error: {', '.join(other)} scored other seeds than {pub} ({doc['seeds']}); "
                 f"score the new cells on the published table's seeds (--seeds)")
    cells = _cells(doc)
    index = {(c.row, c.comm, c.value): i for i, c in enumerate(cells)}
    table = TABLES[args.table]
    replaced = []
    for c in new_cells:
        i = index.get((c.row, c.comm, c.value))
        if i is None and (c.row not in table.rows or c.comm not in table.comms
                          or c.value not in table.values):
            sys.exit(f"error: table {args.table} has no cell {c.row}/{c.comm}/{c.value}; "
                     "the new table was written by other code, so re-run the whole table")
        if i is None:  # a row added to the table since the published copy was written
            cells.append(c)
        else:
            cells[i] = c
        replaced.append(f"{c.row} {c.comm} {c.value}: {c.ours['normalized_mean']:.2f}")
    order = {v: i for i, v in enumerate(table.comms + table.rows)}  # as the runner writes them
    cells.sort(key=lambda c: (order[c.comm], table.values.index(c.value), order[c.row]))
    doc["cells"] = [dataclasses.asdict(c) for c in cells]
    md = to_markdown(table, dynamics, cells, doc["command"], doc["seeds"])
    pub.write_text(json.dumps(doc, indent=1))
    pub.with_suffix(".md").write_text(md + "\n")
    text = args.results.read_text()
    head = md.splitlines()[0]
    start = text.find("#" + head + "\n")
    if start < 0:
        sys.exit(f"error: {args.results} has no heading {'#' + head!r}")
    end = text.find("\n**Table ", start)  # the block ends where its paragraph starts
    nxt = text.find("\n#### ", start + 1)
    if end < 0 or (0 <= nxt < end):
        end = nxt
    block = "#" + md.rstrip("\n") + "\n"
    args.results.write_text(text[:start] + block + text[end:])
    print("\n".join(replaced) or "nothing scored in the new tables")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
