"""Run one or more agents of a distributed run in this OS process (one shared Zenoh session).

    vgai agent --run r1 --id 3 --n 8 --connect tcp/127.0.0.1:7447
    vgai agent --run r1 --ids 0:25 --config runs/r1/config.json --controller dagnn \\
        --checkpoint runs/ci/dagnn --connect tcp/router:7447
    vgai agent --run r1 --id auto --config world --connect tcp/router:7447   # no access control

Each agent subscribes only to its own obs and inbox keys and publishes only its action and
outbox (docs/RUNTIME.md). The process exits when the world finishes or goes away.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import threading
from contextlib import ExitStack
from pathlib import Path

from vgai.cli_config import (
    add_config_args,
    add_config_file_args,
    add_controller_args,
    add_defence_args,
    defence_options,
    flock_config,
    positive_float,
    print_config,
    resolve_controller_args,
)
from vgai_world.core.config import ConfigError, FlockConfig
from vgai_world.runtime.paths import check_out_file
from vgai_world.runtime.processes import EXIT_DELAY_HELP, catch_stop_signals, hold
from vgai_world.runtime.protocol import ProtocolError, check_run
from vgai_world.runtime.transport import add_endpoint_args, endpoints_from_args, open_session

log = logging.getLogger(__name__)


def add_arguments(p: argparse.ArgumentParser) -> None:
    ids = p.add_mutually_exclusive_group(required=True)
    ids.add_argument("--id", default=None,
                     help="the agent index I, or 'auto': claim a free one from the world "
                          "(runs without access control: under it a host's ids are its "
                          "credentials', give --ids)")
    ids.add_argument("--ids", default=None, help="agent ids: START:STOP or a comma list")
    p.add_argument("--run", default="vgai", help="run id (the world's --run)")
    add_controller_args(p, "local",
                        controller_help="a decentralized one, or ros2: the drones are flown by "
                                        "an external ROS 2 node's geometry_msgs/msg/Twist on "
                                        "/vgai/drone_<i>/cmd (docs/ROS2.md)")
    add_defence_args(p)
    p.add_argument("--ros2-domain", type=int, default=0, metavar="ID",
                   help="--controller ros2: the commanding node's ROS_DOMAIN_ID (default 0)")
    p.add_argument("--ros2-stale", type=positive_float, default=None, metavar="SECONDS",
                   help="--controller ros2: a command older than this no longer flies the "
                        "drone, the world applies its fallback (default ros2_cmd.STALE_S, 1)")
    p.add_argument("--world-timeout", type=float, default=120.0,
                   help="seconds to wait for the world before giving up (default 120)")
    p.add_argument("--quiet", action=argparse.BooleanOptionalAction, default=False,
                   help="log warnings and errors only")
    add_config_file_args(p, ("flock",), ignore=("train", "render", "image_shape", "runtime"),
                         help="config FILE (TOML or JSON; a [flock] section, e.g. a run's "
                              "config.json, or FlockConfig fields); flags override its values. "
                              "`--config world` asks the world for it (world/config)")
    p.add_argument("--exit-delay", type=float, default=0.0, metavar="SECONDS",
                   help=EXIT_DELAY_HELP)
    p.add_argument("--vectorize", action=argparse.BooleanOptionalAction, default=True,
                   help="step this host's agents in one vectorized call where the controller "
                        "has one (local and every learned controller: AgentBatch, "
                        "docs/RUNTIME.md); --no-vectorize: one per-agent policy call each "
                        "(the same trajectory, to float rounding for a CNN)")
    p.add_argument("--profile", type=Path, default=None, metavar="JSON",
                   help="write where this host's time went (ms per lockstep round of each "
                        "phase, AgentHost.profile) to this file when the run ends")
    p.add_argument("--counters", type=Path, default=None, metavar="JSON",
                   help="write this host's final counters (inputs malformed, stale, rejected, "
                        "duplicate; policy_error) to this file when it stops (vgai swarm sums "
                        "them into its summary)")
    p.add_argument("--newest-only", action=argparse.BooleanOptionalAction, default=False,
                   help="act on the newest complete step only, skipping any backlog (the "
                        "world's --realtime mode; vgai swarm --realtime passes it)")
    add_endpoint_args(p, default_mode="client")
    add_config_args(p, FlockConfig)


def run(args: argparse.Namespace) -> int:
    # One thread per agent process: set before anything imports torch.
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    from vgai_agent.node import config_mismatch, fetch_world_config, parse_ids
    from vgai_agent.registry import make_controller

    if args.quiet:
        logging.getLogger().setLevel(logging.WARNING)
    for opt in ("profile", "counters"):
        if getattr(args, opt) is not None:
            check_out_file(getattr(args, opt), f"--{opt}")
    from_world = args.config is not None and str(args.config) == "world"
    if from_world:
        args.config = None
    cfg = flock_config(args)
    if args.print_config and not from_world:
        print_config(cfg)
        return 0
    defences = defence_options(args, [args.controller])  # before a session opens
    auto = args.id == "auto"
    try:
        check_run(args.run)
        if not auto:
            parse_ids(args.id if args.id is not None else args.ids)
    except (ValueError, ProtocolError) as e:
        raise ConfigError(str(e)) from None
    if not args.listen and not args.connect:
        args.connect = ["tcp/127.0.0.1:7447"]
    ep = endpoints_from_args(args, default_mode="client")
    with open_session(ep) as session:
        # config handshake: the world's config is the run's; a host built from another one
        # (e.g. another N or seed) would act on a world it does not model, so it refuses
        try:
            doc = fetch_world_config(session, args.run, timeout=args.world_timeout)
        except TimeoutError as e:
            raise ConfigError(str(e)) from None
        if from_world:
            cfg = flock_config(args, base=doc["flock"])
            log.info("using the world's config of run %s (n=%d)", args.run, cfg.n)
            if args.print_config:
                print_config(cfg)
                return 0
        world_cfg = json.loads(json.dumps(FlockConfig.from_dict(doc["flock"]).to_dict()))
        diff = config_mismatch(json.loads(json.dumps(cfg.to_dict())), world_cfg)
        if diff:
            what = ", ".join(f"{k} (here {cfg.to_dict().get(k)!r}, world {world_cfg.get(k)!r})"
                             for k in diff)
            raise ConfigError(f"this host's config differs from the world's of run {args.run!r} "
                              f"in {what}; start it with the world's --config file or "
                              f"`--config world`")
        try:
            ids = [] if auto else parse_ids(args.id if args.id is not None else args.ids, cfg.n)
        except ValueError as e:
            raise ConfigError(str(e)) from None
        stop = threading.Event()
        with ExitStack() as stack:
            if args.controller == "ros2":
                ctrl = _ros2_controller(session, args, cfg, ids, auto, stack)
            else:
                resolve_controller_args(args, cfg.comm)  # the weights the world renders for
                ctrl = make_controller(args.controller, cfg, checkpoint=args.checkpoint,
                                       **defences)
            rc = _host(session, args, cfg, ctrl, ids, auto, stop)
    hold(args.exit_delay, stop)
    return rc


def _ros2_controller(session, args: argparse.Namespace, cfg: FlockConfig, ids: list[int],
                     auto: bool, stack: ExitStack):
    """The ``ros2`` controller: drones ``ids`` flown by the Twists of an external ROS 2 node;
    returns once a first command arrived (the world sees these agents only then)."""
    from vgai_agent.ros2_cmd import STALE_S, Ros2CmdController, Ros2Commands
    from vgai_world.runtime import ros2

    if auto:
        raise ConfigError("--controller ros2 flies the drones a ROS 2 node commands: give them "
                          "with --id I or --ids, not --id auto")
    try:
        commands = stack.enter_context(Ros2Commands(session, ids, args.ros2_domain))
    except ValueError as e:
        raise ConfigError(f"--ros2-domain: {e}") from None
    keys = ", ".join(ros2.cmd_topic(i) for i in ids)
    key = ros2.topic_key(args.ros2_domain, ros2.cmd_topic(ids[0]), ros2.TWIST)
    log.info("waiting for a geometry_msgs/msg/Twist on %s (ROS domain %d)", keys,
             args.ros2_domain)
    if not commands.wait_first(args.world_timeout):
        raise ConfigError(f"no geometry_msgs/msg/Twist arrived on {keys} (ROS domain "
                          f"{args.ros2_domain}, key {key}) "
                          f"within {args.world_timeout:g} s; start the ROS 2 node, e.g. `ros2 "
                          f"topic pub -r 10 {ros2.cmd_topic(ids[0])} geometry_msgs/msg/Twist "
                          f"\"{{linear: {{x: 0.5}}}}\"` with RMW_IMPLEMENTATION=rmw_zenoh_cpp")
    return Ros2CmdController.from_config(cfg, commands, stale=args.ros2_stale or STALE_S)


def _host(session, args: argparse.Namespace, cfg: FlockConfig, ctrl, ids: list[int],
          auto: bool, stop: threading.Event) -> int:
    """Serve the agents ``ids`` of controller ``ctrl`` until the run ends; the exit status."""
    from vgai_agent.node import pin_torch_threads
    from vgai_world.core.controller import PerAgentBatch, agent_batch

    if not getattr(ctrl, "decentralized", False) or not hasattr(ctrl, "agent_policy"):
        raise ConfigError(f"controller {args.controller!r} has no per-agent form "
                          f"(agent_policy); the distributed runtime runs decentralized "
                          f"controllers only")
    ctrl.reset(cfg.n)
    pin_torch_threads()
    if auto:
        from vgai_world.runtime.id_claim import claim_id

        try:
            ids = [claim_id(session, args.run, timeout=args.world_timeout)]
        except TimeoutError as e:
            raise ConfigError(str(e)) from None
        log.info("claimed agent id %d of run %s", ids[0], args.run)
    if args.vectorize:
        policies = agent_batch(ctrl, ids)
    else:
        policies = PerAgentBatch({i: ctrl.agent_policy(i) for i in ids})
    log.info("agents %s step %s", ids if len(ids) < 8 else f"{ids[0]}..{ids[-1]}",
             "in one vectorized call" if policies.atomic else "one by one")
    warm_up = getattr(policies, "warm_up", None)
    if warm_up is not None:  # before the agents' tokens: the world waits for those
        shape = getattr(ctrl, "meta", {}).get("image_shape")
        warm_up(tuple(shape) if shape else None)
    return _serve(session, args, policies, stop, cfg.n,
                  int(getattr(ctrl, "payload_nbytes", 0)), cfg.steps)


def _serve(session, args: argparse.Namespace, policies, stop: threading.Event, n: int,
           payload_nbytes: int, steps: int) -> int:
    from vgai_agent.node import AgentHost, IdsTaken

    ids = sorted(policies.ids)
    # a claiming host's principal is the shared ``agents`` one, which has no host keys of its
    # own under access control: it keeps to its one agent's keys (nothing to batch anyway)
    host = AgentHost(session, args.run, policies, n=n, payload_nbytes=payload_nbytes,
                     newest_only=args.newest_only, steps=steps, batches=args.id != "auto")
    try:
        host.__enter__()
    except IdsTaken as e:
        raise ConfigError(str(e)) from None
    try:
        log.info("agents %s of run %s up (%s)", ids, args.run, args.controller)
        host.serve(world_timeout=args.world_timeout)
        if args.profile is not None:
            args.profile.write_text(json.dumps(host.profile(), indent=1))
        if args.exit_delay > 0:
            catch_stop_signals(stop)  # the run is over: leave it cleanly, then hold
    finally:
        host.__exit__(None, None, None)
        if args.counters is not None:  # after the host stopped: nothing more is counted
            args.counters.write_text(json.dumps(host.counters) + "\n")
    return 0 if host.stop_reason.startswith("world finished") else 1
