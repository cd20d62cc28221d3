"""Train a decentralized controller by imitation of the centralized expert (DAgger).

    vgai train --arch dagnn --comm disk --preset paper --out runs/dagnn_disk
    vgai train --arch vis-grnn --preset ci --out runs/ci_vis_grnn
    vgai train --arch grnn --preset paper --out runs/grnn --updates 3000 --hidden 128

Writes DIR/model.pt, DIR/config.json (flock + train + render, fully resolved), DIR/curve.csv,
DIR/curve.png and DIR/summary.json, and prints a summary table (normalized cost on held-out
seeds 1000, 1001, ...). Re-running the same command on the same DIR resumes an interrupted run
(data generation and training); a different config on an existing DIR is refused.

    vgai train --arch grnn --preset ci --out runs/ci_grnn_ddp --ddp 2       # 2 ranks, torchrun
    torchrun --nproc-per-node 2 -m vgai train --arch grnn --preset ci --out runs/x   # the same
    vgai train --arch vis-grnn --preset paper --out runs/v --workers 2   # episodes as Ray tasks
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import time
from pathlib import Path

from vgai.cli_config import (
    add_config_args,
    add_config_file_args,
    config_from_args,
    config_values,
    print_config,
)
from vgai_train.cluster import add_cluster_args, cluster_from_args
from vgai_train.config import ARCHS, PRESETS, TrainConfig, preset
from vgai_world.core.config import ConfigError, FlockConfig
from vgai_world.render.render_config import RenderConfig
from vgai_world.runtime.paths import check_out_dir

log = logging.getLogger(__name__)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--preset", default="paper", choices=PRESETS,
                   help="paper: the paper's setting; ci: tiny, about a minute on a CPU "
                        "(default paper); --config and flags override its values")
    p.add_argument("--out", type=Path, required=True, help="output (and resume) directory")
    p.add_argument("--ddp", type=int, default=None, metavar="P",
                   help="train on P data-parallel ranks (DistributedDataParallel; gloo on CPU, "
                        "nccl on GPU): this command under `torchrun --standalone "
                        "--nproc-per-node P`; the same global batch and loss curve as P = 1 "
                        "(docs/CLUSTER.md)")
    p.add_argument("--eval", action=argparse.BooleanOptionalAction, default=True,
                   help="score the result on held-out seeds and print the summary table "
                        "(default; --no-eval skips it)")
    add_cluster_args(p, what="collect each round's episodes (expert and DAgger) as Ray tasks "
                             "on a local runtime of N workers (the same data and weights as "
                             "serial, bit for bit)")
    add_config_file_args(p, ("flock", "train", "render"), ignore=("image_shape",))
    add_config_args(p, TrainConfig, defaults="the preset's",
                    title="TrainConfig ([train] section of --config; --arch is required "
                          "unless the file gives it)")
    add_config_args(p, FlockConfig, skip=("seed",), defaults="the preset's",
                    title="FlockConfig ([flock]; the episode seeds are --data-seed's)")
    add_config_args(p, RenderConfig, skip=("degrade", "degrade_seed"), defaults="the preset's",
                    title="RenderConfig ([render]; vision archs; degradations are for vgai eval)")


def resolve(args: argparse.Namespace) -> tuple[FlockConfig, TrainConfig, dict]:
    """(flock, train, render overrides): the preset's, then --config FILE's, then the flags."""
    arch = config_values(args, TrainConfig).get("arch")
    if arch is None:
        raise ConfigError(f"give --arch (one of {', '.join(ARCHS)}), or a --config file with "
                          f"[train] arch")
    comm = config_values(args, FlockConfig).get("comm", FlockConfig.comm)
    flock, train, render = preset(args.preset, arch, comm)
    flock = config_from_args(args, FlockConfig, base=flock.to_dict())
    train = config_from_args(args, TrainConfig, base=train.to_dict())
    render = config_values(args, RenderConfig, base=render)
    return flock, train, render


def _under_torchrun(args: argparse.Namespace) -> int:
    """``--ddp P``: this same command again, as P ranks under torchrun (torch's launcher:
    one process per rank, rendezvous on this machine); its exit status."""
    import subprocess

    argv, skip = [], False
    for a in sys.argv[sys.argv.index("train") + 1:]:
        if skip:
            skip = False
        elif a == "--ddp":
            skip = True
        elif not a.startswith("--ddp="):
            argv.append(a)
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone",
           f"--nproc-per-node={args.ddp}", "-m", "vgai", "train", *argv]
    log.info("data-parallel: %s", " ".join(cmd))
    return subprocess.call(cmd)


def run(args: argparse.Namespace) -> int:
    flock, train, render = resolve(args)
    from vgai_train import ddp
    from vgai_train.run_lock import RunLock
    from vgai_train.trainer import resolve_render, train_run

    if args.print_config:
        print_config(flock, train, render=resolve_render(render) if train.vision else None)
        return 0
    check_out_dir(args.out, "--out")
    cluster = cluster_from_args(args)
    if args.ddp is not None:
        if args.ddp < 1:
            raise ConfigError(f"--ddp {args.ddp}: give the number of ranks, at least 1")
        if "WORLD_SIZE" in os.environ:
            raise ConfigError("--ddp starts torchrun itself: drop it when running under "
                              "torchrun")
        ddp.check(ddp.Ranks(0, args.ddp), train.batch, train.arch.endswith("dagnn"),
                  train.max_rows)
        return _under_torchrun(args)
    t0 = time.monotonic()
    ranks = ddp.from_env()
    if not ranks.main:  # rank 0 holds the lock, writes and scores; the others only train
        logging.getLogger().setLevel(logging.WARNING)
        try:
            train_run(args.out, flock, train, render)
        finally:
            ddp.shutdown(ranks)
        return 0
    with RunLock(args.out):
        try:
            res = train_run(args.out, flock, train, render, cluster=cluster)
        except KeyboardInterrupt:
            print(f"interrupted: rerun the same command to resume (state saved in {args.out})",
                  file=sys.stderr)
            return 130
        finally:
            ddp.shutdown(ranks)
        summary = {"arch": train.arch, "preset": args.preset,
                   "train_wall_s": round(res["wall_s"], 1),
                   "command_wall_s": round(time.monotonic() - t0, 1),
                   "final_train_l1": res["curve"][-1]["loss"] if res["curve"] else None}
        print(f"trained {train.arch} ({args.preset}, {flock.comm}, N={flock.n}) in "
              f"{res['wall_s']:.0f} s -> {args.out}/model.pt")
        if args.eval and train.eval_seeds:
            summary["eval"] = _summary_table(args.out, flock, train, res["meta"])
        (args.out / "summary.json").write_text(json.dumps(summary, indent=1))
    return 0


def _summary_table(out: Path, flock: FlockConfig, train: TrainConfig, meta: dict) -> dict:
    """Score the centralized expert (the reference, normalized cost 1), the local controller
    and the trained one on the held-out seeds; print the table, return its JSON."""
    from vgai_agent.registry import make_controller
    from vgai_train.evaluate import evaluate, format_table, to_json
    from vgai_train.trainer import EVAL_SEED0, image_source

    seeds = list(range(EVAL_SEED0, EVAL_SEED0 + train.eval_seeds))
    ctrls = [make_controller(name, flock) for name in ("centralized", "local")]
    ctrls.append(make_controller(train.arch, flock, out))

    def source():
        return image_source(flock, meta["render"])
    sums = evaluate(flock, ctrls, seeds, image_source=source if train.vision else None)
    print(format_table(sums, flock, len(seeds)))
    return to_json(sums, flock)["controllers"]

__all__ = ["ConfigError", "add_arguments", "resolve", "run"]
