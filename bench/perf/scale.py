"""Large swarms on edge lists: init, rollout speed and memory, per-step scaling, flocking at scale.

    PYTHONPATH=. .venv/bin/python -m bench scale                       # every section
    PYTHONPATH=. .venv/bin/python -m bench scale --sections rollout scaling
    PYTHONPATH=. .venv/bin/python -m bench scale --sections scaling --baseline /tmp/dense
        # /tmp/dense: `git archive b16c346 | tar -x -C /tmp/dense`, the last dense-(N, N) tree,
        # timed with the same child loop for N <= --baseline-max

Sections (every swarm on the constant-density disc, 2.25 agents/m^2, `--init-disc
constant_density`; disk R = 1.5 m, KNN K = 10):
- ``init``: seconds to sample the initial state at N = 10,000 (``--seeds`` seeds).
- ``rollout``: at N = 10,000, the centralized expert (disk, KNN), the position-based ``local``
  controller (disk) and the shipped perfect-state DAGNN ``dagnn-disk`` (disk; fp32, and with
  ``--bf16`` its MLP under CPU bf16 autocast): steps/s, ms/step split into radio (graph, link
  fates, relay), controller, physics + record (MuJoCo RK4 step, cost, edge record), the
  one-off episode setup (MuJoCo model compile or copy), and the peak RSS of the process.
- ``scaling``: ms/step of the centralized expert (disk) for N = 50 ... 10,000 and the exponent
  b of a least-squares fit ms/step = a N^b (over all N, and over N >= 1000).
- ``files``: the centralized expert's N = 10,000, 100-step trajectory (disk) saved and loaded
  (``Trajectory.save``: edge series, deflate level 1): file size, seconds, the edge series' bytes
  in memory, and what the dense format 1 (bit-packed (T, N, N) ``adj`` and ``reach``) would hold.
- ``flock``: do the shipped perfect-state controllers trained at N = 50 (dagnn-disk, grnn-disk)
  still flock at N = 1000 (and 10,000)? ``vgai_train.evaluate``'s normalized cost (cost /
  centralized cost on the same initial state) against the local controller, ``--flock-seeds``
  seeds per N.

Every measurement runs in a fresh child process (``--one``), so its peak RSS is its own. The
child's step loop is ``core.rollout.rollout``'s (deliver, observe, act, submit, apply), timed per
phase. Torch runs on ``--threads`` threads (default 1, the shipped checkpoints' setting).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import resource
import shlex
import subprocess
import sys
import time

import numpy as np

K_NN = 10


def _cfg(n: int, comm: str = "disk", steps: int = 100):
    from vgai_world.core.config import FlockConfig

    return FlockConfig(n=n, steps=steps, comm=comm, k_nn=min(K_NN, n - 1),
                       init_disc="constant_density")


def _controller(name: str, cfg, bf16: bool = False):
    if name == "centralized":
        from vgai_world.core.expert import CentralizedController
        return CentralizedController.from_config(cfg)
    if name == "local":
        from vgai_agent.local import LocalController
        return LocalController.from_config(cfg)
    import logging

    from vgai_agent.registry import make_controller
    logging.getLogger("vgai_agent.learned").setLevel(logging.ERROR)  # "trained at N = 50"
    ctrl = make_controller(name, cfg)
    if bf16:
        ctrl.policy.set_gnn_precision("bf16")
    return ctrl


def child(spec: dict) -> dict:
    """One timed episode (or init) in this process; returns the measurements."""
    import torch

    torch.set_num_threads(spec.get("threads", 1))
    from vgai_world.core.controller import StepInput
    from vgai_world.core.episode import Episode
    from vgai_world.core.init import sample_initial_state

    if spec["kind"] == "files":
        return _files(spec)
    cfg = _cfg(spec["n"], spec.get("comm", "disk"), spec.get("steps", 100))
    if spec["kind"] == "init":
        secs = []
        for seed in range(spec["seeds"]):
            t0 = time.perf_counter()
            st = sample_initial_state(cfg, seed)
            secs.append(time.perf_counter() - t0)
        return {"secs": secs, "redraws": int(st.redraws), "rss_mb": _rss_mb()}
    init = sample_initial_state(cfg, spec.get("seed", 0))
    ctrl = _controller(spec["controller"], cfg, spec.get("bf16", False))
    t0 = time.perf_counter()
    ep = Episode(cfg, spec.get("seed", 0), init)
    setup = time.perf_counter() - t0
    ctrl.reset(cfg.n)
    placeholder = np.zeros(int(getattr(ctrl, "payload_nbytes", 0)), np.uint8)
    radio = act = phys = 0.0
    t_start = time.perf_counter()
    while not ep.done:
        a = time.perf_counter()
        relay, obs = ep.deliver(), ep.observe()
        adj = getattr(relay, "received", None)
        step = StepInput(obs.t, obs.positions, obs.velocities,
                         adj if adj is not None else relay.delivered)
        b = time.perf_counter()
        u = ctrl.act(step)
        c = time.perf_counter()
        if hasattr(ep, "submit_all"):
            ep.submit_all(placeholder)
        else:  # the dense tree's rollout: one submit per agent
            for i in range(cfg.n):
                ep.submit(i, placeholder)
        ep.apply(u)
        d = time.perf_counter()
        radio, act, phys = radio + b - a, act + c - b, phys + d - c
    total = time.perf_counter() - t_start
    s = cfg.steps
    edges = (ep.links.total / s) if hasattr(ep, "links") else float(ep.reach.sum() / s)
    return {"steps": s, "ms_step": 1e3 * total / s, "steps_per_s": s / total,
            "radio_ms": 1e3 * radio / s, "controller_ms": 1e3 * act / s,
            "physics_ms": 1e3 * phys / s, "setup_s": setup, "edges_per_step": edges,
            "cost": float(ep.cost), "rss_mb": _rss_mb()}


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB


def run_child(spec: dict, tree: str | None = None) -> dict:
    env = dict(os.environ)
    if tree:
        env["PYTHONPATH"] = tree
    out = subprocess.run([sys.executable, __file__, "--one", json.dumps(spec)], env=env,
                         capture_output=True, text=True, check=False)
    if out.returncode != 0:
        return {"error": out.stderr.strip().splitlines()[-1] if out.stderr.strip() else
                f"exit {out.returncode}"}
    return json.loads(out.stdout.strip().splitlines()[-1])


def _load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"{one:.1f} / {five:.1f} / {fifteen:.1f}"


def section_init(a) -> None:
    r = run_child({"kind": "init", "n": 10_000, "seeds": a.seeds})
    print(f"\n## init (load {_load()})\n")
    print("| N | disc | seeds | s/state mean | max | peak RSS MB |")
    print("|---|---|---|---|---|---|")
    print(f"| 10000 | constant_density | {a.seeds} | {np.mean(r['secs']):.2f} | "
          f"{max(r['secs']):.2f} | {r['rss_mb']:.0f} |")


def _row(label: str, r: dict) -> str:
    if "error" in r:
        return f"| {label} | error: {r['error']} ||||||||"
    return (f"| {label} | {r['steps']} | {r['steps_per_s']:.2f} | {r['ms_step']:.1f} | "
            f"{r['radio_ms']:.1f} | {r['controller_ms']:.1f} | {r['physics_ms']:.1f} | "
            f"{r['setup_s']:.1f} | {r['edges_per_step']:.0f} | {r['rss_mb']:.0f} |")


_HEAD = ("| run | steps | steps/s | ms/step | radio ms | controller ms | physics + record ms | "
         "setup s | links/step | peak RSS MB |\n|---|---|---|---|---|---|---|---|---|---|")


def section_rollout(a) -> None:
    n = a.n
    runs = [("centralized", "disk", a.steps), ("centralized", "knn", a.steps),
            ("local", "disk", a.steps), ("dagnn-disk", "disk", a.learned_steps)]
    runs = [r for r in runs if f"{r[0]}-{r[1]}" in a.runs]
    print(f"\n## rollout, N = {n} (load before {_load()})\n")
    print(_HEAD)
    for ctrl, comm, steps in runs:
        r = run_child({"kind": "rollout", "n": n, "comm": comm, "controller": ctrl,
                       "steps": steps, "threads": a.threads})
        print(_row(f"{ctrl} {comm}", r), flush=True)
        if ctrl == "dagnn-disk" and a.bf16:
            r = run_child({"kind": "rollout", "n": n, "comm": comm, "controller": ctrl,
                           "steps": steps, "threads": a.threads, "bf16": True})
            print(_row(f"{ctrl} {comm} (MLP bf16)", r), flush=True)
    print(f"(load after {_load()})")


def _fit(ns: list[int], ms: list[float]) -> float:
    b, _ = np.polyfit(np.log(ns), np.log(ms), 1)
    return float(b)


def section_scaling(a) -> None:
    print(f"\n## per-step time vs N, centralized expert, disk (load before {_load()})\n")
    print(_HEAD.replace("| run |", "| N |"))
    ns, ms = [], []
    for n in a.scale_n:
        steps = a.scale_steps if n < 5000 else max(10, a.scale_steps // 2)
        r = run_child({"kind": "rollout", "n": n, "comm": "disk", "controller": "centralized",
                       "steps": steps})
        print(_row(str(n), r), flush=True)
        if "error" not in r:
            ns.append(n)
            ms.append(r["ms_step"])
    if len(ns) >= 2:
        big = [(n, m) for n, m in zip(ns, ms, strict=True) if n >= 1000]
        tail = f", over N >= 1000: b = {_fit(*zip(*big, strict=True)):.2f}" if len(big) >= 2 else ""
        print(f"\nfit ms/step = a N^b: over all N b = {_fit(ns, ms):.2f}{tail}")
    if a.baseline:
        print(f"\ndense (N, N) tree {a.baseline}, same loop:\n")
        print(_HEAD.replace("| run |", "| N |"))
        for n in [n for n in a.scale_n if n <= a.baseline_max]:
            r = run_child({"kind": "rollout", "n": n, "comm": "disk",
                           "controller": "centralized", "steps": a.scale_steps}, a.baseline)
            print(_row(f"{n} (dense)", r), flush=True)
    print(f"(load after {_load()})")


def section_files(a) -> None:
    r = run_child({"kind": "files", "n": a.n, "steps": a.steps})
    print(f"\n## trajectory file, N = {a.n}, {a.steps} steps (load {_load()})\n")
    print("| file MB | save s | load s | edges heard / graph | edge series in memory MB | "
          "dense format 1 MB (bit-packed adj + reach, before compression) |")
    print("|---|---|---|---|---|---|")
    if "error" in r:
        print(f"| error: {r['error']} |||||")
        return
    print(f"| {r['file_mb']:.0f} | {r['save_s']:.1f} | {r['load_s']:.1f} | {r['heard']} / "
          f"{r['graph']} | {r['memory_mb']:.0f} | {r['dense_mb']:.0f} |")


def _files(spec: dict) -> dict:
    import tempfile
    from pathlib import Path

    from vgai_world.core.expert import CentralizedController
    from vgai_world.core.rollout import Trajectory, rollout

    cfg = _cfg(spec["n"], "disk", spec["steps"])
    tr = rollout(cfg, CentralizedController.from_config(cfg), seed=0)
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "t.npz"
        t0 = time.perf_counter()
        tr.save(path, cfg)
        t1 = time.perf_counter()
        back, _ = Trajectory.load(path)
        t2 = time.perf_counter()
        size = path.stat().st_size
    n, t = cfg.n, cfg.steps
    return {"file_mb": size / 2**20, "save_s": t1 - t0, "load_s": t2 - t1,
            "heard": back.heard.total, "graph": back.graph.total,
            "memory_mb": (tr.heard.nbytes + tr.graph.nbytes) / 2**20,
            "dense_mb": 2 * t * n * math.ceil(n / 8) / 2**20, "rss_mb": _rss_mb()}


def section_flock(a) -> None:
    import logging

    import torch

    from vgai_train.evaluate import evaluate

    torch.set_num_threads(a.threads)
    logging.getLogger("vgai_agent.learned").setLevel(logging.ERROR)
    for k, n in enumerate(a.flock_n):
        cfg = _cfg(n)
        seeds = list(range(a.flock_seeds[min(k, len(a.flock_seeds) - 1)]))
        ctrls = [_controller(c, cfg) for c in ("local", "dagnn-disk", "grnn-disk")]
        t0 = time.perf_counter()
        res = evaluate(cfg, ctrls, seeds, progress=False)
        wall = time.perf_counter() - t0
        print(f"\n## flocking at N = {n} (constant density, {cfg.steps} steps, seeds "
              f"{seeds[0]}..{seeds[-1]}; {wall:.0f} s; load {_load()})\n")
        print("| controller | normalized cost (mean ± std) | raw cost (mean) | final spread m/s "
              "| converged |")
        print("|---|---|---|---|---|")
        for s in res:
            g = s.aggregate()
            print(f"| {s.name} | {g['normalized_mean']:.2f} ± {g['normalized_std']:.2f} | "
                  f"{g['cost_mean']:.1f} | {g['final_spread_mean']:.2f} | "
                  f"{g['converged_fraction']:.0%} |", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--one", help=argparse.SUPPRESS)
    ap.add_argument("--sections", nargs="+",
                    default=["init", "rollout", "scaling", "files", "flock"],
                    choices=["init", "rollout", "scaling", "files", "flock"])
    ap.add_argument("--n", type=int, default=10_000, help="N of the rollout section")
    ap.add_argument("--steps", type=int, default=100, help="steps of the rollout section")
    ap.add_argument("--learned-steps", type=int, default=20, help="steps of the DAGNN rollout")
    ap.add_argument("--bf16", action="store_true", help="also time the DAGNN with a bf16 MLP")
    ap.add_argument("--runs", nargs="+", default=["centralized-disk", "centralized-knn",
                                                  "local-disk", "dagnn-disk-disk"],
                    help="rollout section runs, <controller>-<comm>")
    ap.add_argument("--seeds", type=int, default=3, help="init seeds")
    ap.add_argument("--scale-n", type=int, nargs="+", default=[50, 200, 1000, 5000, 10_000])
    ap.add_argument("--scale-steps", type=int, default=40)
    ap.add_argument("--baseline", help="a dense-(N, N) source tree to time in scaling")
    ap.add_argument("--baseline-max", type=int, default=2000)
    ap.add_argument("--flock-n", type=int, nargs="+", default=[1000])
    ap.add_argument("--flock-seeds", type=int, nargs="+", default=[3],
                    help="seeds per --flock-n entry (the last one repeats)")
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()
    if a.one:
        print(json.dumps(child(json.loads(a.one))))
        return
    env = f"PYTHONPATH={os.environ['PYTHONPATH']} " if os.environ.get("PYTHONPATH") else ""
    print(f"# command: {env}{shlex.join([sys.executable, *sys.argv])}")
    print(f"# {time.strftime('%Y-%m-%d %H:%M')}  machine: {platform.machine()} "
          f"{platform.processor() or ''} cpus={os.cpu_count()} load average {_load()}  "
          f"python {platform.python_version()} numpy {np.__version__}")
    for name in a.sections:
        {"init": section_init, "rollout": section_rollout, "scaling": section_scaling,
         "files": section_files, "flock": section_flock}[name](a)


if __name__ == "__main__":
    main()
