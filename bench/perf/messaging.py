"""The distributed lockstep round's cost (issue 14): `vgai swarm` with the position-based
controller, whose step is almost pure messaging, for one or more source trees side by side.

    PYTHONPATH=. .venv/bin/python -m bench messaging --n 50 --hosts 2 --steps 50,200
    PYTHONPATH=. .venv/bin/python -m bench messaging --n 1000 --hosts 4 --steps 5,20 \\
        --trees /path/to/old/tree,. --repeats 2

Per (tree, repeat) it runs ``vgai swarm --json`` at each of two step counts (alternating the
trees, so a load change hits both alike) and reports the world's step loop (ms/step, steps/s:
the number ``vgai swarm`` prints) and the CPU time of every process of the run per step: the
difference of the two runs' CPU (user + sys of the swarm and its children, from
``RUSAGE_CHILDREN``) over the difference of their steps, so start-up and imports cancel.
CPU per step is what the lockstep round costs the machine; on a shared machine it moves much
less with the load than wall time does. Each child runs with ``PYTHONPATH=<tree>`` from that
tree.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path


def swarm(tree: Path, n: int, steps: int, hosts: int, extra: list[str]) -> tuple[dict, float]:
    """(vgai swarm's JSON document, CPU seconds of the whole run)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    argv = [sys.executable, "-m", "vgai", "swarm", "--n", str(n), "--steps", str(steps),
            "--seed", "0", "--controller", "local", "--hosts", str(hosts), "--json", *extra]
    out = subprocess.run(argv, cwd=tree, capture_output=True, text=True, timeout=1800,
                         env=dict(os.environ, PYTHONPATH=str(tree)))
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if out.returncode != 0:
        raise RuntimeError(f"{tree}: {out.stderr[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return json.loads(out.stdout), cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=50)
    ap.add_argument("--hosts", type=int, default=2)
    ap.add_argument("--steps", default="50,200", help="two step counts: SHORT,LONG")
    ap.add_argument("--trees", default=".", help="comma-separated source trees to compare")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--swarm-args", default="", help="extra vgai swarm flags, e.g. "
                                                      "'--init-disc constant_density'")
    args = ap.parse_args()
    short, long_ = (int(s) for s in args.steps.split(","))
    if not 0 < short < long_:
        raise SystemExit(f"--steps {args.steps}: give SHORT,LONG with 0 < SHORT < LONG")
    trees = [Path(t).resolve() for t in args.trees.split(",")]
    extra = args.swarm_args.split()
    print(f"# {time.strftime('%Y-%m-%d %H:%M')} {os.cpu_count()} cores, N={args.n}, "
          f"hosts={args.hosts}, steps {short},{long_}, load {os.getloadavg()[0]:.1f}; "
          f"{' '.join(sys.argv)}")
    print("| tree | repeat | world ms/step | steps/s | CPU ms/step (all processes) | "
          "radio ms | obs ms | wait ms | links/step | load |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for rep in range(args.repeats):
        for tree in trees:
            d_short, cpu_short = swarm(tree, args.n, short, args.hosts, extra)
            d_long, cpu_long = swarm(tree, args.n, long_, args.hosts, extra)
            cpu_ms = (cpu_long - cpu_short) / (long_ - short) * 1e3
            links = d_long["counters"]["delivered"] / long_
            print(f"| {tree.name} | {rep + 1} | {d_long['step_ms_mean']:.1f} | "
                  f"{d_long['steps_per_s']:.1f} | {cpu_ms:.1f} | {d_long['relay_ms_mean']:.2f} | "
                  f"{d_long['obs_ms_mean']:.2f} | {d_long['wait_ms_mean']:.1f} | {links:.0f} | "
                  f"{os.getloadavg()[0]:.1f} |", flush=True)


if __name__ == "__main__":
    main()
