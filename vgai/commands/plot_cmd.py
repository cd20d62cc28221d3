"""Plot one test trajectory per controller, positions and velocities at several instants
(the paper's Fig. 8), as a PNG.

    vgai plot --controller local,vis-grnn --checkpoint runs/vis_grnn --seed 1000 --out fig8.png
    vgai plot --controller local,dagnn --checkpoint runs/dagnn --instants 0,10,50,100

Learned controllers take their --checkpoint in the order they are listed; the flock config
(N, link model, ...) is the first checkpoint's (as for ``vgai eval``), then --config FILE's, then
the flags': a flag given on the command line always wins, even when it equals the default.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from vgai.cli_config import (
    add_config_args,
    add_config_file_args,
    add_controller_args,
    add_defence_args,
    controller_pairs,
    defence_options,
    flock_config,
    print_config,
    warn_smoke_test,
)
from vgai_agent.registry import is_learned, known_controllers, make_controller
from vgai_train.plotting import trajectory_snapshots
from vgai_world.core.config import ConfigError, FlockConfig
from vgai_world.core.rollout import rollout
from vgai_world.runtime.paths import check_out_file


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_controller_args(p, "local", many=True,
                        controller_help=f"known: {', '.join(known_controllers())}; one panel "
                                        f"each")
    add_defence_args(p)  # on every learned controller of the list
    p.add_argument("--seed", type=int, default=1000, help="episode seed (default 1000, held out)")
    p.add_argument("--instants", default="0,10,50,100", help="steps to draw, comma list")
    p.add_argument("--out", type=Path, required=True, help="PNG path")
    add_config_file_args(p, ("flock",), ignore=("train", "render", "image_shape"))
    add_config_args(p, FlockConfig, skip=("seed",),
                    defaults="the first checkpoint's, else the paper's")


def run(args: argparse.Namespace) -> int:
    pairs = controller_pairs(args)
    defences = defence_options(args, [name for name, _ in pairs])
    cfg = flock_config(args, checkpoint=next((c for _, c in pairs if c is not None), None))
    if args.print_config:
        print_config(cfg)
        return 0
    check_out_file(args.out, "--out")
    instants = [int(x) for x in args.instants.split(",") if x]
    if not instants or max(instants) > cfg.steps or min(instants) < 0:
        raise ConfigError(f"--instants {args.instants}: steps in [0, {cfg.steps}]")
    panels = {}
    for name, ckpt in pairs:  # a learned name without a checkpoint: the shipped default
        ctrl = make_controller(name, cfg, checkpoint=ckpt,
                               **(defences if is_learned(name) else {}))
        warn_smoke_test(name, ckpt)
        images = None
        if ctrl.needs_images:
            from vgai_train.checkpoint import make_images

            images = make_images(ctrl, cfg)
        traj = rollout(cfg, ctrl, args.seed, images=images)
        panels[f"{name}, cost {traj.cost:.4g}"] = (traj.positions, traj.velocities)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    trajectory_snapshots(args.out, panels, instants)
    print(f"wrote {args.out}")
    return 0
