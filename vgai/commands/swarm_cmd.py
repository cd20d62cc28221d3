"""Run a whole distributed swarm on this machine: world (+radio) and agent hosts as processes.

    vgai swarm                                    # the shipped VGAI controller, N = 50, 100 steps
    vgai swarm --n 8 --controller local --steps 100 --seed 0
    vgai swarm --n 50 --controller local --hosts 4 --loss 0.1 --json
    vgai swarm --n 8 --controller dagnn --checkpoint runs/ci/dagnn --check
    vgai swarm --n 8 --steps 500 --viz                        # live view in a Rerun viewer
    vgai swarm --n 8 --steps 500 --viz serve:9877   # rerun rerun+http://127.0.0.1:9877/proxy
    vgai swarm --n 8 --steps 500 --foxglove         # Foxglove: open ws://127.0.0.1:8765

The world's session is the Zenoh router, listening on a free loopback port with the run's
access control on: credentials are generated into the run's temporary directory (0600, one
file per process, ``vgai secure init``'s layout; ``--secrets DIR`` keeps them), and the
``--hosts`` agent-host processes (each a contiguous block of agents) and any recorder or live
viewer connect to it as clients, each with its own file: an agent host may put only its own
agents' actions and outboxes and subscribe only to their observations and inboxes
(docs/RUNTIME.md, "Trust model"). ``--no-secure``: the same router without authentication or
access control (any local process can put on any key of the run).
At the end it prints the cost, the cost normalized by the in-process centralized expert on the
same initial state, and the runtime counters; ``--check`` also rolls the same controller out
in-process and reports the largest position difference (the two drivers must agree).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from vgai.cli_config import (
    DEFAULT_FOXGLOVE_PORT,
    add_config_args,
    add_config_file_args,
    add_controller_args,
    add_defence_args,
    config_from_args,
    config_values,
    defence_options,
    flock_config,
    non_negative_float,
    print_config,
    resolve_controller_args,
    tcp_port,
    warn_smoke_test,
)
from vgai_agent.architectures import is_vision
from vgai_world.core.config import ConfigError, FlockConfig
from vgai_world.recording.launch import recorder_argv
from vgai_world.runtime.command_line import vgai_command
from vgai_world.runtime.launcher import SwarmCommands, launch
from vgai_world.runtime.paths import check_out_dir, check_out_file, keep_old
from vgai_world.runtime.runtime_config import RuntimeConfig, check_run_size
from vgai_world.runtime.security import RunSecrets, run_principals, write_run_secrets
from vgai_world.runtime.transport import free_port

log = logging.getLogger(__name__)

DEFAULT_CONTROLLER = "vis-dagnn-disk-f12"
"""The shipped vision controller a plain ``vgai swarm`` flies (and docker-compose.yml): the one
with the best validation cost among the shipped vision controllers of the default setting
(N = 50, disk links; validation seeds 900:920, disjoint from the training seeds 0:20 and the
test seeds 1000:1020): vis-dagnn-disk-f12 2.31 +- 0.60, vis-dagnn-disk-data 2.48,
vis-grnn-disk-data 2.65, vis-dagnn-disk-pretrained 2.74, vis-grnn-disk-pretrained 2.94,
vis-dagnn-disk 3.04, vis-grnn-disk 3.13 (the cards' seed records; `vgai eval --controller
centralized,vis-grnn-disk,vis-dagnn-disk,vis-dagnn-disk-f12 --seeds 900:920`; at N = 8, the
compose default, seeds 900:910: 0.76 against 1.20 for vis-grnn-disk's earlier seed 0 and 4.78
position-based)."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_controller_args(p, DEFAULT_CONTROLLER,
                        controller_help=f"{DEFAULT_CONTROLLER} is the shipped CNN + DAGNN, "
                                        f"best by validation cost, that flies from its camera "
                                        f"strips; the world serves images")
    add_defence_args(p)  # the agent hosts and --check fly with them
    p.add_argument("--hosts", type=int, default=None,
                   help="agent-host processes (default: min(N, CPU cores)); each runs a block "
                        "of agents on one Zenoh session")
    p.add_argument("--vectorize", action=argparse.BooleanOptionalAction, default=True,
                   help="each agent host steps its agents in one vectorized call (local and "
                        "every learned controller: one CNN pass per host and step); "
                        "--no-vectorize: one per-agent policy call each (vgai agent "
                        "--vectorize)")
    p.add_argument("--port", type=int, default=None, help="loopback port (default: a free one)")
    p.add_argument("--out", type=Path, default=None,
                   help="keep the run's files here (config, trajectory, links, summary)")
    p.add_argument("--record", nargs="?", const="", default=None, metavar="MCAP",
                   help="also record every message with `vgai record` (default "
                        "recordings/<run>/run.mcap); the world waits for the recorder")
    p.add_argument("--viz", nargs="?", const="spawn", default=None, metavar="SINK",
                   help="stream the run live to Rerun from a subscriber process (`vgai viz "
                        "--live`): spawn (default: open the viewer; needs a display), "
                        "serve[:PORT] (gRPC server on 127.0.0.1, default port 9877), or a "
                        "viewer URL such as rerun+http://127.0.0.1:9876/proxy")
    p.add_argument("--foxglove", type=tcp_port, nargs="?", const=DEFAULT_FOXGLOVE_PORT,
                   default=None, metavar="PORT",
                   help="stream the run live to Foxglove from the subscriber process (`vgai "
                        "viz --live --foxglove`, with --viz the same one): a WebSocket server "
                        f"on 127.0.0.1:PORT (default {DEFAULT_FOXGLOVE_PORT}), the recording's "
                        "channels, cameras included for a vision controller")
    p.add_argument("--check", action=argparse.BooleanOptionalAction, default=False,
                   help="also roll out in-process, print PASS/FAIL on the max position "
                        "difference and exit 1 if it exceeds --atol")
    p.add_argument("--atol", type=non_negative_float, default=1e-6,
                   help="--check: largest position difference in metres that passes "
                        "(default 1e-6: float32 controllers agree to ~1e-8 m)")
    p.add_argument("--fail-fast", action=argparse.BooleanOptionalAction, default=False,
                   help="stop the whole run when an agent host dies (default: the world "
                        "applies the fallback to its agents, counted absent, and the run "
                        "finishes)")
    p.add_argument("--json", action=argparse.BooleanOptionalAction, default=False,
                   help="print one JSON document on stdout")
    p.add_argument("--profile", action=argparse.BooleanOptionalAction, default=False,
                   help="also print (and put in --json's document) where the time went: ms "
                        "per step of each phase of the world's step (render split into draw, "
                        "read-back, convert, degrade) and of each agent host's round (taking "
                        "the batches, the step split into inputs, CNN, GNN and outputs, "
                        "encode, publish)")
    p.add_argument("--secure", action=argparse.BooleanOptionalAction, default=True,
                   help="the world's router authenticates every process and enforces the "
                        "run's access control, each process with its own credentials "
                        "(default); --no-secure: no authentication, no access control")
    p.add_argument("--secrets", type=Path, default=None, metavar="DIR",
                   help="write the run's credentials here (to attach e.g. `vgai viz --live "
                        "--credentials DIR/viewer/credentials`; default: the run's temporary "
                        "directory, removed after the run)")
    add_config_file_args(p, ("flock", "runtime"), ignore=("train", "render", "image_shape"))
    add_config_args(p, RuntimeConfig)
    add_config_args(p, FlockConfig)


