"""The vision loop's speed, this tree against another (issue 29), in one run.

    git worktree add /tmp/vgai-base 62ffff5        # the tree to compare with, once
    .venv/bin/python -m bench vision_speed --baseline /tmp/vgai-base [--repeats 3]

For each tree (this one and ``--baseline``), taking turns run by run so that the machine's
drift hits both alike, with this venv's Python and ``PYTHONPATH`` set to the tree:

- **swarm**: ``vgai swarm --json --controller vis-grnn-disk`` (N = 50, two agent hosts,
  lockstep, 100 steps, seed 0): steps/s of the world's step loop; then the same with
  ``--record``;
- **episode**: the in-process rollout ``vgai eval`` runs per seed (``rollout`` of
  ``vis-grnn-disk`` with its renderer, torch on one thread, N = 50, 100 steps): seconds per
  episode, seeds 1000:1003;
- **training**: scored agent-steps/s of ``vgai train``'s update (each tree's
  ``bench/perf/train.py``: ``trainer.window_loss``, backward, Adam) in the vision paper
  preset (vis-grnn, one window of 8 steps x 50 agents, 5 frames of 36 x 256, ``precision
  auto``), on synthetic strips, 2 torch threads;
- **real time** (``--realtime-scales``): ``vgai swarm --realtime --time-scale S --fallback
  zero`` for each S until fewer than 5 % of the actions are late.

Prints one table (median over ``--repeats``, and the ratio of this tree to the baseline), then
this tree's ``vgai swarm --profile`` split. ``--json FILE`` keeps every number.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

EPISODE = r"""
import json, sys, time, logging
import torch
logging.disable(logging.WARNING)
torch.set_num_threads(1)
from vgai_agent.registry import make_controller
from vgai_train.checkpoint import make_images
from vgai_world.core.config import FlockConfig
from vgai_world.core.rollout import rollout
cfg = FlockConfig(n=50)
ctrl = make_controller("vis-grnn-disk", cfg)
times, costs = [], []
with make_images(ctrl, cfg) as images:
    rollout(cfg, ctrl, seed=999, images=images)  # warm-up: GL contexts, oneDNN kernels
    split = [getattr(images, "phases", None), getattr(ctrl, "phases", None)]
    for p in split:
        if p is not None:
            p.reset()
    for seed in range(1000, 1003):
        t0 = time.perf_counter()
        traj = rollout(cfg, ctrl, seed=seed, images=images)
        times.append(time.perf_counter() - t0)
        costs.append(traj.cost)
steps = 3 * cfg.steps
ms = {}
for prefix, p in zip(("render/", "controller/"), split):
    if p is not None:
        ms.update({prefix + k: v for k, v in p.per_step_ms(steps).items()})
ms["step"] = 1e3 * sum(times) / steps
print(json.dumps({"episode_s": times, "costs": costs, "ms_per_step": ms}))
"""

TRAINING = r"""
import json, sys
import torch
torch.set_num_threads(2)
import importlib.util, pathlib
# each tree's own bench_train (its trainer, its set_precision), wherever that tree keeps it
path = next(p for p in (pathlib.Path("bench/perf/train.py"), pathlib.Path("bench/bench_train.py"))
            if p.exists())
spec = importlib.util.spec_from_file_location("bench_train", path)
mod = importlib.util.module_from_spec(spec)
spec.loader.exec_module(mod)
bench_train = mod.bench_train
from vgai_train.config import TrainConfig
from vgai_train.trainer import resolve_precision
train = TrainConfig(arch="vis-grnn", window=8, batch=1, max_rows=0, frames=5,
                    feature_norm=True)
