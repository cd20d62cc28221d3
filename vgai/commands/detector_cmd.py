"""The drone detector of the ``--cnn detector`` front-end: render its data, train, score, ship.

    vgai detector data --out runs/detector                 # segmentation-labelled renders
    vgai detector train --out runs/detector --threads 1     # renders what is missing, resumes
    vgai detector eval --out runs/detector                  # AP@0.5, P / R per environment
    vgai detector ship --out runs/detector                  # -> checkpoints/detector/ + card

Rerunning ``train`` on the same --out resumes it (the same flags; --threads and --log-every may
change, and a larger --updates trains on). ``eval`` prints the held-out table and writes
OUT/eval.json; ``ship`` copies the weights into the model zoo's ``detector/`` folder with
card.json and README.md.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

from vgai.cli_config import add_config_args, config_from_args


def add_arguments(p: argparse.ArgumentParser) -> None:
    from vgai_train.detector import DetectorConfig

    p.add_argument("action", choices=("data", "train", "eval", "ship"),
                   help="data: render and label; train: data + training (resumable); eval: "
                        "held-out scores; ship: copy into checkpoints/detector/ with a card")
    p.add_argument("--out", type=Path, default=Path("runs/detector"),
                   help="run folder: data/, train_state.pt, detector.pt (default "
                        "runs/detector)")
    add_config_args(p, DetectorConfig, title="DetectorConfig (a resumed run needs the same "
                                             "values but --threads, --log-every and "
                                             "--updates; eval and ship read OUT/config.json)")


def _config(args: argparse.Namespace):
    from vgai_train.detector import DetectorConfig

    saved = args.out / "config.json"
    base = json.loads(saved.read_text()) if saved.is_file() else None
    return config_from_args(args, DetectorConfig, base=base)


def run(args: argparse.Namespace) -> int:
    from vgai_train import detector as det

    cfg = _config(args)
    if args.action == "data":
        det.make_data(cfg, args.out / "data")
        print(f"detector data in {args.out / 'data'}")
    elif args.action == "train":
        path = det.train(cfg, args.out, command="vgai " + shlex.join(sys.argv[1:]))
        print(f"wrote {path}")
    elif args.action == "eval":
        res = det.evaluate(cfg, args.out / "data", args.out / "detector.pt")
        (args.out / "eval.json").write_text(json.dumps(res, indent=1))
        print(det.format_eval(res))
    else:
        dest = det.ship(args.out)
        print(f"shipped {dest}")
    return 0
