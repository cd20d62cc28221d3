"""Fill in one of the paper's tables: train what is missing, evaluate, write Markdown + JSON.

    vgai experiment II --dynamics published-code --budget 500
    vgai experiment V --budget 500 --rows local,dagnn,grnn
    vgai experiment IV --comm disk --dry-run          # what exists, what would be trained
    vgai experiment IV --columns 2 --rows vis-dagnn --train-vision   # one column's cells
    vgai experiment IX --rows vgg-dagnn --train-vision --budget 250 --cnn-budget 500
    vgai experiment VIII --seeds 1000:1005            # shipped VGAI under noise and blur
    vgai experiment IX --seeds 1000:1005              # front-end x environment (VGAI cells
                                                      # train only with --train-vision)
    vgai experiment II --columns 3 --rows vis-grnn --train-vision --train-seeds 0:3
                                                      # the headline cell, 3 training seeds
    vgai experiment III --columns 12 --rows vis-dagnn --train-vision --recipe cosine

Every learned cell uses a shipped checkpoint whose training config is the cell's, else a
shipped cell in checkpoints/experiments/<dynamics>/<cell>/ (--ship puts finished ones there), else a
finished run in runs/experiments/<dynamics>/<cell>/, else trains one there at --budget
optimizer updates per phase (perfect-state rows; vision rows only with --train-vision).
Training resumes where an interrupted call stopped and finished cells are skipped; a cell
shared by several tables (e.g. the default column) is trained and scored once. Each column is
evaluated on the held-out seeds against the centralized expert of its own config. Writes
OUT/<dynamics>/table-<T>.md and .json (table-<T>-<recipe>.* for a recipe other than the
paper's) and prints the table. --train-seeds trains each learned cell once per seed (seed 0
is the cell the tables always had) and reports the mean and std across them; a cell that is
a shipped checkpoint (Tables VIII and IX) scores the training seeds its card records.
"""

from __future__ import annotations

import argparse
import json
import logging
import shlex
import sys
import time
from pathlib import Path

from vgai.cli_config import parse_seeds
from vgai_world.core.config import DYNAMICS, ConfigError
from vgai_world.runtime.paths import check_out_dir

log = logging.getLogger(__name__)


def add_arguments(p: argparse.ArgumentParser) -> None:
    from vgai_train.experiments import TABLES, learned_rows, row_names

    p.add_argument("table", choices=tuple(TABLES), help="the paper's table (Roman numeral)")
    p.add_argument("--dynamics", choices=DYNAMICS, default="paper",
                   help="setting: the paper's equations or the published code's offline model "
                        "(docs/CORE.md, 'Two settings'; default paper)")
    p.add_argument("--budget", type=int, default=500,
                   help="optimizer updates per training phase of a cell trained here (the "
                        "shipped perfect-state checkpoints used 2000; default 500)")
    p.add_argument("--cnn-budget", type=int, default=None,
                   help="updates per phase of the CNN + GRNN cell whose CNN a CNN + DAGNN "
                        "cell starts from (default: --budget), e.g. --budget 250 --cnn-budget "
                        "500 for a short DAGNN run on a CNN that has learned")
    p.add_argument("--seeds", type=parse_seeds, default=parse_seeds("1000:1020"),
                   help="held-out evaluation seeds (default 1000:1020)")
    p.add_argument("--validation", action="store_true",
                   help="score on the validation seeds 900:920 instead (for choosing a recipe "
                        "or which training seed ships; the test seeds only report) and write "
                        "table-<T>[-<recipe>]-validation.*")
    p.add_argument("--comm", default=None,
                   help="comma list of link models to run (default: every one the table has)")
    p.add_argument("--rows", default=None,
                   help=f"comma list of rows ({', '.join(row_names())}; default all)")
    p.add_argument("--columns", default=None,
                   help="comma list of the table's columns to run, by value (e.g. 2 for "
                        "v_init = 2, 1,2 for R = 1.0 and 2.0; default all); the table written "
                        "then has only those columns")
    p.add_argument("--train", action=argparse.BooleanOptionalAction, default=True,
                   help="train missing perfect-state cells (default; --no-train only evaluates "
                        "what exists and leaves the rest empty)")
    p.add_argument("--train-vision", action=argparse.BooleanOptionalAction, default=False,
                   help="also train missing VGAI cells (~20-25 min each on one CPU core at "
                        "--budget 500; a CNN + DAGNN cell starts its CNN from its column's "
                        "CNN + GRNN cell, trained first; default off)")
    from vgai_train.cluster import add_cluster_args

    add_cluster_args(p)
    p.add_argument("--ship", action="store_true",
                   help="copy every finished cell of at most 2 MiB (the GRNN and CNN + "
                        "GRNN ones) into checkpoints/experiments/<dynamics>/, where later "
                        "calls find it before runs/")
    p.add_argument("--train-seeds", type=parse_seeds, default=[0],
                   help="training seeds of every learned cell, e.g. 0:3 (default 0); a "
                        "cell reports the mean and std across them beside the per-episode "
                        "spread. A cell that is a shipped checkpoint (Tables VIII and IX) "
                        "scores the seeds its card records (nothing is trained); Table IX's "
                        "other cells have one run per seed, as Tables II-VII's")
    from vgai_train.recipes import RECIPES

    p.add_argument("--recipe", default="paper", choices=tuple(RECIPES),
                   help="training recipe of the vision cells of Tables II-VII "
                        "(vgai_train/recipes.py, docs/LEARNING.md 'Recipes'; default paper, "
                        "the paper's)")
    p.add_argument("--dry-run", action="store_true",
                   help="train and evaluate nothing: show what exists and what would be trained")
    p.add_argument("--out", type=Path, default=Path("runs/experiments"),
                   help="root of the runs, the evaluation cache and the tables")
    p.set_defaults(_learned=learned_rows())