CLIENT_CONNECT_S = 60.0
"""How long the swarm's clients wait for the world's router to listen (its start-up)."""


def host_blocks(n: int, hosts: int) -> list[range]:
    """Split agents 0..n-1 into ``hosts`` contiguous blocks of near-equal size."""
    edges = np.linspace(0, n, hosts + 1).round().astype(int)
    return [range(a, b) for a, b in zip(edges[:-1], edges[1:], strict=True) if b > a]


def run(args: argparse.Namespace) -> int:
    cfg = flock_config(args)
    resolve_controller_args(args, cfg.comm)  # world, hosts and --check: the same weights
    run_id = config_values(args, RuntimeConfig).get("run")
    rcfg = config_from_args(args, RuntimeConfig,
                            run=run_id or f"swarm_{int(time.time() * 1000) % 10**9}",
                            images=True if is_vision(args.controller) else None)
    if args.print_config:
        print_config(cfg, rcfg)
        return 0
    warn_smoke_test(args.controller, args.checkpoint)
    viz_argv = viz_sink_argv(args.viz)
    if args.foxglove is not None:
        viz_argv = [*(viz_argv or []), "--foxglove", str(args.foxglove),
                    *(["--images"] if is_vision(args.controller) else [])]
    hosts = min(cfg.n, args.hosts if args.hosts is not None else (os.cpu_count() or 2))
    if hosts < 1:
        raise ConfigError(f"--hosts {args.hosts}: need at least one agent host")
    _preflight(args, cfg, rcfg)
    with tempfile.TemporaryDirectory(prefix="vgai_swarm_") as tmp:
        out = args.out if args.out is not None else Path(tmp)
        out.mkdir(parents=True, exist_ok=True)
        keep_old(out / "config.json")
        (out / "config.json").write_text(json.dumps(cfg.to_dict(), indent=2))
        port = args.port or free_port()
        secrets = None
        if args.secure:  # mkdtemp's directory is 0700; the files are 0600 in 0700 directories
            blocks = [list(b) for b in host_blocks(cfg.n, hosts)]
            secrets = write_run_secrets(
                args.secrets or Path(tmp) / "secrets", rcfg.run,
                run_principals(blocks, ros2_domain=rcfg.ros2_domain if rcfg.ros2 else None),
                ros2_endpoint=f"tcp/127.0.0.1:{port}")
            if secrets.ros2_session is not None:
                print(f"ROS 2 tools of run {rcfg.run}: RMW_IMPLEMENTATION=rmw_zenoh_cpp "
                      f"ZENOH_SESSION_CONFIG_URI={secrets.ros2_session}"
                      + ("" if args.secrets else " (removed after the run; --secrets DIR "
                         "keeps it)"), file=sys.stderr, flush=True)
        t0 = time.perf_counter()
        rc, dead = _launch(args, cfg, rcfg, out, port, hosts, viz_argv, secrets)
        wall = time.perf_counter() - t0
        if rc != 0:
            return rc
        doc = _report(args, cfg, out, wall, hosts)
        doc["dead_hosts"] = dead
        if args.record is not None:
            doc["recording"] = str(_mcap_path(args, rcfg))
    failed = "max_position_diff" in doc and not doc["max_position_diff"] <= args.atol
    if args.json:
        print(json.dumps(doc, indent=1))
    else:
        c = doc["counters"]
        weights = f" ({doc['checkpoint']})" if doc.get("checkpoint") else ""
        weights += "".join(f" {k}={v}" for k, v in doc["defences"].items())
        print(f"run {rcfg.run}: N={cfg.n} controller={args.controller}{weights} "
              f"steps={cfg.steps} seed={cfg.seed} hosts={hosts}")
        print(f"  cost {doc['cost']:.4f}   expert cost {doc['expert_cost']:.4f}   "
              f"normalized cost {doc['normalized_cost']:.3f}")
        print(f"  messages sent {c['sent']}  delivered {c['delivered']}  dropped "
              f"{c['dropped_loss'] + c['dropped_budget']} (loss {c['dropped_loss']}, budget "
              f"{c['dropped_budget']})  late {c['late']}  absent {c['absent']}  malformed "
              f"{c['malformed']}  stale {c['stale']}")
        # what hostile or broken peers cause: shown even at 0, so a clean run says so
        print(f"  refused: duplicate {c['duplicate']}  rejected {c['rejected']}  stray "
              f"{c['stray']}  policy error {c['policy_error']}  world overruns {c['overruns']}")
        from vgai_agent.node import HOST_COUNTERS

        hc = doc["host_counters"]
        print("  hosts refused: " + "  ".join(f"{k.replace('_', ' ')} {hc.get(k, 0)}"
                                              for k in HOST_COUNTERS))
        shown = {"steps", "sent", "delivered", "dropped_loss", "dropped_budget", "late",
                 "absent", "malformed", "stale", "duplicate", "rejected", "stray",
                 "policy_error", "overruns"}
        if cfg.link_model.enabled:
            shown |= {"dropped_collided", "sender_down", "receiver_down", "in_flight",
                      "delivered_late", "dropped_stale", "lost_in_flight"}
        if rest := [k for k in c if k not in shown]:  # every counter is shown somewhere
            print("  other counters: " + "  ".join(f"{k} {c[k]}" for k in rest))
        if cfg.link_model.enabled:
            print(f"  link models: collided {c['dropped_collided']}  sender down "
                  f"{c['sender_down']}  receiver down {c['receiver_down']}  in flight "
                  f"{c['in_flight']}  delivered late {c['delivered_late']}  dropped stale "
                  f"{c['dropped_stale']}  lost in flight {c['lost_in_flight']}")
        print(f"  {doc['steps_per_s']:.1f} steps/s in the step loop ({doc['step_ms_mean']:.2f} "
              f"ms/step, radio {doc['relay_ms_mean']:.3f} ms/step), {doc['wall_s']:.1f} s wall")
        if "late_fraction" in doc:
            print(f"  real time (x{rcfg.time_scale:g}): {100 * doc['late_fraction']:.1f} % of "
                  f"actions late (fallback {rcfg.fallback}), max lateness "
                  f"{doc['lateness_max']} steps, world overruns {c['overruns']}")
        if "recording" in doc:
            print(f"  recording: {doc['recording']}  (vgai viz {doc['recording']} --out run.rrd)")
        for h in doc["dead_hosts"]:
            print(f"  agent host {h['ids']} died at {h['at_s']:.1f} s with status "
                  f"{h['status']}: its agents got the fallback (counted absent)")
        if "profile" in doc:
            _print_profile(doc["profile"])
        if "max_position_diff" in doc:
            print(f"  in-process check: max |r_swarm - r_rollout| = "
                  f"{doc['max_position_diff']:.3g} m (atol {args.atol:g}): "
                  f"{'FAIL' if failed else 'PASS'}")
    return 1 if failed else 0


