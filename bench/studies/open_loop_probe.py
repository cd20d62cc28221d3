"""What does a trained controller do on the expert's own states? An open-loop probe.

Flies one episode on the expert's actions (so every controller sees the same, good states) and
records what each checkpoint would have done at every step, through the same rendering and
controller code as `vgai eval`. Prints, per checkpoint and for the expert's transient (the first
10 steps, where it acts hard) and the rest: the L1 error against the expert (both saturated,
per agent, summed over x and y), the same for the constant-zero action, the correlation of the
two actions and the controller's mean |u|. A controller that collapsed to doing nothing has
|u| near 0 and correlation near 0, whatever its closed-loop cost says about why.

    .venv/bin/python -m bench open_loop_probe \\
        checkpoints/experiments/paper/disk-vis-grnn-u500 \\
        runs/experiments/paper/disk-vis-grnn-detector-plain-u500 --steps 30
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import sys
from pathlib import Path

import numpy as np

from vgai_agent import zoo
from vgai_agent.registry import make_controller
from vgai_train.checkpoint import image_sources
from vgai_world.core.config import FlockConfig
from vgai_world.core.dynamics import saturate
from vgai_world.core.rollout import rollout

TRANSIENT = 10
"""Steps of the expert's transient: the first ones, where its actions saturate."""


def probe(ckpt: Path, seed: int, steps: int, env: str | None) -> list[tuple[str, dict]]:
    meta = zoo.read_config(ckpt)
    flock = FlockConfig.from_dict(meta["flock"]).replace(steps=steps)
    ctrl = make_controller(meta["train"]["arch"], flock, checkpoint=ckpt)
    expert = make_controller("centralized", flock)
    ctrl.name = "probe"
    limit = flock.u_limit
    rec: list[tuple[np.ndarray, np.ndarray]] = []

    def hook(t, step, u):
        e = saturate(expert.act(step), limit)
        rec.append((saturate(u, limit), e))
        return e

    env = env or (meta.get("render") or {}).get("env")
    src = image_sources(flock, [ctrl], env=env, degrade=None, keep_images=False).get(
        "probe", contextlib.nullcontext)  # a perfect-state controller renders nothing
    with src() as images:
        expert.reset(flock.n)
        rollout(flock, ctrl, seed=seed, images=images, action_hook=hook)
    u = np.array([r[0] for r in rec])
    e = np.array([r[1] for r in rec])
    out = []
    for name, sl in (("transient", slice(0, TRANSIENT)), ("rest", slice(TRANSIENT, None))):
        us, es = u[sl], e[sl]
        out.append((name, {
            "l1": float(np.abs(us - es).sum(-1).mean()),
            "l1_zero": float(np.abs(es).sum(-1).mean()),
            "corr": float(np.corrcoef(us.ravel(), es.ravel())[0, 1]),
            "mean_abs_u": float(np.abs(us).mean())}))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoints", type=Path, nargs="+", help="vgai train output folders")
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--env", default=None, help="render environment (default: the run's own)")
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    print(f"# {' '.join(sys.argv)}")
    print("| checkpoint | steps | L1 | L1 of u = 0 | corr | mean abs u |")
    print("|---|---|---|---|---|---|")
    for ckpt in args.checkpoints:
        for name, r in probe(ckpt, args.seed, args.steps, args.env):
            print(f"| {ckpt} | {name} | {r['l1']:.2f} | {r['l1_zero']:.2f} | "
                  f"{r['corr']:.3f} | {r['mean_abs_u']:.2f} |")


if __name__ == "__main__":
    main()
