"""Statistics of the initial-state sampler for both discs (the table in docs/INIT.md).

    .venv/bin/python -m bench init_stats --seeds 20
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.sparse.csgraph import connected_components

from vgai_world.core.config import FlockConfig
from vgai_world.core.graph import disk_graph
from vgai_world.core.init import sample_initial_state


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=20)
    a = ap.parse_args()
    print(f"{'disc':>10} {'N':>4} {'redraws mean/max':>17} {'components':>11} {'degree':>7} "
          f"{'ms/state':>9}")
    for disc in ("quarter_n", "sqrt_n"):
        for n in (50, 75):
            cfg = FlockConfig(n=n, init_disc=disc)
            red, comp, deg = [], [], []
            t0 = time.perf_counter()
            for s in range(a.seeds):
                st = sample_initial_state(cfg, s)
                adj = disk_graph(st.positions, cfg.radius)
                red.append(st.redraws)
                comp.append(connected_components(adj)[0])
                deg.append(adj.sum(1).mean())
            ms = 1e3 * (time.perf_counter() - t0) / a.seeds
            print(f"{disc:>10} {n:>4} {np.mean(red):>10.1f}/{max(red):<6} {np.mean(comp):>11.1f} "
                  f"{np.mean(deg):>7.1f} {ms:>9.2f}")


if __name__ == "__main__":
    main()
