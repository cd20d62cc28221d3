"""Per paper table, how many of our cells are below, within 15 % of, or above the paper's.

    vgai scoreboard                                  # docs/experiments/paper (the default)
    vgai scoreboard --dir runs/experiments/paper     # the tables a vgai experiment just wrote
    vgai scoreboard --dir docs/experiments/published-code
    vgai scoreboard --gaps                           # each vision cell above the band, split
                                                     # into its GNN's cost and seeing's

Reads the tables' JSON (``table-<T>.json``, as vgai experiment writes them) and prints a
Markdown table: VGAI rows and perfect-state rows apart, the training seeds per cell, and each
table's worst cell. The bands and what counts: vgai_train/scoreboard.py. RESULTS.md opens
with this command's output.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--dir", type=Path, default=Path("docs/experiments/paper"),
                   help="folder of table-<T>.json files (default docs/experiments/paper)")
    p.add_argument("--tables", default=None,
                   help="comma list of file stems to read instead of every table-<T>.json, "
                        "e.g. table-II,table-III-cosine")
    p.add_argument("--gaps", action="store_true",
                   help="list every vision cell above the band beside its perfect-state twin "
                        "(the same GNN, column and link model with perfect state): how much "
                        "of the distance is the GNN's and how much is seeing's")


def run(args: argparse.Namespace) -> int:
    from vgai_train.scoreboard import count, gaps, gaps_markdown, load, to_markdown

    stems = [s.strip() for s in args.tables.split(",") if s.strip()] if args.tables else None
    docs = load(args.dir, stems)
    print(gaps_markdown(gaps(docs)) if args.gaps else to_markdown(count(docs)))
    return 0
