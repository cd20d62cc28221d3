"""Replay an MCAP recording on Zenoh, or re-drive live agents from it and check their actions.

    vgai replay recordings/r1/run.mcap --connect tcp/127.0.0.1:7447            # recorded pace
    vgai replay recordings/r1/run.mcap --speed 0 --as-run r1_again            # as fast as possible
    vgai replay recordings/r1/run.mcap --replace world --check                # determinism test
    vgai replay recordings/r1/run.mcap --ros2          # also as ROS 2 topics (docs/ROS2.md)
    vgai replay recordings/r1/run.mcap --replace world --check --agents external \\
        --connect tcp/router:7447 --as-run r1_check                          # agents run elsewhere

``--replace world --check`` plays the world: it feeds the recorded observations and inboxes to
live agents (spawned here with the recorded config and controller, or ``--agents external``),
compares their actions and outboxes with the recorded ones step by step and prints the first
divergence. Exit status 0 when they all match, 1 on a divergence, 2 on bad input. A truncated
recording replays up to its last complete chunk, with a warning; a recording with a gap (a lost
chunk in the middle) is checked up to the gap, and the verdict says where it stopped (exit 1).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import subprocess
import tempfile
from pathlib import Path

from vgai.cli_config import (
    add_controller_args,
    add_defence_args,
    defence_options,
    non_negative_float,
)
from vgai_world.core.config import ConfigError, FlockConfig
from vgai_world.runtime.command_line import vgai_command
from vgai_world.runtime.processes import stop_all
from vgai_world.runtime.protocol import ProtocolError, check_run
from vgai_world.runtime.transport import (
    Endpoints,
    add_endpoint_args,
    endpoints_from_args,
    free_port,
    open_session,
)

log = logging.getLogger(__name__)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("recording", type=Path, help="recordings/<run>/run.mcap")
    p.add_argument("--speed", type=float, default=1.0,
                   help="1: the recorded pace, 2: twice as fast, 0: as fast as possible")
    p.add_argument("--as-run", default=None,
                   help="publish under this run id instead of the recorded one (--check "
                        "defaults to <run>_check so it never meets the recorded run)")
    p.add_argument("--replace", choices=("world",), default=None,
                   help="stand in for this node instead of republishing everything")
    p.add_argument("--check", action=argparse.BooleanOptionalAction, default=False,
                   help="with --replace world: compare the live agents' outputs with the recording")
    p.add_argument("--agents", choices=("spawn", "external"), default="spawn",
                   help="--check: start the agents here (default) or wait for running ones")
    add_controller_args(p, None,
                        controller_help="--check: the spawned agents' (default: the recorded "
                                        "one, else local)",
                        checkpoint_help="default: the recorded one")
    add_defence_args(p)  # --check: the spawned agents'; the recording does not hold them
    p.add_argument("--config", type=Path, default=None, metavar="JSON",
                   help="FlockConfig for the spawned agents if the recording has none")
    p.add_argument("--atol", type=non_negative_float, default=0.0,
                   help="--check: tolerance on actions/outboxes (default 0: bit-identical)")
    p.add_argument("--deadline", type=float, default=10.0,
                   help="--check: seconds to wait for each step's actions")
    p.add_argument("--wait-timeout", type=float, default=120.0,
                   help="--check: seconds to wait for the agents to appear")
    p.add_argument("--ros2", action=argparse.BooleanOptionalAction, default=False,
                   help="also publish the replayed states and camera strips as ROS 2 topics "
                        "over Zenoh, as `vgai world --ros2` does live (docs/ROS2.md)")
    p.add_argument("--ros2-domain", type=int, default=0, metavar="ID",
                   help="ROS_DOMAIN_ID of those topics (default 0)")
    add_endpoint_args(p, default_mode="client")


def run(args: argparse.Namespace) -> int:
    if not args.recording.is_file():
        raise ConfigError(f"{args.recording}: no such recording; record one with "
                          f"`vgai record` or `vgai swarm --record`")
    if args.check and args.replace != "world":
        raise ConfigError("--check needs --replace world")
    if args.as_run is not None:
        try:
            check_run(args.as_run)
        except ProtocolError as e:
            raise ConfigError(f"--as-run: {e}") from None
    if args.ros2:
        from vgai_world.runtime.ros2 import check_domain

        if args.replace is not None:
            raise ConfigError("--ros2 bridges a republished run: use it without --replace")
        try:
            check_domain(args.ros2_domain)
        except ValueError as e:
            raise ConfigError(f"--ros2-domain: {e}") from None
    if args.replace == "world":
        return _check(args)
    return _republish(args)


def _endpoints(args: argparse.Namespace, default: Endpoints) -> Endpoints:
    if not args.listen and not args.connect:
        return default
    try:
        return endpoints_from_args(args, default_mode="client")
    except ValueError as e:
        raise ConfigError(str(e)) from None


def _session(ep: Endpoints):
    try:
        return open_session(ep)
    except ConnectionError as e:
        raise ConfigError(str(e)) from None


def _republish(args: argparse.Namespace) -> int:
    from vgai_world.recording.reader import Recording
    from vgai_world.recording.replay import republish, wire_messages

    probe = Recording(args.recording)
    if next(iter(wire_messages(args.recording, probe)), None) is None:
        raise ConfigError(f"{args.recording}: no message could be read"
                          + (f" ({probe.problem}); is it an MCAP file?" if probe.truncated
                             else ""))
    ep = _endpoints(args, Endpoints(mode="client", connect=["tcp/127.0.0.1:7447"]))
    with _session(ep) as session:
        from vgai_world.recording.replay import Ros2Tap

        tap = Ros2Tap(session, args.ros2_domain) if args.ros2 else None
        try:
            n, rec = republish(session, args.recording, speed=args.speed, as_run=args.as_run,
                               tap=tap)
        finally:
            if tap is not None:
                tap.close()
    note = f" (truncated recording: {rec.problem}; replayed its complete chunks)" \
        if rec.truncated else ""
    print(f"replayed {n} messages from {args.recording}{note}")
    return 0


def _recorded_setup(args: argparse.Namespace) -> tuple[dict, str, str, bool]:
    """(flock config dict, controller, recorded run id, whether it ran in real time) for the
    spawned agents."""
    from vgai_world.recording.reader import Recording, iter_messages

    rec = Recording(args.recording)
    run = None
    for m in iter_messages(args.recording, rec):
        run = m.topic.split("/")[2]
        if rec.metadata.get("vgai.run"):
            break
    if run is None:
        raise ConfigError(f"{args.recording}: no messages in the recording")
    meta = rec.metadata.get("vgai.run", {})
    full = json.loads(meta.get("full", "{}"))
    if args.config is not None:
        flock = json.loads(args.config.read_text())
    elif meta.get("config"):
        flock = json.loads(meta["config"])
    else:
        raise ConfigError(f"{args.recording} has no run config (vgai.run metadata); pass "
                          f"--config JSON with the run's FlockConfig")
    FlockConfig.from_dict(flock)
    controller = args.controller or full.get("controller") or "local"
    if controller == "remote":  # a world started without --controller: agents unknown
        controller = "local"
    if args.checkpoint is None and full.get("checkpoint"):
        args.checkpoint = Path(full["checkpoint"])
    return flock, controller, run, bool(full.get("runtime", {}).get("realtime"))


def _check(args: argparse.Namespace) -> int:
    from vgai_world.recording.replay import check

    if not args.check:
        raise ConfigError("--replace world without --check has nothing to do; add --check")
    flock, controller, run, realtime = _recorded_setup(args)
    defences = defence_options(args, [controller])
    as_run = args.as_run or f"{run}_check"[:64]
    port = None
    if args.agents == "spawn" and not args.listen and not args.connect:
        port = free_port()
        ep = Endpoints(mode="router", listen=[f"tcp/127.0.0.1:{port}"])
    else:
        ep = _endpoints(args, Endpoints(mode="client", connect=["tcp/127.0.0.1:7447"]))
    connect = [f"tcp/127.0.0.1:{port}"] if port else (ep.connect or ep.listen)
    procs: list[subprocess.Popen] = []
    with tempfile.TemporaryDirectory() as tmp, _session(ep) as session:
        if args.agents == "spawn":
            cfg_path = Path(tmp) / "config.json"
            cfg_path.write_text(json.dumps(flock))
            cmd = vgai_command("agent", run=as_run, ids=f"0:{flock['n']}", config=cfg_path,
                               controller=controller, quiet=True,
                               world_timeout=args.wait_timeout, checkpoint=args.checkpoint,
                               trim=defences.get("trim"),
                               clip_registers=defences.get("clip_registers"),
                               connect=list(connect),
                               # real-time agents skip steps: the check drives only those they
                               # acted on, which strict next-step agents would wait before
                               newest_only=realtime or None)
            log.info("spawning agents: %s", " ".join(cmd))
            procs.append(subprocess.Popen(cmd, env=dict(os.environ, OMP_NUM_THREADS="1")))
        try:
            res = check(session, args.recording, as_run, deadline=args.deadline,
                        wait_timeout=args.wait_timeout, atol=args.atol)
        finally:
            stop_all(procs, grace=10, wait_first=15)
    note = " (truncated recording: checked its complete chunks)" if res.truncated else ""
    if res.gap is not None:
        a, b = res.gap
        verdict = ("they matched" if not res.divergences else
                   f"{len(res.divergences)} divergences, first at {res.first}")
        print(f"replay check stopped at a gap: the recording holds no agent messages of steps "
              f"{a}..{b} (a lost chunk), and no live agent can be stepped past a step it never "
              f"got; before it, {res.compared} actions over {res.steps} steps: {verdict}{note}")
        return 1
    if res.ok:
        print(f"replay check passed: {res.compared} actions over {res.steps} steps equal the "
              f"recording{note}")
        return 0
    if res.first is None:
        print(f"replay check compared nothing ({res.steps} steps){note}")
        return 1
    print(f"replay check FAILED: {len(res.divergences)} divergences over {res.steps} steps; "
          f"first divergence at {res.first}{note}")
    return 1
