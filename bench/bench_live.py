"""Step rate of a distributed run with the live Rerun view on vs off.

    .venv/bin/python bench/bench_live.py                       # N = 8 and 50, 200 steps, 3 repeats
    .venv/bin/python bench/bench_live.py --n 8 --steps 100 --repeats 1

Each configuration runs ``vgai swarm --json`` (local controller, seed 0) alternately without and
with ``--viz serve:PORT`` plus a connected client (``rerun --save``, no display), so the live
viewer really encodes and ships every step; the figure is the world's step loop (steps/s from
its summary), best and median over the repeats. The viewer is a separate subscriber process:
what it costs the run is CPU it takes from the world and the agents on a shared machine.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from vgai_world.recording.live import rerun_binary
from vgai_world.runtime.transport import free_port

ROOT = Path(__file__).resolve().parents[1]
RERUN = rerun_binary() or "rerun"
"""The native binary, not the `rerun` wrapper script (stopping the wrapper leaves it behind)."""


def swarm(n: int, steps: int, live: bool, tmp: Path) -> float:
    argv = [sys.executable, "-m", "vgai", "swarm", "--n", str(n), "--steps", str(steps),
            "--seed", "0", "--controller", "local", "--json"]
    client = None
    if live:
        port = free_port()
        argv += ["--viz", f"serve:{port}"]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.Popen(argv, cwd=tmp, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, env=env)
    if live:  # the client connects while the swarm starts; the server buffers what it missed
        client = subprocess.Popen([RERUN, "--save", str(tmp / "live.rrd"), "--bind", "127.0.0.1",
                                   "--port", str(free_port()),
                                   f"rerun+http://127.0.0.1:{port}/proxy"],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    out, err = p.communicate(timeout=900)
    if client is not None:
        try:
            client.wait(timeout=30)
        except subprocess.TimeoutExpired:
            client.kill()
            client.wait()
    if p.returncode != 0:
        raise RuntimeError(err[-2000:])
    return float(json.loads(out)["steps_per_s"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[8, 50])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    print("| N | steps | live view | steps/s best | steps/s median |")
    print("|---|---|---|---|---|")
    with tempfile.TemporaryDirectory(prefix="vgai_bench_live_") as d:
        for n in args.n:
            rates: dict[bool, list[float]] = {False: [], True: []}
            for _ in range(args.repeats):
                for live in (False, True):
                    rates[live].append(swarm(n, args.steps, live, Path(d)))
            for live in (False, True):
                r = rates[live]
                print(f"| {n} | {args.steps} | {'on' if live else 'off'} | {max(r):.1f} | "
                      f"{statistics.median(r):.1f} |", flush=True)


if __name__ == "__main__":
    main()
