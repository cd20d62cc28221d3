"""Roll controllers out in-process on shared initial states and print normalized costs.

    vgai eval --controller centralized,local --n 50 --seeds 0:20
    vgai eval --controller centralized,local --seeds 0:20 --json > eval.json
    vgai eval --controller local --seeds 0:3 --save runs/eval   # trajectory .npz files
    vgai eval --controller local --n 8 --seeds 0:1 --save runs/img --images   # + camera strips
    vgai eval --controller centralized,local,vis-grnn --checkpoint runs/vis_grnn \
        --seeds 1000:1020 --env mountain --degrade noise
    vgai eval --controller centralized,vis-dagnn-disk-f12 --seeds 1000:1020 --workers 2
                                   # one Ray task per seed: the same numbers, in parallel
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from vgai.cli_config import (
    add_config_args,
    add_config_file_args,
    add_controller_args,
    add_defence_args,
    controller_pairs,
    defence_options,
    field_choices,
    flock_config,
    parse_seeds,
    print_config,
    warn_smoke_test,
)
from vgai_agent import zoo
from vgai_agent.registry import is_learned, known_controllers, make_controller
from vgai_train.cluster import add_cluster_args, cluster_from_args
from vgai_train.evaluate import EvalSpec, evaluate, evaluate_tasks, format_table, to_json
from vgai_world.core.config import ConfigError, FlockConfig
from vgai_world.render.render_config import RenderConfig
from vgai_world.runtime.paths import check_out_dir
from vgai_world.runtime.runtime_config import check_run_size


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_controller_args(p, "centralized,local", many=True,
                        controller_help=f"known: {', '.join(known_controllers())}; all share "
                                        f"the same initial states")
    add_defence_args(p)  # on every learned controller of the list
    p.add_argument("--seeds", type=parse_seeds, default=parse_seeds("0:20"),
                   help="START:STOP or a comma list (default 0:20: the seeds training draws "
                        "its episodes from, which a trained controller has seen; the held-out "
                        "test seeds of the tables and cards are 1000:1020, validation 900:920)")
    p.add_argument("--save", type=Path, default=None, help="write trajectory .npz files here")
    p.add_argument("--images", action=argparse.BooleanOptionalAction, default=False,
                   help="with --save, store each step's rendered camera strips (uint8, compressed)")
    p.add_argument("--json", action=argparse.BooleanOptionalAction, default=False,
                   help="print one JSON document on stdout")
    p.add_argument("--threads", type=int, default=1,
                   help="torch threads for learned controllers (default 1, as in every agent "
                        "process: a vision controller's cost depends on it in the third digit, "
                        "and the shipped cards and RESULTS.md were computed with 1)")
    render = field_choices(RenderConfig)
    p.add_argument("--env", choices=render["env"], default=None,
                   help="rendered environment for vision controllers and --images (default: "
                        "the checkpoint's, else plain)")
    p.add_argument("--degrade", choices=render["degrade"], default=None,
                   help="test-time visual degradation (paper VI-E): N(0, 100) noise or 5x5 blur")
    add_cluster_args(p)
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
    cluster = cluster_from_args(args)
    controllers, specs = [], []
    for name, ckpt in pairs:
        controllers.append(make_controller(name, cfg, checkpoint=ckpt,
                                           **(defences if is_learned(name) else {})))
        # a worker builds from the spec: the DIR itself, a shipped name resolved here
        specs.append((name, None if ckpt is None else str(zoo.resolve(ckpt).resolve())))
        warn_smoke_test(name, ckpt)
    if args.threads < 1:
        raise ConfigError(f"--threads must be at least 1 (got {args.threads})")
    if args.images and args.save is None:
        raise ConfigError("--images stores images in trajectory files: add --save DIR")
    if args.save is not None:
        check_out_dir(args.save, "--save")
    # every controller and the expert roll out side by side, each with the world's records
    check_run_size(cfg, fraction=0.5 / (len(controllers) + 1))
    from vgai_world.render.scene import use_radio_scene

    use_radio_scene(cfg.link_model.terrain.enabled, args.env)  # what blocks the radio
    if cluster.enabled:  # one task per seed; each worker builds what the spec names
        spec = EvalSpec(cfg.to_dict(), tuple(specs), args.env, args.degrade, args.images,
                        args.threads, None if args.save is None else str(args.save.resolve()),
                        learned_options=tuple(defences.items()))
        summaries = evaluate_tasks(spec, args.seeds, cluster)
    else:
        from vgai_train.checkpoint import image_sources  # torch: for vision or --images

        sources = image_sources(cfg, controllers, env=args.env, degrade=args.degrade,
                                keep_images=args.images)
        summaries = evaluate(cfg, controllers, args.seeds, save_dir=args.save,
                             keep_images=args.images, sources=sources, threads=args.threads)
    if args.json:
        print(json.dumps(to_json(summaries, cfg), indent=1))
    else:
        print(format_table(summaries, cfg, len(args.seeds)))
    return 0
