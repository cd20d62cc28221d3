"""Ray against the serial path: `vgai eval` wall time, the per-task overhead, moving one
episode's camera strips, training data generation, experiment cells, and what that predicts
for 8 and 32 nodes.

    .venv/bin/python -m bench cluster                                # the issue's figures
    .venv/bin/python -m bench cluster --controller vis-grnn-disk --seeds 1000:1010
    .venv/bin/python -m bench cluster --what data --episodes 4       # data generation
    .venv/bin/python -m bench cluster --what cells --budget 50       # experiment cells

`--what data`: one expert round and one DAgger round (learner: the shipped `vis-grnn-disk`, its
36 x 64 strips, beta = 0.33) of `--episodes` N = 50 episodes with camera strips, collected by
`data.generate_round` serially and on `--workers` (Ray's start-up included), torch on one
thread in both; the episode files must be equal (the bench fails otherwise). Then the learner's
weights put in the object store and read by a task.

`--what cells`: `vgai experiment II --columns 1,2 --rows grnn --budget B --seeds S` (two
perfect-state GRNN cells trained from scratch, then the table's evaluation in the calling
process), serial and with `--workers`, whole commands into fresh folders; the scores must be
equal.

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

ROOT = Path(__file__).resolve().parents[2]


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


def _same_files(a: Path, b: Path) -> bool:
    fa = sorted(p.relative_to(a) for p in a.rglob("*.npz"))
    if fa != sorted(p.relative_to(b) for p in b.rglob("*.npz")):
        return False
    for f in fa:
        with np.load(a / f) as x, np.load(b / f) as y:
            if x.files != y.files or not all(np.array_equal(x[k], y[k]) for k in x.files):
                return False
    return True


def _weights_once(policy: object) -> int:
    return sum(p.numel() for p in policy.parameters())


def bench_data(args: argparse.Namespace) -> None:
    """Expert and DAgger rounds of paper-size vision episodes, serial against Ray."""
    import tempfile

    import ray
    import torch

    from vgai_agent.registry import make_controller
    from vgai_train.cluster import Cluster, ray_runtime
    from vgai_train.data import generate_round
    from vgai_train.trainer import image_source
    from vgai_world.core.config import FlockConfig

    torch.set_num_threads(1)
    flock = FlockConfig()
    learner = make_controller("vis-grnn-disk", flock)
    render = learner.meta["render"]
    seeds = list(range(args.episodes))
    rounds = ((0, None, 1.0), (1, learner, 0.33))
    with tempfile.TemporaryDirectory(dir=ROOT / "runs") as tmp:
        serial, busy = [], []
        for rnd, who, beta in rounds:
            t0, c0 = time.perf_counter(), time.process_time()
            src = image_source(flock, render)
            generate_round(Path(tmp) / "s", flock, seeds, rnd, who, beta, src, keep_images=True)
            src.close()
            serial.append(time.perf_counter() - t0)
            busy.append((time.process_time() - c0) / serial[-1])  # cores the serial one uses
        cluster = Cluster(workers=args.workers)
        on_ray = []
        t0 = time.perf_counter()
        with ray_runtime(cluster):  # one runtime for both rounds, as vgai train holds it
            t_init = time.perf_counter() - t0
            for rnd, who, beta in rounds:
                t0 = time.perf_counter()
                generate_round(Path(tmp) / "p", flock, seeds, rnd, who, beta, None,
                               keep_images=True, cluster=cluster, render=render, threads=1)
                on_ray.append(time.perf_counter() - t0)
        if not _same_files(Path(tmp) / "s", Path(tmp) / "p"):
            raise SystemExit("the Ray episodes differ from the serial ones")
    rows = [("expert (the workers' first tasks: imports, GL context)", serial[0], on_ray[0]),
            ("DAgger (learner vis-grnn-disk, beta 0.33)", serial[1], on_ray[1]),
            (f"both rounds (+ {t_init:.1f} s Ray start-up)", sum(serial),
             sum(on_ray) + t_init)]
    print(f"\n| round of {args.episodes} episodes, N = 50, 100 steps, strips "
          f"{tuple(learner.meta['image_shape'])} | serial s | cores the serial one keeps busy "
          f"| --workers {args.workers} s | speed-up | serial s per episode |")
    print("|---|---|---|---|---|---|")
    for k, (label, t_s, t_p) in enumerate(rows):
        per = f"{t_s / args.episodes:.1f}" if k < 2 else "–"
        cores = f"{busy[k]:.2f}" if k < 2 else "–"
        print(f"| {label} | {t_s:.1f} | {cores} | {t_p:.1f} | {t_s / t_p:.2f}x | {per} |")
    print("(identical episode files)")
    ray.init(address="local", num_cpus=args.workers, include_dashboard=False,
             logging_level="WARNING")
    read = ray.remote(num_cpus=1)(_weights_once)
    ray.get(read.remote(torch.nn.Linear(1, 1)))  # a warm worker
    t0 = time.perf_counter()
    ray.get(read.remote(ray.put(learner.policy)))
    t_put = time.perf_counter() - t0
    ray.shutdown()
    mib = sum(p.numel() * p.element_size() for p in learner.policy.state_dict().values())
    print(f"\nthe learner's policy ({mib / 2**20:.1f} MiB of weights) put in the object store "
          f"and unpickled by a task: {1e3 * t_put:.0f} ms (once per worker per round)")


def _trained_s(stderr: str) -> list[float]:
    """The cells' training times the log reports ("trained RUN in X s")."""
    import re

    return [float(x) for x in re.findall(r"trained \S+ in (\d+) s", stderr)]


