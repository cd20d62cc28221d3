"""Train a decentralized controller by imitation of the centralized expert (DAgger).

    vgai train --arch dagnn --comm disk --preset paper --out runs/dagnn_disk
    vgai train --arch vis-grnn --preset ci --out runs/ci_vis_grnn
    vgai train --arch grnn --preset paper --out runs/grnn --updates 3000 --hidden 128

Writes DIR/model.pt, DIR/config.json (flock + train + render, fully resolved), DIR/curve.csv,
DIR/curve.png and DIR/summary.json, and prints a summary table (normalized cost on held-out
seeds 1000, 1001, ...). Re-running the same command on the same DIR resumes an interrupted run
(data generation and training); a different config on an existing DIR is refused.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

from vgai.cli_config import add_config_args
from vgai_train.config import ARCHS, PRESETS, TrainConfig, preset
from vgai_world.core.config import COMM_MODELS, ConfigError

FLOCK_FLAGS = {"n": int, "steps": int, "v_init": float, "radius": float, "k_nn": int,
               "gso": str, "loss": float, "knn_symmetry": str}
RENDER_FLAGS = {"width": int, "height": int, "env": str, "gray": str}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--arch", required=True, choices=ARCHS, help="controller to train")
    p.add_argument("--comm", default="disk", choices=COMM_MODELS, help="link model")
    p.add_argument("--preset", default="paper", choices=PRESETS,
                   help="paper: the paper's setting; ci: tiny, about a minute on a CPU")
    p.add_argument("--out", type=Path, required=True, help="output (and resume) directory")
    p.add_argument("--no-eval", action="store_true", help="skip the held-out summary table")
    g = p.add_argument_group("flock overrides (FlockConfig)")
    for name, typ in FLOCK_FLAGS.items():
        g.add_argument(f"--{name.replace('_', '-')}", dest=f"flock_{name}", type=typ)
    g = p.add_argument_group("render overrides (RenderConfig, vision archs)")
    for name, typ in RENDER_FLAGS.items():
        g.add_argument(f"--{name}", dest=f"render_{name}", type=typ)
    add_config_args(p, TrainConfig, skip=("arch",))


def resolve(args: argparse.Namespace):
    flock, train, render = preset(args.preset, args.arch, args.comm)
    fl = {k: getattr(args, f"flock_{k}") for k in FLOCK_FLAGS
          if getattr(args, f"flock_{k}") is not None}
    flock = flock.replace(**fl)
    tr = {f.name: getattr(args, f.name) for f in dataclasses.fields(TrainConfig)
          if f.name != "arch" and getattr(args, f.name, None) is not None}
    train = dataclasses.replace(train, **tr)
    for k in RENDER_FLAGS:
        v = getattr(args, f"render_{k}")
        if v is not None:
            render[k] = v if k != "gray" else v.lower() in ("1", "true", "yes")
    return flock, train, render


def run(args: argparse.Namespace) -> int:
    flock, train, render = resolve(args)
    from vgai_train.trainer import EVAL_SEED0, image_source, resolve_render, train_run

    if args.print_config:
        print(json.dumps({"flock": flock.to_dict(), "train": train.to_dict(),
                          "render": resolve_render(render) if train.vision else None}, indent=2))
        return 0

    t0 = time.monotonic()
    res = train_run(args.out, flock, train, render)
    summary = {"arch": train.arch, "preset": args.preset, "train_wall_s": round(res["wall_s"], 1),
               "command_wall_s": round(time.monotonic() - t0, 1),
               "final_train_l1": res["curve"][-1]["loss"] if res["curve"] else None}
    print(f"trained {train.arch} ({args.preset}, {flock.comm}, N={flock.n}) in "
          f"{res['wall_s']:.0f} s -> {args.out}/model.pt")
    if not args.no_eval and train.eval_seeds:
        from vgai_agent.registry import make_controller
        from vgai_train.evaluate import evaluate, format_table, to_json

        seeds = list(range(EVAL_SEED0, EVAL_SEED0 + train.eval_seeds))
        ctrls = [make_controller("local", flock), make_controller(train.arch, flock, args.out)]
        meta = res["meta"]

        def source():
            return image_source(flock, meta["render"])
        sums = evaluate(flock, ctrls, seeds, image_source=source if train.vision else None)
        print(format_table(sums, flock, len(seeds)))
        summary["eval"] = to_json(sums, flock)["controllers"]
    (args.out / "summary.json").write_text(json.dumps(summary, indent=1))
    return 0


__all__ = ["ConfigError", "add_arguments", "run"]
