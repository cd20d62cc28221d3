"""Run a whole distributed swarm on this machine: world (+radio) and agent hosts as processes.

    vgai swarm --n 8 --controller local --steps 100 --seed 0
    vgai swarm --n 50 --controller local --hosts 4 --loss 0.1 --json
    vgai swarm --n 8 --controller dagnn --checkpoint runs/ci/dagnn --check

The world opens a Zenoh router on a free loopback port; ``--hosts`` agent-host processes connect
to it as clients, each running a contiguous block of agents. At the end it prints the cost, the
cost normalized by the in-process centralized expert on the same initial state, and the runtime
counters; ``--check`` also rolls the same controller out in-process and reports the largest
position difference (the two drivers must agree).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from vgai.cli_config import add_config_args, config_from_args, print_config
from vgai.commands.runtime_args import (
    add_runtime_args,
    check_run_size,
    runtime_argv,
    runtime_config,
)
from vgai_world.core.config import ConfigError, FlockConfig
from vgai_world.runtime.paths import check_out_dir, check_out_file, keep_old
from vgai_world.runtime.processes import stop_all
from vgai_world.runtime.transport import free_port

log = logging.getLogger(__name__)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--controller", default="local",
                   help="local, dagnn, grnn, vis-dagnn or vis-grnn (default local)")
    p.add_argument("--checkpoint", type=Path, default=None, help="learned controller's DIR")
    p.add_argument("--hosts", type=int, default=None,
                   help="agent-host processes (default: min(N, CPU cores)); each runs a block "
                        "of agents on one Zenoh session")
    p.add_argument("--port", type=int, default=None, help="loopback port (default: a free one)")
    p.add_argument("--out", type=Path, default=None,
                   help="keep the run's files here (config, trajectory, links, summary)")
    p.add_argument("--record", nargs="?", const="", default=None, metavar="MCAP",
                   help="also record every message with `vgai record` (default "
                        "recordings/<run>/run.mcap); the world waits for the recorder")
    p.add_argument("--check", action="store_true",
                   help="also roll out in-process, print PASS/FAIL on the max position "
                        "difference and exit 1 if it exceeds --atol")
    p.add_argument("--atol", type=float, default=1e-6,
                   help="--check: largest position difference in metres that passes "
                        "(default 1e-6: float32 controllers agree to ~1e-8 m)")
    p.add_argument("--fail-fast", action="store_true",
                   help="stop the whole run when an agent host dies (default: the world "
                        "applies the fallback to its agents, counted absent, and the run "
                        "finishes)")
    p.add_argument("--json", action="store_true", help="print one JSON document on stdout")
    add_runtime_args(p)
    add_config_args(p, FlockConfig)


def host_blocks(n: int, hosts: int) -> list[range]:
    """Split agents 0..n-1 into ``hosts`` contiguous blocks of near-equal size."""
    edges = np.linspace(0, n, hosts + 1).round().astype(int)
    return [range(a, b) for a, b in zip(edges[:-1], edges[1:], strict=True) if b > a]


def run(args: argparse.Namespace) -> int:
    cfg = config_from_args(args, FlockConfig)
    rcfg = runtime_config(args, run=args.run or f"swarm_{int(time.time() * 1000) % 10**9}",
                          images=True if args.controller.startswith("vis-") else None)
    if args.print_config:
        print_config(cfg)
        return 0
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
        t0 = time.perf_counter()
        rc, dead = _launch(args, cfg, rcfg, out, port, hosts)
        wall = time.perf_counter() - t0
        if rc != 0:
            return rc
        doc = _report(args, cfg, out, wall)
        doc["dead_hosts"] = dead
        if args.record is not None:
            doc["recording"] = str(_mcap_path(args, rcfg))
    failed = "max_position_diff" in doc and not doc["max_position_diff"] <= args.atol
    if args.json:
        print(json.dumps(doc, indent=1))
    else:
        c = doc["counters"]
        print(f"run {rcfg.run}: N={cfg.n} controller={args.controller} steps={cfg.steps} "
              f"seed={cfg.seed} hosts={hosts}")
        print(f"  cost {doc['cost']:.4f}   expert cost {doc['expert_cost']:.4f}   "
              f"normalized cost {doc['normalized_cost']:.3f}")
        print(f"  messages sent {c['sent']}  delivered {c['delivered']}  dropped "
              f"{c['dropped_loss'] + c['dropped_budget']} (loss {c['dropped_loss']}, budget "
              f"{c['dropped_budget']})  late {c['late']}  absent {c['absent']}  malformed "
              f"{c['malformed']}  stale {c['stale']}")
        print(f"  {doc['steps_per_s']:.1f} steps/s in the step loop ({doc['step_ms_mean']:.2f} "
              f"ms/step, radio {doc['relay_ms_mean']:.3f} ms/step), {doc['wall_s']:.1f} s wall")
        if "recording" in doc:
            print(f"  recording: {doc['recording']}  (vgai viz {doc['recording']} --out run.rrd)")
        for h in doc["dead_hosts"]:
            print(f"  agent host {h['ids']} died at {h['at_s']:.1f} s with status "
                  f"{h['status']}: its agents got the fallback (counted absent)")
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
    if args.record is not None:
        check_out_file(_mcap_path(args, rcfg), "--record")
    check_run_size(cfg)
    from vgai_agent.registry import make_controller

    ctrl = make_controller(args.controller, cfg, checkpoint=args.checkpoint)
    if not getattr(ctrl, "decentralized", False) or not hasattr(ctrl, "agent_policy"):
        raise ConfigError(f"controller {args.controller!r} has no per-agent form; vgai swarm "
                          f"runs decentralized controllers only (local, dagnn, grnn, vis-*)")


def _mcap_path(args: argparse.Namespace, rcfg) -> Path:
    return Path(args.record) if args.record else Path("recordings") / rcfg.run / "run.mcap"


def _launch(args: argparse.Namespace, cfg: FlockConfig, rcfg, out: Path, port: int,
            hosts: int) -> tuple[int, list[dict]]:
    """Start world, recorder and hosts, wait for the world; (exit status, dead hosts)."""
    ep = f"tcp/127.0.0.1:{port}"
    cli = [sys.executable, "-m", "vgai"]
    verbose = ["-v"] if args.verbose else []
    world_cmd = [*cli, "world", *verbose, "--config", str(out / "config.json"), "--listen", ep,
                 "--controller", args.controller, "--out", str(out), *runtime_argv(rcfg)]
    agent_base = [*cli, "agent", *verbose, "--config", str(out / "config.json"), "--connect", ep,
                  "--run", rcfg.run, "--controller", args.controller]
    if args.checkpoint is not None:
        agent_base += ["--checkpoint", str(args.checkpoint)]
        world_cmd += ["--checkpoint", str(args.checkpoint)]
    record_cmd = None
    if args.record is not None:
        mcap = _mcap_path(args, rcfg)
        record_cmd = [*cli, "record", *verbose, "--run", rcfg.run, "--connect", ep, "--out",
                      str(mcap), "--config", str(out / "config.json"), "--timeout",
                      str(rcfg.wait_timeout + cfg.steps * rcfg.deadline + 30)]
        world_cmd += ["--wait-recorder", "true"]
    if not args.verbose:
        agent_base.append("--quiet")
    procs: list[subprocess.Popen] = []
    dead: list[dict] = []
    t_start = time.monotonic()
    try:
        world = subprocess.Popen(world_cmd, stdout=subprocess.DEVNULL)
        procs.append(world)
        recorder = None
        rec_log = out / "recorder.log"
        if record_cmd is not None:
            # its report table and any error go to a file, shown after the run (or when it
            # fails), keeping --json's stdout a single document
            with open(rec_log, "wb") as f:
                recorder = subprocess.Popen(record_cmd, stdout=f, stderr=subprocess.STDOUT)
            log.info("recording to %s", record_cmd[record_cmd.index("--out") + 1])
        hostp: list[subprocess.Popen] = []
        for block in host_blocks(cfg.n, hosts):
            ids = f"{block.start}:{block.stop}"
            hostp.append(subprocess.Popen([*agent_base, "--ids", ids], stdout=subprocess.DEVNULL))
        procs += hostp + ([recorder] if recorder is not None else [])
        limit = rcfg.wait_timeout + cfg.steps * rcfg.deadline + 30
        t_end = time.monotonic() + limit
        while True:
            try:
                rc = world.wait(timeout=0.2)
                break
            except subprocess.TimeoutExpired:
                pass
            for p in hostp:
                if p.poll() not in (None, 0) and all(d["pid"] != p.pid for d in dead):
                    dead.append({"ids": p.args[-1], "status": p.returncode, "pid": p.pid,
                                 "at_s": time.monotonic() - t_start})
                    if args.fail_fast:
                        log.error("agent host %s exited with status %s; stopping the run "
                                  "(--fail-fast)", p.args[-1], p.returncode)
                        return 1, dead
                    log.error("agent host %s exited with status %s; the world gives its agents "
                              "the fallback (counted absent) and the run goes on", p.args[-1],
                              p.returncode)
            if recorder is not None and recorder.poll() not in (None, 0):
                log.error("the recorder failed (status %d): %s", recorder.returncode,
                          _last_line(rec_log))
                return 1, dead
            if time.monotonic() > t_end:
                log.error("the world did not finish within %.0f s; stopping the run", limit)
                return 1, dead
        if rc != 0:
            log.error("the world process exited with status %d", rc)
            return rc, dead
        if recorder is not None:
            try:
                if recorder.wait(timeout=30) != 0:
                    log.warning("the recorder exited with status %d: %s", recorder.returncode,
                                _last_line(rec_log))
            except subprocess.TimeoutExpired:
                log.warning("the recorder is still running 30 s after the run; stopping it")
                stop_all([recorder], grace=10)
            sys.stderr.write(rec_log.read_text(errors="replace"))
        for p in hostp:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                log.warning("agent host %s did not exit after the run; terminating it",
                            p.args[-1])
        return 0, dead
    finally:
        stop_all(procs)


def _last_line(path: Path) -> str:
    """The last non-empty line of a child's log: its one-line error, if it printed one."""
    try:
        lines = [s for s in path.read_text(errors="replace").splitlines() if s.strip()]
    except OSError:
        return f"(no {path})"
    return lines[-1] if lines else "(no output)"