def bench_cells(args: argparse.Namespace) -> None:
    """Two Table II cells trained from scratch, serial against Ray, whole commands; and the
    machine's own ceiling: the two cells as two plain processes at once (no Ray)."""
    import tempfile

    argv = ["experiment", "II", "--columns", "1,2", "--rows", "grnn", "--comm", "disk",
            "--budget", str(args.budget), "--seeds", args.cell_seeds]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    walls, scores, each = [], [], []
    with tempfile.TemporaryDirectory(dir=ROOT / "runs") as tmp:
        for extra in ([], ["--workers", str(args.workers)]):
            out = Path(tmp) / ("p" if extra else "s")
            t0 = time.perf_counter()
            r = subprocess.run([sys.executable, "-m", "vgai", *argv, "--out", str(out),
                                *extra], cwd=ROOT, env=env, capture_output=True, text=True)
            walls.append(time.perf_counter() - t0)
            if r.returncode != 0:
                raise RuntimeError(r.stderr[-2000:])
            each.append(_trained_s(r.stderr))
            doc = json.loads((out / "paper" / "table-II.json").read_text())
            scores.append({(c["comm"], c["value"], c["row"]): c["ours"] for c in doc["cells"]})
        t0 = time.perf_counter()
        procs = [subprocess.Popen([sys.executable, "-m", "vgai", *argv[:3], col, *argv[4:],
                                   "--out", str(Path(tmp) / f"c{col}")], cwd=ROOT, env=env,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
                 for col in ("1", "2")]
        errs = [pr.communicate()[1] for pr in procs]
        walls.append(time.perf_counter() - t0)
        if any(pr.returncode for pr in procs):
            raise RuntimeError(errs[0][-2000:] + errs[1][-2000:])
        each.append([t for e in errs for t in _trained_s(e)])
    if scores[0] != scores[1]:
        raise SystemExit("the cells trained on Ray score differently from the serial ones")
    print(f"\n| `vgai {' '.join(argv)}` (2 GRNN cells, 1 thread each) | wall s | speed-up "
          f"| each cell's training s |")
    print("|---|---|---|---|")
    for label, wall, e in zip(("serial", f"--workers {args.workers}",
                               "two plain processes at once, one column each (no Ray)"),
                              walls, each, strict=True):
        print(f"| {label} | {wall:.1f} | {walls[0] / wall:.2f}x | "
              f"{', '.join(f'{t:.0f}' for t in e)} |")
    print("(serial and Ray: the same table, every score equal)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--what", default="eval", help="comma list of eval, data, cells")
    ap.add_argument("--controller", default="vis-dagnn-disk-f12")
    ap.add_argument("--seeds", default="1000:1020")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--episodes", type=int, default=4, help="episodes per round (data)")
    ap.add_argument("--budget", type=int, default=50, help="updates per phase (cells)")
    ap.add_argument("--cell-seeds", default="1000:1004", help="the table's eval seeds (cells)")
    args = ap.parse_args()
    print(f"`{' '.join(['python', *sys.argv])}`")
    what = set(args.what.split(","))
    if "data" in what:
        bench_data(args)
    if "cells" in what:
        bench_cells(args)
    if "eval" in what:
        bench_eval(args)


def bench_eval(args: argparse.Namespace) -> None:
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
