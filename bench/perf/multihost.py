"""What crosses the network per step when world and agent hosts are separate machines.

    sudo .venv/bin/python -m bench multihost --n 50 --controller vis-grnn-disk --hosts 2
    sudo .venv/bin/python -m bench multihost --n 1000 --controller local --hosts 4 --steps 3,8

Builds a ``vgai_world.runtime.netlab.NetLab`` (router, world and each agent host in its own
network namespace, joined only through the Zenoh router on veth links) and runs the world and
the agent hosts there twice, for two step counts; the per-step bytes on each link are the
difference of the veth counters over the difference of the steps, so start-up (handshake,
liveliness, config) cancels out. Prints one Markdown row per link and the step rate.
``--secure usrpwd`` / ``--secure tls`` run it with the run's access control (``vgai secure
init``, with ``--tls``: every link TLS with mutual authentication), for what each costs.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from vgai_world.runtime import netlab
from vgai_world.runtime.security import host_user

ROOT = Path(__file__).resolve().parents[2]


def _vgai(*argv: str) -> list[str]:
    return [sys.executable, "-m", "vgai", *argv]


def run_once(args: argparse.Namespace, steps: int, tmp: Path) -> tuple[dict, dict, float]:
    """(bytes sent per link, bytes received per link, world wall seconds) for one run."""
    names = ["world"] + [f"host{k}" for k in range(args.hosts)]
    cfg = ["--n", str(args.n), "--steps", str(steps), "--seed", str(args.seed)]
    # one machine standing for several: without this, Zenoh moves payloads of >= 3 KB (camera
    # strips, host batches) through the namespaces' common /dev/shm, past the veth counters
    shm = [] if args.shared_memory else ["--no-shared-memory"]
    ctrl = ["--controller", args.controller]
    block = -(-args.n // args.hosts)
    blocks = [f"{k * block}:{min(args.n, (k + 1) * block)}" for k in range(args.hosts)]
    proto = "tls" if args.secure == "tls" else "tcp"
    secrets = tmp / f"secrets{steps}"
    with netlab.NetLab(names, prefix=f"vgaibench{steps}") as lab:

        def creds(user: str) -> list[str]:
            return ([] if args.secure == "none" else
                    ["--credentials", str(secrets / user / "credentials")])

        def endpoint(h: str) -> str:
            return f"{proto}/{lab.hosts[h].router_address}:{netlab.ROUTER_PORT}"
        acl = []
        if args.secure != "none":
            tls = ["--tls", *(f"--router-host={h.router_address}" for h in lab.hosts.values())]
            subprocess.run(_vgai("secure", "init", "--run", "bench", "--out", str(secrets),
                                 *sum((["--host", b] for b in blocks), []),
                                 *(tls if args.secure == "tls" else [])),
                           cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
            acl = ["--acl", str(secrets / "router" / "zenoh.json5")]
        lab.popen("router", _vgai("router", *shm, *acl,
                                  *sum((["--listen", endpoint(h)] for h in lab.hosts), [])),
                  cwd=ROOT, stderr=subprocess.DEVNULL)
        out = tmp / f"world{steps}"
        world = lab.popen("world", _vgai("world", "--run", "bench", "--connect",
                                          endpoint("world"), *creds("world"), *ctrl, *cfg,
                                          "--out", str(out), "--wait-timeout", "300",
                                          "--deadline", "60", "--connect-timeout", "60",
                                          *shm),
                          cwd=ROOT, stdout=subprocess.DEVNULL)
        for k, ids in enumerate(blocks):
            lo, hi = (int(x) for x in ids.split(":"))
            user = host_user(range(lo, hi))
            lab.popen(f"host{k}", _vgai("agent", "--run", "bench", "--ids", ids, "--connect",
                                        endpoint(f"host{k}"), *creds(user), *ctrl, *cfg,
                                        "--quiet", "--connect-timeout", "60", *shm), cwd=ROOT)
        if world.wait(timeout=3600) != 0:
            raise SystemExit(f"world exited with {world.returncode}")
        summary = json.loads((out / "summary.json").read_text())
        sent = {h: lab.link_bytes(h)[0] for h in names}
        recv = {h: lab.link_bytes(h)[1] for h in names}
    return sent, recv, summary["step_ms_mean"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=50)
    ap.add_argument("--controller", default="vis-grnn-disk")
    ap.add_argument("--hosts", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--steps", default="5,15", help="two step counts A,B (B > A)")
    ap.add_argument("--shared-memory", action=argparse.BooleanOptionalAction, default=False,
                    help="leave Zenoh's shared memory on (default off: on one machine it "
                         "carries payloads >= 3 KB past the links, which real hosts cannot)")
    ap.add_argument("--secure", choices=("none", "usrpwd", "tls"), default="none",
                    help="the run's access control: none (default), usrpwd (passwords, tcp/) "
                         "or tls (vgai secure init --tls: certificates, every link tls/)")
    args = ap.parse_args()
    why = netlab.unavailable()
    if why:
        print(f"bench_multihost: {why}", file=sys.stderr)
        return 2
    a, b = (int(x) for x in args.steps.split(","))
    with tempfile.TemporaryDirectory() as tmp:
        s_a, r_a, _ = run_once(args, a, Path(tmp))
        s_b, r_b, ms = run_once(args, b, Path(tmp))
    print(f"`{' '.join(sys.argv)}`: N = {args.n}, {args.controller}, {args.hosts} agent hosts, "
          f"per step from runs of {a} and {b} steps; world step {ms:.1f} ms (run of {b}); "
          f"Zenoh shared memory {'on' if args.shared_memory else 'off'}; access control "
          f"{args.secure}; load "
          f"{os.getloadavg()[0]:.1f}")
    print("| link | sent per step | received per step |")
    print("|---|---|---|")
    for h in s_a:
        print(f"| {h} | {(s_b[h] - s_a[h]) / (b - a) / 1024:.1f} KiB "
              f"| {(r_b[h] - r_a[h]) / (b - a) / 1024:.1f} KiB |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
