"""Ray against the serial path: `vgai eval` wall time, the per-task overhead, moving one
episode's camera strips, and what that predicts for 8 and 32 nodes.

    .venv/bin/python bench/bench_cluster.py                                # the issue's figures
    .venv/bin/python bench/bench_cluster.py --controller vis-grnn-disk --seeds 1000:1010

1. `vgai eval --controller centralized,<vision controller> --seeds S --json`, serial and with
   `--workers 2`, wall time of the whole command (Ray's start-up included); the two JSON
   documents must be equal (the bench fails otherwise).
2. 2000 empty tasks on a local runtime of 2 workers: ms per task, after warm-up.
3. One episode's strips (T x N camera strips of the controller's checkpoint, uint8) put in the
   object store and read by a task: ms.
Then the prediction for W workers: ceil(S / W) x (serial time per seed) + S x overhead / W +
start-up, for an evaluation of S seeds and for a table of C cells x S seeds.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def timed_eval(argv: list[str]) -> tuple[float, dict]:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "vgai", "eval", *argv], cwd=ROOT, env=env,
                       capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        raise RuntimeError(r.stderr[-2000:])
    return wall, json.loads(r.stdout)


def _empty(_: int) -> None:
    return None


def _read(a: np.ndarray) -> int:
    return int(a.nbytes)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--controller", default="vis-dagnn-disk-f12")
    ap.add_argument("--seeds", default="1000:1020")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    print(f"`{' '.join(['python', *sys.argv])}`")
    base = ["--controller", f"centralized,{args.controller}", "--seeds", args.seeds, "--json"]
    t_serial, a = timed_eval(base)
    t_par, b = timed_eval([*base, "--workers", str(args.workers)])
    if a != b:
        raise SystemExit("the parallel evaluation differs from the serial one")
    seeds = len(a["controllers"]["centralized"]["per_seed"])
    print("\n| eval of centralized + " + args.controller + f", {seeds} seeds | wall s | speed-up |")
    print("|---|---|---|")
    print(f"| serial | {t_serial:.1f} | 1.00x |")
    print(f"| --workers {args.workers} | {t_par:.1f} | {t_serial / t_par:.2f}x |")
    print("(identical JSON: every per-seed cost equal)")

    import ray

    from vgai_agent.registry import make_controller
    from vgai_world.core.config import FlockConfig

    t0 = time.perf_counter()
    ray.init(address="local", num_cpus=args.workers, include_dashboard=False,
             logging_level="WARNING")
    t_init = time.perf_counter() - t0
    empty = ray.remote(num_cpus=1)(_empty)
    ray.get([empty.remote(i) for i in range(200)])  # warm the workers
    n_tasks = 2000
    t0 = time.perf_counter()
    ray.get([empty.remote(i) for i in range(n_tasks)])
    per_task = (time.perf_counter() - t0) / n_tasks
    cfg = FlockConfig()
    ctrl = make_controller(args.controller, cfg)
    shape = tuple(getattr(ctrl, "meta", {}).get("image_shape") or (36, 256))
    strips = np.random.default_rng(0).integers(0, 255, (cfg.steps, cfg.n, *shape), np.uint8)
    read = ray.remote(num_cpus=1)(_read)
    ray.get(read.remote(np.zeros(8, np.uint8)))
    t0 = time.perf_counter()
    ref = ray.put(strips)
    ray.get(read.remote(ref))
    t_move = time.perf_counter() - t0
    ray.shutdown()
    print("\n| Ray | value |")
    print("|---|---|")
    print(f"| local runtime start-up ({args.workers} workers) | {t_init:.1f} s |")
    print(f"| empty task, {args.workers} workers, after warm-up | {1e3 * per_task:.2f} ms |")
    print(f"| one episode's strips {strips.shape} ({strips.nbytes / 2**20:.0f} MiB): put + a "
          f"task reads them | {1e3 * t_move:.0f} ms |")
    per_seed = t_serial / seeds  # serial time per seed, start-up folded in (an upper bound)
    print(f"\nPredicted wall time (s): ceil(S/W) x {per_seed:.1f} s + S x {1e3 * per_task:.2f} "
          f"ms / W + {t_init:.0f} s start-up")
    print("| work | W = 1 | W = 8 | W = 32 |")
    print("|---|---|---|---|")
    for label, s in ((f"eval, {seeds} seeds", seeds), ("a table: 12 cells x 20 seeds", 240)):
        row = [s * per_seed] + [math.ceil(s / w) * per_seed + s * per_task / w + t_init
                                for w in (8, 32)]
        print(f"| {label} | " + " | ".join(f"{x:.0f}" for x in row) + " |")


if __name__ == "__main__":
    main()