def _preflight(args: argparse.Namespace, cfg: FlockConfig, rcfg) -> None:
    """Everything that can be checked before a process starts: the port, output paths, the
    run's memory, the controller (and its checkpoint)."""
    if args.port is not None and not 1 <= args.port <= 65535:
        raise ConfigError(f"--port {args.port}: use a TCP port in 1..65535, or leave it out for "
                          f"a free one")
    if args.out is not None:
        check_out_dir(args.out, "--out")
    if args.secrets is not None and not args.secure:
        raise ConfigError("--secrets DIR needs access control: drop --no-secure")
    if args.secrets is not None:
        check_out_dir(args.secrets, "--secrets")
    if args.record is not None:
        check_out_file(_mcap_path(args, rcfg), "--record")
    check_run_size(cfg)
    from vgai_agent.registry import make_controller

    ctrl = make_controller(args.controller, cfg, checkpoint=args.checkpoint,
                           **defence_options(args, [args.controller]))
    if not getattr(ctrl, "decentralized", False) or not hasattr(ctrl, "agent_policy"):
        raise ConfigError(f"controller {args.controller!r} has no per-agent form; vgai swarm "
                          f"runs decentralized controllers only (local, dagnn, grnn, vis-*)")


def viz_sink_argv(spec: str | None) -> list[str] | None:
    """``vgai viz --live`` sink flags of ``--viz SPEC`` (None: no live view); ConfigError with
    the fix for a bad SPEC, or for ``spawn`` without a display."""
    if spec is None:
        return None
    if spec == "spawn":
        from vgai_world.recording.live import NO_DISPLAY, has_display

        if not has_display():
            raise ConfigError(f"--viz spawn: {NO_DISPLAY}".replace(" --serve PORT",
                                                                   " --viz serve:PORT"))
        return ["--spawn"]
    if spec == "serve" or spec.startswith("serve:"):
        port = spec.partition(":")[2] or "9877"
        if not port.isdigit() or not 0 < int(port) < 65536:
            raise ConfigError(f"--viz {spec}: the port must be a number, e.g. serve:9877")
        return ["--serve", port]
    if spec.startswith(("rerun://", "rerun+http://", "rerun+https://")):
        return ["--viewer", spec]
    raise ConfigError(f"--viz {spec!r}: use spawn, serve[:PORT] or a viewer URL "
                      f"(rerun+http://HOST:PORT/proxy)")