def _list(text: str | None, known, what: str) -> list[str] | None:
    if text is None:
        return None
    out = [s.strip() for s in text.split(",") if s.strip()]
    bad = [s for s in out if s not in known]
    if bad or not out:
        raise ConfigError(f"--{what} {text!r}: use a comma list of {', '.join(known)}")
    return out


def run(args: argparse.Namespace) -> int:
    from vgai_train.cluster import cluster_from_args
    from vgai_train.experiments import TABLES, Runner, row_names, to_json, to_markdown
    from vgai_train.trainer import VALIDATION_SEEDS

    if not args.dry_run:
        check_out_dir(args.out, "--out")
    table = TABLES[args.table]
    if args.validation:
        args.seeds = list(VALIDATION_SEEDS)
    if args.columns is not None:
        table = table.only(args.columns)
    if table.render_param and args.recipe != "paper":
        raise ConfigError(f"Table {table.name} trains the paper recipe only: drop --recipe "
                          f"(Tables II-VII take it)")
    rows = _list(args.rows, tuple(row_names()), "rows")
    comms = _list(args.comm, table.comms, "comm")
    # a vision row trains only with --train-vision (Table IX's rows train as their arch)
    train_rows = (["dagnn", "grnn"] if args.train else []) + (
        ["vis-dagnn", "vis-grnn"] if args.train_vision else [])
    runner = Runner(args.dynamics, args.out, args.budget, args.seeds, train_rows=train_rows,
                    rows=rows, comms=comms, dry_run=args.dry_run, ship=args.ship,
                    cnn_budget=args.cnn_budget, train_seeds=args.train_seeds,
                    recipe=args.recipe)
    t0 = time.monotonic()
    cells = runner.run_on(table, cluster_from_args(args))
    command = "vgai experiment " + shlex.join(sys.argv[2:] if len(sys.argv) > 2 else
                                               [args.table])
    md = to_markdown(table, args.dynamics, cells, command, args.seeds)
    print(md)
    if args.dry_run:
        for c in cells:
            print(f"{c.comm:>5} {c.value!s:>11} {c.row:<10} {c.source}")
            for e in c.per_seed[1:]:
                print(f"{'':>5} {'':>11} {'':<10} training seed {e['seed']}: {e['source']}")
        return 0
    out = args.out / args.dynamics
    out.mkdir(parents=True, exist_ok=True)
    stem = (f"table-{table.name}" + ("" if args.recipe == "paper" else f"-{args.recipe}")
            + ("-validation" if args.validation else ""))
    (out / f"{stem}.md").write_text(md + "\n")
    doc = to_json(table, args.dynamics, cells, command, args.seeds, args.budget, args.recipe)
    doc["train_seeds"] = args.train_seeds
    doc["wall_s"] = round(time.monotonic() - t0, 1)
    doc["trained"] = [{"run": r, "wall_s": round(w, 1)} for r, w in runner.trained]
    doc["shipped"] = runner.shipped
    (out / f"{stem}.json").write_text(json.dumps(doc, indent=1))
    print(f"\nwrote {out}/{stem}.md and .json; trained {len(runner.trained)} "
          f"run(s) in {time.monotonic() - t0:.0f} s", file=sys.stderr)
    return 0
