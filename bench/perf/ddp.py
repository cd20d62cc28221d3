"""Data-parallel training speed: `vgai train --ddp 2` against one process, updates per second.

    .venv/bin/python -m bench ddp                       # GRNN, paper flock (N = 50)
(rows: one process on 1 and on 2 torch threads, and 2 ranks of 1 thread each)
    .venv/bin/python -m bench ddp --arch vis-grnn --batch 2 \
        --data-from runs/experiments/paper/disk-vis-grnn-u500-pretrained   # its rendered data

Both runs train the same config on the same data (the second run's data directory is a copy of
the first's; ``--data-from RUN`` trains RUN's config (``--config RUN/config.json``, the flags
here on top) from RUN's round-0 data, hard-linked, for a vision config whose rendering would
take minutes), so neither renders or rolls out during the
measurement; the rate is taken from
the training curve's wall-clock column between its first and last row of phase 0, i.e. pure
updates (sampling, forward, backward, all-reduce, Adam). `--rounds 0`: one phase.
"""

from __future__ import annotations

import argparse
import csv
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def train(out: Path, args: argparse.Namespace, *extra: str, threads: int = 1) -> float:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    cfg = [] if args.data_from is None else ["--config", str(args.data_from / "config.json")]
    cmd = [sys.executable, "-m", "vgai", "train", "--arch", args.arch, "--preset", args.preset,
           *cfg,
           "--updates", str(args.updates), "--rounds", "0", "--log-every", "20", "--no-eval",
           "--batch", str(args.batch), "--threads", str(threads), "--out", str(out), *extra]
    r = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(r.stderr[-2000:])
    with open(out / "curve.csv") as f:
        rows = [row for row in csv.DictReader(f) if row["phase"] == "0"]
    du = int(rows[-1]["update"]) - int(rows[0]["update"])
    return du / (float(rows[-1]["wall_s"]) - float(rows[0]["wall_s"]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arch", default="grnn")
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--updates", type=int, default=200)
    ap.add_argument("--batch", type=int, default=4)
    ap.add_argument("--data-from", type=Path, default=None, metavar="RUN",
                    help="a finished run: train its config on its round-0 data")
    args = ap.parse_args()
    print(f"`{' '.join(['python', *sys.argv])}`")
    with tempfile.TemporaryDirectory(prefix="vgai_bench_ddp_") as d:
        one, two = Path(d) / "p1", Path(d) / "p2"
        if args.data_from is not None:
            src = args.data_from / "data" / "round0"
            (one / "data" / "round0").mkdir(parents=True)
            for f in src.glob("*.npz"):
                os.link(f, one / "data" / "round0" / f.name)
        r1 = train(one, args)
        shutil.copytree(one / "data", two / "data")
        r2 = train(two, args, "--ddp", "2")
        both = Path(d) / "p1t2"
        shutil.copytree(one / "data", both / "data")
        r1t2 = train(both, args, threads=2)
    print(f"\n| {args.arch} ({args.preset}), global batch {args.batch} | updates/s | "
          f"speed-up |")
    print("|---|---|---|")
    print(f"| one process, 1 torch thread | {r1:.2f} | 1.00x |")
    print(f"| one process, 2 torch threads | {r1t2:.2f} | {r1t2 / r1:.2f}x |")
    print(f"| --ddp 2, 1 torch thread per rank | {r2:.2f} | {r2 / r1:.2f}x |")


if __name__ == "__main__":
    main()