def _start_s(rcfg: RuntimeConfig) -> float:
    """The longest the world may wait for its agents with one agent per wait_timeout."""
    return (rcfg.start_timeout or rcfg.wait_timeout) + rcfg.wait_timeout


def _mcap_path(args: argparse.Namespace, rcfg) -> Path:
    return Path(args.record) if args.record else Path("recordings") / rcfg.run / "run.mcap"


def _commands(args: argparse.Namespace, cfg: FlockConfig, rcfg: RuntimeConfig, out: Path,
              port: int, hosts: int, viz_argv: list[str] | None,
              secrets: RunSecrets | None = None) -> dict[str, Any]:
    """The command lines of the world (the router: with ``secrets``, its access control), the
    agent hosts and, with --record / --viz, the recorder and the live viewer; each client gets
    only its own credentials."""
    ep, config = f"tcp/127.0.0.1:{port}", out / "config.json"
    verbose = args.verbose or None
    cred = (lambda name: None) if secrets is None else secrets.credentials.get  # noqa: E731
    cmds: dict[str, Any] = {"record": None, "viz": None}
    # the world (the router) may take seconds to listen on a busy machine: clients wait for it
    wait = CLIENT_CONNECT_S
    if args.record is not None:
        cmds["record"] = recorder_argv(rcfg.run, ep, _mcap_path(args, rcfg), config=cfg.to_dict(),
                                       timeout=_start_s(rcfg) + cfg.steps * rcfg.deadline + 30,
                                       verbose=verbose, credentials=cred("recorder"),
                                       connect_timeout=wait)
        rcfg = dataclasses.replace(rcfg, wait_recorder=True)
    if viz_argv is not None:
        cmds["viz"] = vgai_command("viz", *viz_argv, live=True, verbose=verbose, run=rcfg.run,
                                   connect=ep, ready_file=out / "viz.ready",
                                   credentials=cred("viewer"), connect_timeout=wait)
    cmds["world"] = vgai_command("world", configs=[rcfg], config=config, listen=ep,
                                 acl=None if secrets is None else secrets.router_config,
                                 controller=args.controller, out=out,
                                 checkpoint=args.checkpoint, verbose=verbose)
    profiled = getattr(args, "profile", False)
    cmds["agents"] = [vgai_command("agent", config=config, connect=ep, run=rcfg.run,
                                   controller=args.controller, checkpoint=args.checkpoint,
                                   trim=args.trim or None,
                                   clip_registers=args.clip_registers or None,
                                   verbose=verbose, quiet=not args.verbose or None,
                                   newest_only=rcfg.realtime or None,
                                   vectorize=None if getattr(args, "vectorize", True) else False,
                                   ids=f"{block.start}:{block.stop}", connect_timeout=wait,
                                   credentials=None if secrets is None else secrets.host(block),
                                   profile=_host_profile(out, block) if profiled else None,
                                   counters=_host_counters(out, block))
                      for block in host_blocks(cfg.n, hosts)]
    return cmds


