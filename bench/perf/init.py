"""Initial-state sampling time per N, for the paper-code disc and the constant-density disc.

    .venv/bin/python -m bench init                       # N = 50 ... 10,000, 3 seeds
    .venv/bin/python -m bench init --n 1000 --reference-max 1000

Per (disc, N): the disc radius and density, how many seeds gave a valid state, redraws
(mean/max), seconds per state (mean/max) and microseconds per redraw. Every state is re-checked
with the whole-swarm ``violations``. ``quarter_n`` (radius N^(1/4)) gets denser as sqrt(N): once
a size exhausts ``--max-redraws`` on a seed it is reported infeasible and larger sizes are
skipped. Up to ``--reference-max`` the old whole-swarm re-check sampler is timed on seed 0 too,
and its draws are compared with the incremental one's (``same`` column).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import shlex
import sys
import time

import numpy as np

from vgai_world.core.config import ConfigError, FlockConfig
from vgai_world.core.init import _sample_initial_state_reference, sample_initial_state, violations


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, nargs="+", default=[50, 200, 1000, 2000, 5000, 10_000])
    ap.add_argument("--discs", nargs="+", default=["quarter_n", "constant_density"])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--max-redraws", type=int, default=FlockConfig.max_redraws)
    ap.add_argument("--reference-max", type=int, default=200,
                    help="time the old O(N^2)-per-redraw sampler up to this N (seed 0)")
    a = ap.parse_args()
    env = f"PYTHONPATH={os.environ['PYTHONPATH']} " if os.environ.get("PYTHONPATH") else ""
    print(f"# command: {env}{shlex.join([sys.executable, *sys.argv])}")
    print(f"# machine: {platform.machine()} {platform.processor() or ''} cpus={os.cpu_count()} "
          f"load={os.getloadavg()[0]:.1f}  python {platform.python_version()} numpy "
          f"{np.__version__}")
    print("| disc | N | disc radius (m) | agents/m^2 | valid | redraws mean/max | s/state "
          "mean/max | us/redraw | reference s | same |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for disc in a.discs:
        infeasible_at = None
        for n in a.n:
            cfg = FlockConfig(n=n, init_disc=disc, max_redraws=a.max_redraws)
            head = (f"| {disc} | {n} | {cfg.disc_radius:.2f} | "
                    f"{n / (math.pi * cfg.disc_radius**2):.1f} |")
            if infeasible_at is not None:
                print(f"{head} skipped (N = {infeasible_at} already infeasible) ||||||")
                continue
            red, secs, ok = [], [], 0
            failure = None
            for seed in range(a.seeds):
                t0 = time.perf_counter()
                try:
                    s = sample_initial_state(cfg, seed)
                except ConfigError:
                    failure = (seed, time.perf_counter() - t0)
                    break
                secs.append(time.perf_counter() - t0)
                red.append(s.redraws)
                ok += len(violations(s.positions, cfg)) == 0
            if failure is not None:
                infeasible_at = n
                print(f"{head} 0/{len(red) + 1}: seed {failure[0]} no valid state within "
                      f"{a.max_redraws} redraws ({failure[1]:.1f} s) ||||||")
                continue
            ref, same = "", ""
            if n <= a.reference_max:
                t0 = time.perf_counter()
                r = _sample_initial_state_reference(cfg, 0)
                ref = f"{time.perf_counter() - t0:.3f}"
                s = sample_initial_state(cfg, 0)
                same = str(r.redraws == s.redraws and r.positions.tobytes() == s.positions.tobytes()
                           and r.velocities.tobytes() == s.velocities.tobytes())
            us = 1e6 * sum(secs) / max(sum(red), 1)
            print(f"{head} {ok}/{len(secs)} | {np.mean(red):.0f}/{max(red)} | "
                  f"{np.mean(secs):.3f}/{max(secs):.3f} | {us:.0f} | {ref} | {same} |")


if __name__ == "__main__":
    main()