def _report(args: argparse.Namespace, cfg: FlockConfig, out: Path, wall: float) -> dict:
    from vgai_world.core.expert import CentralizedController
    from vgai_world.core.rollout import Trajectory, rollout

    summary = json.loads((out / "summary.json").read_text())
    traj, _ = Trajectory.load(out / "trajectory.npz")
    expert = rollout(cfg, CentralizedController(cfg.rho, cfg.potential), seed=cfg.seed)
    doc = {"controller": args.controller, "n": cfg.n, "steps": cfg.steps, "seed": cfg.seed,
           "run": summary["runtime"]["run"], "cost": traj.cost, "expert_cost": expert.cost,
           "normalized_cost": traj.cost / expert.cost if expert.cost > 0 else float("nan"),
           "final_spread": traj.final_spread, "counters": summary["counters"],
           "steps_per_s": summary["steps_per_s"], "step_ms_mean": summary["step_ms_mean"],
           "relay_ms_mean": summary["relay_ms_mean"], "obs_ms_mean": summary["obs_ms_mean"],
           "wait_ms_mean": summary["wait_ms_mean"],
           "fallback_agents": summary["fallback_agents"], "wall_s": wall}
    if args.check:
        from vgai_agent.registry import make_controller

        ctrl = make_controller(args.controller, cfg, checkpoint=args.checkpoint)
        images = None
        if ctrl.needs_images:
            from vgai_train.checkpoint import make_images

            images = make_images(ctrl, cfg)
        ref = rollout(cfg, ctrl, seed=cfg.seed, images=images,
                      budget_bytes=summary["runtime"]["budget_bytes"])
        doc["max_position_diff"] = float(np.abs(ref.positions - traj.positions).max())
    return doc