def _host_counters(out: Path, block: range) -> Path:
    return out / f"counters-host-{block.start}-{block.stop}.json"


def host_counter_sums(out: Path, n: int, hosts: int) -> dict[str, int]:
    """Every host's final counters summed (a host that died wrote none: left out)."""
    total: dict[str, int] = {}
    for b in host_blocks(n, hosts):
        if (p := _host_counters(out, b)).is_file():
            for k, v in json.loads(p.read_text()).items():
                total[k] = total.get(k, 0) + int(v)
    return total


def _host_profile(out: Path, block: range) -> Path:
    return out / f"profile-host-{block.start}-{block.stop}.json"


def _profile(summary: dict, out: Path, cfg: FlockConfig, hosts: int) -> dict:
    """The world's phases and each host's (a host that died wrote none: left out)."""
    found = [json.loads(p.read_text()) for b in host_blocks(cfg.n, hosts)
             if (p := _host_profile(out, b)).is_file()]
    return {"world_ms_per_step": summary.get("profile", {}), "hosts": found}

def _print_profile(prof: dict) -> None:
    print("  where the time went (ms per step; render/*: the renderer's split of render, "
          "step/*: the batch's split of step):")
    for name, ms in prof["world_ms_per_step"].items():
        print(f"    world  {name:<18} {ms:8.2f}")
    for h in prof["hosts"]:
        for name, ms in h["ms_per_round"].items():
            print(f"    {h['host']:<6} {name:<18} {ms:8.2f}")


