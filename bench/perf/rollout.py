"""In-process rollout speed (steps/s) with the centralized expert, both link models.

    .venv/bin/python -m bench rollout            # N = 50, 200, 1000
    .venv/bin/python -m bench rollout --n 50 200

Each step computes the radio graph (KD-tree disk or KNN), the expert (O(N) consensus + KD-tree
pairs within rho) and one MuJoCo RK4 step. Printed per N: steps/s and ms/step, and ms/step
divided by N log N to show the growth.
"""

from __future__ import annotations

import argparse
import math
import platform
import time

from vgai_world.core.config import FlockConfig
from vgai_world.core.expert import CentralizedController
from vgai_world.core.init import sample_initial_state
from vgai_world.core.rollout import rollout


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, nargs="+", default=[50, 200, 1000])
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    print(f"# bench_rollout  machine: {platform.machine()} {platform.processor() or ''} "
          f"cores={__import__('os').cpu_count()}  command: python -m bench rollout "
          f"--n {' '.join(map(str, a.n))} --steps {a.steps}")
    print(f"{'N':>6} {'comm':>5} {'steps/s':>9} {'ms/step':>9} {'us/(N log N)':>13}")
    for n in a.n:
        for comm in ("disk", "knn"):
            cfg = FlockConfig(n=n, steps=a.steps, comm=comm, k_nn=min(10, n - 1))
            init = sample_initial_state(cfg, 0)
            ctl = CentralizedController.from_config(cfg)
            best = math.inf
            for _ in range(a.repeats):
                t0 = time.perf_counter()
                rollout(cfg, ctl, seed=0, init=init)
                best = min(best, time.perf_counter() - t0)
            ms = 1e3 * best / a.steps
            print(f"{n:>6} {comm:>5} {a.steps / best:>9.0f} {ms:>9.3f} "
                  f"{1e3 * ms / (n * math.log(n)):>13.3f}")


if __name__ == "__main__":
    main()
