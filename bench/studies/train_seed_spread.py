"""How far one training seed moves a table cell: train a cell of `vgai experiment` again with
another training seed (same config, data seed and CNN warm start as the table's cell) and
score it on the table's held-out seeds.

    .venv/bin/python -m bench train_seed_spread II disk 2 vis-dagnn --seed 1   # ~21 min

``vgai experiment ... --train-seeds 0:3`` does this for every cell of a table; this script is
the one-cell form. The run goes to ``<out>/seeds/<setting>/<cell key>/`` (the key ends in
``-seed<S>``); its round 0 (the expert's
episodes, which do not depend on the training seed) is hard-linked from the table's run of the
cell when that exists. The score is cached as the tables' scores are (``Runner.evaluate_column``,
``<out>/seeds/<setting>/eval/``). Prints one JSON line: the run, its seed and its normalized
cost over the seeds.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
from pathlib import Path

from vgai_train import experiments as E
from vgai_world.core.config import DYNAMICS, ConfigError, parse_index_list


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("table", choices=[t for t, v in E.TABLES.items() if not v.render_param])
    ap.add_argument("comm")
    ap.add_argument("value", type=float, help="the column's value, e.g. 2 for K - 1 = 2")
    ap.add_argument("row", choices=E.learned_rows())
    ap.add_argument("--seed", type=int, default=1, help="training seed (the tables use 0)")
    ap.add_argument("--dynamics", choices=DYNAMICS, default="paper")
    ap.add_argument("--budget", type=int, default=500)
    ap.add_argument("--seeds", default="1000:1020", help="held-out seeds (default 1000:1020)")
    ap.add_argument("--out", type=Path, default=Path("runs/experiments"))
    args = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: "
                        "%(message)s")
    table = E.TABLES[args.table]
    if args.comm not in table.comms:
        raise ConfigError(f"comm {args.comm!r}: table {table.name} has {table.comms}")
    value = next((v for v in table.values if float(v) == args.value), None)
    if value is None:
        raise ConfigError(f"value {args.value:g}: table {table.name}'s columns are "
                          f"{table.values}")
    seeds = parse_index_list(args.seeds, "seeds", "START:STOP, e.g. 1000:1020")
    flock, train = E.cell_configs(table, args.dynamics, args.comm, value, args.row, args.budget)
    assert train is not None
    if args.row in E.CNN_FROM:  # the warm start the table's cell had
        tables = E.Runner(args.dynamics, args.out, args.budget, seeds, train_rows=())
        train, why = tables.cnn_warm_start(table, args.comm, value, train)
        if why:
            raise ConfigError(f"{args.row}: {why}; train it with vgai experiment {table.name} "
                              f"--rows {E.CNN_FROM[args.row]} --train-vision")
    train = dataclasses.replace(train, seed=args.seed)
    key = E.cell_key(flock, train)
    runner = E.Runner(args.dynamics, args.out / "seeds", args.budget, seeds, train_rows=(),
                      rows=[args.row], comms=[args.comm])
    run = runner.root / key  # the key names the seed (experiments.cell_key)
    round0 = args.out / args.dynamics / key / "data" / "round0"
    (run / "data" / "round0").mkdir(parents=True, exist_ok=True)
    for f in sorted(round0.glob("*.npz")):
        dst = run / "data" / "round0" / f.name
        if not dst.exists():
            dst.hardlink_to(f)
    runner.train_cell(run, flock, train)
    agg = runner.evaluate_column(flock, {args.row: run})[args.row]
    print(json.dumps({"run": str(run), "seed": args.seed,
                      "normalized_mean": agg["normalized_mean"],
                      "normalized_std": agg["normalized_std"]}))


if __name__ == "__main__":
    try:
        main()
    except ConfigError as e:
        raise SystemExit(f"error: {e}") from None