precision = resolve_precision(train.precision)
sps, spu = bench_train("vis-grnn", train, 50, (36, 256), float(sys.argv[1]), precision)
print(json.dumps({"samples_per_s": sps, "s_per_update": spu, "precision": precision}))
"""


def _env(tree: Path) -> dict[str, str]:
    env = dict(os.environ, PYTHONPATH=str(tree))
    env.pop("VGAI_RENDER_THREADS", None)
    return env


def _run(tree: Path, argv: list[str], timeout: float = 900) -> dict:
    p = subprocess.run([sys.executable, *argv], cwd=tree, env=_env(tree), capture_output=True,
                       text=True, timeout=timeout)
    if p.returncode != 0:
        raise RuntimeError(f"{tree}: {' '.join(argv[:4])} exited {p.returncode}: "
                           f"{p.stderr[-1500:]}")
    return json.loads(p.stdout[p.stdout.index("{"):])


CONTROLLER = "vis-grnn-disk"
"""The shipped vision controller both trees have (the default of ``vgai swarm`` before issue 30
made it vis-dagnn-disk-f12): the same controller on both sides of every ratio."""


def swarm(tree: Path, *extra: str) -> dict:
    return _run(tree, ["-m", "vgai", "swarm", "--json", "--seed", "0", "--controller",
                       CONTROLLER, *extra])


def measure(tree: Path, what: str, args: argparse.Namespace, tmp: Path) -> dict:
    if what == "swarm":
        d = swarm(tree)
        return {"steps_per_s": d["steps_per_s"], "normalized_cost": d["normalized_cost"]}
    if what == "swarm --record":
        rec = tmp / f"{tree.name}-{time.monotonic_ns()}.mcap"
        try:
            d = swarm(tree, "--record", str(rec))
        except RuntimeError as e:  # a recorder that lost messages exits 1: count it, go on
            return {"steps_per_s": float("nan"), "error": str(e)[-300:]}
        finally:
            rec.unlink(missing_ok=True)
        return {"steps_per_s": d["steps_per_s"]}
    if what == "episode":
        d = _run(tree, ["-c", EPISODE])
        return {"episode_s": statistics.median(d["episode_s"]), "costs": d["costs"],
                "ms_per_step": d["ms_per_step"]}
    if what == "training":
        return _run(tree, ["-c", TRAINING, str(args.train_seconds)])
    raise ValueError(what)


def realtime(tree: Path, scales: list[float]) -> list[dict]:
    rows = []
    for s in scales:
        d = swarm(tree, "--realtime", "--time-scale", str(s), "--fallback", "zero")
        rows.append({"scale": s, "late_fraction": d["late_fraction"],
                     "normalized_cost": d["normalized_cost"]})
        if d["late_fraction"] < 0.05:
            break
    return rows


FIGURE = {"swarm": ("steps_per_s", "steps/s"), "swarm --record": ("steps_per_s", "steps/s"),
          "episode": ("episode_s", "s/episode"), "training": ("samples_per_s", "samples/s")}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--baseline", type=Path, required=True,
                    help="another checkout of vgai (e.g. a git worktree of an older commit)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--train-seconds", type=float, default=20.0)
    ap.add_argument("--only", default="swarm,swarm --record,episode,training",
                    help="comma list of what to measure")
    ap.add_argument("--realtime-scales", default="",
                    help="comma list of time scales to try in order, e.g. 2,3,4,6,8,12")
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args()
    trees = {"baseline": a.baseline.resolve(), "this": ROOT}
    for tree in trees.values():
        if not (tree / "vgai" / "__init__.py").is_file():
            raise SystemExit(f"--baseline {tree}: not a vgai checkout (no vgai/__init__.py)")
    head = {k: subprocess.run(["git", "-C", str(t), "rev-parse", "--short", "HEAD"],
                              capture_output=True, text=True).stdout.strip()
            for k, t in trees.items()}
    print(f"# bench/perf/vision_speed.py  {time.strftime('%Y-%m-%d %H:%M')}  "
          f"{platform.processor() or platform.machine()} cores={os.cpu_count()}  "
          f"this={head['this']} baseline={head['baseline']}", flush=True)
    print(f"# {' '.join([Path(sys.executable).name, *sys.argv])}", flush=True)
    tmp = Path(os.environ.get("TMPDIR", "/tmp"))
    results: dict[str, dict[str, list[dict]]] = {}
    for what in [w.strip() for w in a.only.split(",") if w.strip()]:
        results[what] = {k: [] for k in trees}
        for r in range(a.repeats):
            for k in (("baseline", "this") if r % 2 == 0 else ("this", "baseline")):
                results[what][k].append(measure(trees[k], what, a, tmp))
                key = FIGURE[what][0]
                print(f"  {what:<15} {k:<8} run {r + 1}: {results[what][k][-1][key]:.3f}",
                      flush=True)
    print(f"\n| measure | unit | baseline ({head['baseline']}) | this ({head['this']}) | "
          f"this / baseline |")
    print("|---|---|---|---|---|")
    for what, per in results.items():
        key, unit = FIGURE[what]
        ok = {k: [x[key] for x in v if "error" not in x] for k, v in per.items()}
        failed = {k: len(v) - len(ok[k]) for k, v in per.items()}
        b = statistics.median(ok["baseline"]) if ok["baseline"] else float("nan")
        t = statistics.median(ok["this"]) if ok["this"] else float("nan")
        ratio = b / t if key == "episode_s" else t / b
        note = "".join(f" ({n} {k} run(s) failed)" for k, n in failed.items() if n)
        print(f"| {what} | {unit} | {b:.3f} | {t:.3f} | {ratio:.2f}x "
              f"{'faster' if key == 'episode_s' else ''}{note} |")
    if a.realtime_scales:
        scales = [float(s) for s in a.realtime_scales.split(",")]
        results["realtime"] = {k: realtime(t, scales) for k, t in trees.items()}
        for k, rows in results["realtime"].items():
            cells = ", ".join(f"S={r['scale']:g}: {100 * r['late_fraction']:.1f} % late "
                              f"(cost {r['normalized_cost']:.2f})" for r in rows)
            print(f"real time, {k}: {cells}")
    if "episode" in results:
        print("\nthis tree, in-process episode (ms per step; the rest of `step` is the radio, "
              "the expert-free physics and the rollout's bookkeeping):")
        for name, ms in results["episode"]["this"][-1]["ms_per_step"].items():
            print(f"  {name:<22} {ms:8.2f}")
    prof = swarm(ROOT, "--profile")["profile"]
    results["profile"] = prof
    print("\nthis tree, `vgai swarm --profile` (ms per step):")
    for name, ms in prof["world_ms_per_step"].items():
        print(f"  world  {name:<18} {ms:8.2f}")
    for h in prof["hosts"]:
        for name, ms in h["ms_per_round"].items():
            print(f"  {h['host']:<13} {name:<18} {ms:8.2f}")
    if a.json is not None:
        a.json.write_text(json.dumps({"heads": head, "results": results}, indent=1))


if __name__ == "__main__":
    main()