def _launch(args: argparse.Namespace, cfg: FlockConfig, rcfg, out: Path, port: int,
            hosts: int, viz_argv: list[str] | None = None, secrets: RunSecrets | None = None
            ) -> tuple[int, list[dict]]:
    """Start world, recorder, live viewer and hosts, wait for the world; (exit status, dead
    hosts)."""
    cmds = _commands(args, cfg, rcfg, out, port, hosts, viz_argv, secrets)
    labels = [f"{b.start}:{b.stop}" for b in host_blocks(cfg.n, hosts)]
    record_to = _mcap_path(args, rcfg) if cmds["record"] is not None else None
    return launch(SwarmCommands(cmds["world"], cmds["agents"], labels, record=cmds["record"],
                                record_to=record_to, viz=cmds["viz"]),
                  out, _start_s(rcfg) + cfg.steps * rcfg.deadline + 30,
                  fail_fast=args.fail_fast)

def _report(args: argparse.Namespace, cfg: FlockConfig, out: Path, wall: float,
            hosts: int) -> dict:
    from vgai_world.core.expert import CentralizedController
    from vgai_world.core.rollout import Trajectory, rollout

    summary = json.loads((out / "summary.json").read_text())
    traj, _ = Trajectory.load(out / "trajectory.npz")
    expert = rollout(cfg, CentralizedController.from_config(cfg), seed=cfg.seed)
    doc = {"controller": args.controller,
           "checkpoint": None if args.checkpoint is None else str(args.checkpoint),
           "defences": defence_options(args, [args.controller]),
           "n": cfg.n, "steps": cfg.steps, "seed": cfg.seed,
           "run": summary["runtime"]["run"], "cost": traj.cost, "expert_cost": expert.cost,
           "normalized_cost": traj.cost / expert.cost if expert.cost > 0 else float("nan"),
           "final_spread": traj.final_spread, "counters": summary["counters"],
           "host_counters": host_counter_sums(out, cfg.n, hosts),
           "steps_per_s": summary["steps_per_s"], "step_ms_mean": summary["step_ms_mean"],
           "relay_ms_mean": summary["relay_ms_mean"], "obs_ms_mean": summary["obs_ms_mean"],
           "wait_ms_mean": summary["wait_ms_mean"],
           "fallback_agents": summary["fallback_agents"], "wall_s": wall,
           **{k: summary[k] for k in ("late_fraction", "lateness_max") if k in summary}}
    if args.check and summary["runtime"].get("realtime"):
        log.warning("--check: a real-time run depends on timing, so no in-process rollout "
                    "can match it; check its recording with `vgai replay --replace world "
                    "--check` instead")
    elif args.check:
        from vgai_agent.registry import make_controller
        from vgai_train.evaluate import torch_threads

        ctrl = make_controller(args.controller, cfg, checkpoint=args.checkpoint,
                               **doc["defences"])
        images = None
        if ctrl.needs_images:
            from vgai_train.checkpoint import make_images

            images = make_images(ctrl, cfg)
        budget, fallback = summary["runtime"]["budget_bytes"], summary["runtime"]["fallback"]
        per_agent = ctrl.needs_images and not getattr(args, "vectorize", True)
        with torch_threads(1):  # the hosts' setting: the bits of a CNN depend on it
            if cfg.link_model.delay.enabled or per_agent:
                # delayed messages carry old state: only the per-agent form sees their
                # contents; and one strip per CNN call (--no-vectorize) takes other oneDNN
                # kernels than a batch (~1e-7 m a step, 1.5 cm after 100 flocking steps):
                # check what the hosts compute
                from vgai_world.core.bus import run_agents

                policies = [ctrl.agent_policy(i) for i in range(cfg.n)]
                ref = run_agents(cfg, policies, seed=cfg.seed, images=images,
                                 budget_bytes=budget, fallback=fallback).trajectory
            else:  # a host's batch computes the batched rollout's bits (learned.LearnedBatch)
                ref = rollout(cfg, ctrl, seed=cfg.seed, images=images, budget_bytes=budget,
                              fallback=fallback)
        doc["max_position_diff"] = float(np.abs(ref.positions - traj.positions).max())
    if getattr(args, "profile", False):
        doc["profile"] = _profile(summary, out, cfg, hosts)
    return doc
