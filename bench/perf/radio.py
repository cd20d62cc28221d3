"""Radio cost per step: the built-in link models against the ns-3 backend (issue 31, part 5).

    PYTHONPATH=. .venv/bin/python -m bench radio                      # N = 50, 200, 1000
    PYTHONPATH=. .venv/bin/python -m bench radio --n 50 200 --json out.json

What one relay step of ``LinkModel.fates_edges`` costs, in ms (median over the timed steps):
every drone of a flock's initial state (the paper's sqrt(N) disc, disk graph R = 1.5 m) sends one
48-byte payload (F = 12 float32) each step. ``builtin``: log-distance path loss with shadowing
and PER, plus the shared medium (``pathloss`` + ``medium`` on); ``calibrated-aloha`` /
``calibrated-csma``: the shipped fits to ns-3's 802.11a (``calibrated:wifi[-csma]``, the
medium contending over the carrier-sense range); ``ns3-wifi`` / ``ns3-lrwpan``:
the ns-3 backend with its defaults (``--link-model ns3:wifi`` / ``ns3:lrwpan``). ns-3 is
timed over fewer steps at large N (``--ns3-steps``); its first step (building the nodes) is
left out of the median and reported as setup. The ns-3 rows also give the exponent b of
ms/step = a N^b between the smallest and the largest N: the Yans channel (wifi) visits every
pair, so b ~ 2 while the flock is within range.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import shlex
import sys
import time

import numpy as np


def _positions(n: int, seed: int = 0) -> np.ndarray:
    from vgai_world.core.config import FlockConfig
    from vgai_world.core.init import sample_initial_state

    return sample_initial_state(FlockConfig(n=n), seed).positions


def _model(name: str, n: int):
    from vgai_world.core.config import FlockConfig

    spec = {"builtin": "pathloss.enabled=true,medium.enabled=true",
            "calibrated-aloha": "calibrated:wifi", "calibrated-csma": "calibrated:wifi-csma",
            "ns3-wifi": "ns3:wifi", "ns3-lrwpan": "ns3:lrwpan"}[name]
    cfg = FlockConfig(n=n, link_model=spec)
    from vgai_world.core.links.model import LinkModel

    return cfg, LinkModel(cfg.link_model, n, cfg.ts)


def time_model(name: str, n: int, steps: int) -> dict[str, float]:
    from vgai_world.core.graph import reachable_edges

    cfg, model = _model(name, n)
    pos = _positions(n)
    edges = reachable_edges(pos, cfg)
    sizes = np.full(n, 48, np.int64)
    times = []
    t0 = time.perf_counter()
    model.fates_edges(pos, 0, 0, sizes, edges)
    setup = time.perf_counter() - t0
    codes = np.zeros(10, np.int64)
    for t in range(1, steps + 1):
        t0 = time.perf_counter()
        f = model.fates_edges(pos, t, 0, sizes, edges)
        model.late(t)
        times.append(time.perf_counter() - t0)
        codes += np.bincount(f.status, minlength=10)
    through = codes[1] / max(codes[1:].sum(), 1)  # DELIVERED within the step
    return {"model": name, "n": n, "edges": len(edges), "steps": steps,
            "ms_per_step": 1e3 * float(np.median(times)), "setup_s": setup,
            "through": float(through)}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, nargs="+", default=[50, 200, 1000])
    ap.add_argument("--models", nargs="+", default=["builtin", "calibrated-aloha",
                                                     "calibrated-csma", "ns3-wifi", "ns3-lrwpan"])
    ap.add_argument("--steps", type=int, default=50, help="timed steps of the built-in model")
    ap.add_argument("--ns3-steps", type=int, nargs="+", default=[30, 10, 3],
                    help="timed ns-3 steps per N (the last repeats for larger N)")
    ap.add_argument("--json", default="")
    args = ap.parse_args(argv)
    print("command:", shlex.join([sys.executable, *sys.argv]))
    print(f"machine: {platform.processor() or platform.machine()}, {platform.node()}")
    rows = []
    for k, n in enumerate(args.n):
        for m in args.models:
            steps = args.steps if not m.startswith("ns3") else args.ns3_steps[
                min(k, len(args.ns3_steps) - 1)]
            r = time_model(m, n, steps)
            rows.append(r)
            print(f"  N={n:5d} {m:11s} {r['ms_per_step']:10.2f} ms/step  (setup {r['setup_s']:.2f} "
                  f"s, {r['edges']} links, {100 * r['through']:.0f} % delivered in the step)",
                  flush=True)
    print("\n| N | links | model | ms/step | delivered in the step | vs builtin |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        base = next(b for b in rows if b["n"] == r["n"] and b["model"] == "builtin")
        print(f"| {r['n']} | {r['edges']} | {r['model']} | {r['ms_per_step']:.2f} | "
              f"{100 * r['through']:.0f} % | {r['ms_per_step'] / base['ms_per_step']:.0f}x |")
    for m in args.models:
        mine = [r for r in rows if r["model"] == m]
        if len(mine) > 1:
            a, b = mine[0], mine[-1]
            expo = math.log(b["ms_per_step"] / a["ms_per_step"]) / math.log(b["n"] / a["n"])
            print(f"{m}: ms/step ~ N^{expo:.2f} from N = {a['n']} to {b['n']}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
