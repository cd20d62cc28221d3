"""Run the world process (physics, observations, the radio) of one distributed run.

    vgai world --run r1 --n 8 --steps 100 --listen tcp/127.0.0.1:7447 --out runs/r1
    vgai world --run r1 --config runs/r1/config.json --connect tcp/router:7447 --out /data/r1
    vgai world --run r1 --n 8 --listen tcp/127.0.0.1:7447 --acl secrets/r1/router/zenoh.json5

With ``--listen`` the world's own session is the router; ``--acl`` (the router config of
``vgai secure init``) makes that router authenticate every client and enforce the run's access
control (docs/RUNTIME.md, "Trust model"), as ``vgai swarm`` does by default.

It waits for agents 0..N-1 (``vgai agent``) to appear, runs the lockstep protocol of
docs/RUNTIME.md, writes trajectory.npz, links.npz and summary.json to --out, and exits.
Exit status 3: the agents did not appear in time (--start-timeout for the first one, then
--wait-timeout without a new one).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import time
from pathlib import Path

from vgai.cli_config import (
    add_config_args,
    add_config_file_args,
    add_controller_args,
    config_from_args,
    flock_config,
    print_config,
    resolve_controller_args,
)
from vgai_agent.architectures import is_vision
from vgai_world.core.config import ConfigError, FlockConfig
from vgai_world.runtime.runtime_config import RuntimeConfig, check_run_size
from vgai_world.runtime.transport import add_endpoint_args, endpoints_from_args, open_session

log = logging.getLogger(__name__)


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_controller_args(p, "remote",
                        controller_help="the agents' controller, recorded in the trajectory; a "
                                        "vision one turns on --images",
                        checkpoint_help="the world renders with the RenderConfig it was "
                                        "trained on (its config.json; no weights are loaded)")
    p.add_argument("--render", default=None, metavar="JSON",
                   help='RenderConfig fields as JSON, e.g. \'{"width": 16, "height": 12}\' '
                        "(over the checkpoint's)")
    p.add_argument("--out", type=Path, default=None, help="write the run's files here")
    p.add_argument("--summary-json", action=argparse.BooleanOptionalAction, default=False,
                   help="print the run summary as one JSON document on stdout")
    add_config_file_args(p, ("flock", "runtime"), ignore=("train", "render", "image_shape"))
    add_endpoint_args(p, default_mode="router")
    p.add_argument("--acl", type=Path, default=None, metavar="FILE",
                   help="router mode: access control, the router/zenoh.json5 that `vgai secure "
                        "init` writes (every client then needs its --credentials)")
    add_config_args(p, RuntimeConfig)
    add_config_args(p, FlockConfig)


def image_source(cfg: FlockConfig, checkpoint: Path | None, render: str | None):
    """The world's camera renderer, configured like the checkpoint's training run
    (``vgai_train.checkpoint.render_config``), with ``--render`` JSON fields on top."""
    from vgai_train.checkpoint import make_images

    try:
        overrides = json.loads(render) if render else {}
    except json.JSONDecodeError as e:
        raise ConfigError(f"--render {render!r} is not JSON ({e})") from None
    return make_images(checkpoint, cfg, **overrides)


def run(args: argparse.Namespace) -> int:
    from vgai_world.runtime.paths import check_out_dir
    from vgai_world.runtime.world_node import RunTaken, WorldNode

    cfg = flock_config(args)
    resolve_controller_args(args, cfg.comm)  # a shipped name or default: render for its weights
    rcfg = config_from_args(args, RuntimeConfig,
                            images=True if is_vision(args.controller) else None)
    if args.print_config:
        print_config(cfg, rcfg)
        return 0
    if args.out is not None:  # before the run, not after the episode: nothing is lost
        check_out_dir(args.out, "--out")
    check_run_size(cfg)
    if not args.listen and not args.connect:
        args.listen = ["tcp/127.0.0.1:7447"]
    ep = endpoints_from_args(args, default_mode="router")
    if args.acl is not None:
        ep = dataclasses.replace(ep, acl=args.acl)
    images = image_source(cfg, args.checkpoint, args.render) if rcfg.images else None
    if cfg.link_model.terrain.enabled:  # the scene that blocks the radio: --render's env
        from vgai_world.render.scene import use_radio_scene

        try:
            env = (json.loads(args.render) if args.render else {}).get("env")
        except (json.JSONDecodeError, AttributeError):
            raise ConfigError(f"--render {args.render!r}: give a JSON object") from None
        use_radio_scene(True, env)
    t_start = time.perf_counter()

    def progress(t: int, total: int) -> None:
        if t == total or t % max(1, total // 10) == 0:
            rate = t / (time.perf_counter() - node.t_run)
            log.info("run %s: step %d/%d (%.1f steps/s)", rcfg.run, t, total, rate)

    with open_session(ep) as session:
        node = WorldNode(session, cfg, rcfg, controller=args.controller, images=images,
                         checkpoint=None if args.checkpoint is None else str(args.checkpoint),
                         progress=progress)
        try:
            result = _drive(node, ep, rcfg, cfg)
        except RunTaken as e:
            raise ConfigError(str(e)) from None
        if result is None:
            return 3
        t_run = node.t_run
    summary = dict(result.summary(), wall_s=time.perf_counter() - t_start,
                   run_s=time.perf_counter() - t_run)
    log.info("run %s done: cost %.4g, counters %s", rcfg.run, summary["cost"], result.counters)
    if args.out is not None:
        result.save(args.out, cfg, rcfg)
    if args.summary_json:
        print(json.dumps(summary))
    return 0


def _drive(node, ep, rcfg, cfg):
    """Declare, wait for the agents, run; the WorldResult, or None when agents are missing."""
    from vgai_world.runtime.world_node import AgentsMissing

    with node as world:
        log.info("world of run %s up (%s %s); waiting for %d agents", rcfg.run, ep.mode,
                 ep.listen or ep.connect, cfg.n)
        try:
            world.wait_for_agents()
        except AgentsMissing as e:
            log.error("%s", e)
            return None
        node.t_run = time.perf_counter()
        return world.run()
