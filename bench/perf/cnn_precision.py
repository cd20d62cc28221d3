"""Inference precision of the shipped vision CNN (issue 29's lever): fp32 against bf16 autocast
(contiguous and channels_last) and int8 dynamic quantization (``torch.ao``), on this CPU.

    .venv/bin/python -m bench cnn_precision [--checkpoint vis-grnn-disk] [--seconds 3]
    .venv/bin/python -m bench cnn_precision --cost-seeds 1000:1020   # + held-out cost in bf16

Per setting and batch (25: one agent host's block at N = 50; 50: the in-process team), one
torch thread, real strips (an expert episode's, 5 frames): images/s and the largest feature
difference from fp32 relative to the features' spread. Dynamic quantization only replaces
``nn.Linear`` layers, i.e. DroNet's fully connected head. ``--cost-seeds A:B`` also rolls the
controller out in-process on those seeds with its CNN in fp32 and in bf16 channels_last and
prints the normalized costs (the card's tolerance for a precision change is 1e-3 relative per
seed, ``vgai_train.ship``).
"""

from __future__ import annotations

import argparse
import copy
import platform
import time

import torch

from vgai_agent import zoo
from vgai_agent.learned import load_checkpoint
from vgai_agent.models.policy import FlockPolicy


def strips(ckpt_name: str, policy: FlockPolicy, n: int = 50) -> torch.Tensor:
    from vgai_train.checkpoint import make_images
    from vgai_world.core.config import FlockConfig
    from vgai_world.core.expert import CentralizedController
    from vgai_world.core.rollout import rollout

    cfg = FlockConfig(n=n, steps=8)
    with make_images(zoo.resolve(ckpt_name), cfg) as images:
        traj = rollout(cfg, CentralizedController.from_config(cfg), seed=1, images=images,
                       keep_images=True)
    imgs = torch.from_numpy(traj.images)  # (T, N, H, W)
    idx = torch.arange(7, 7 - policy.frames, -1)
    return imgs[idx].transpose(0, 1).contiguous()  # (N, frames, H, W), newest first


def rate(fn, x: torch.Tensor, seconds: float) -> float:
    with torch.no_grad():
        fn(x)
        t0, k = time.perf_counter(), 0
        while time.perf_counter() - t0 < seconds:
            fn(x)
            k += 1
    return k * len(x) / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--checkpoint", default="vis-grnn-disk")
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--cost-seeds", default="", metavar="A:B")
    a = ap.parse_args()
    torch.set_num_threads(1)
    policy, _ = load_checkpoint(zoo.resolve(a.checkpoint))
    x = strips(a.checkpoint, policy)
    with torch.no_grad():
        ref = policy.features(x)
    spread = float(ref.std())
    settings = {}
    settings["fp32"] = policy.features
    bf16c = copy.deepcopy(policy)
    bf16c.bf16 = True
    settings["bf16 contiguous"] = bf16c.features
    bf16l = copy.deepcopy(policy)
    bf16l.set_precision("bf16")
    settings["bf16 channels_last"] = bf16l.features
    q = copy.deepcopy(policy)
    q.frontend = torch.ao.quantization.quantize_dynamic(q.frontend, {torch.nn.Linear},
                                                        dtype=torch.qint8)
    settings["int8 dynamic (Linear)"] = q.features
    print(f"# bench/perf/cnn_precision.py  {time.strftime('%Y-%m-%d %H:%M')}  "
          f"{platform.processor() or platform.machine()}  torch {torch.__version__}, 1 thread, "
          f"{a.checkpoint}, strips {tuple(x.shape[1:])}")
    print("| setting | batch | images/s | max feature error / spread |")
    print("|---|---|---|---|")
    for name, fn in settings.items():
        with torch.no_grad():
            err = float((fn(x) - ref).abs().max()) / spread
        for b in (25, 50):
            print(f"| {name} | {b} | {rate(fn, x[:b], a.seconds):.0f} | {err:.1e} |")
    if a.cost_seeds:
        held_out(a.checkpoint, range(*map(int, a.cost_seeds.split(":"))))


def held_out(name: str, seeds: range) -> None:
    import numpy as np

    from vgai_agent.registry import make_controller
    from vgai_train.checkpoint import make_images
    from vgai_train.evaluate import evaluate
    from vgai_world.core.config import FlockConfig

    cfg = FlockConfig.from_dict(zoo.read_config(zoo.resolve(name))["flock"])
    costs = {}
    for prec in ("fp32", "bf16"):
        ctrl = make_controller(name, cfg)
        ctrl.policy.set_precision(prec)
        expert = make_controller("centralized", cfg)
        _, got = evaluate(cfg, [expert, ctrl], list(seeds), progress=False,
                          sources={ctrl.name: lambda c=ctrl: make_images(c, cfg)})
        costs[prec] = np.array([r.normalized for r in got.per_seed])
    rel = np.abs(costs["bf16"] - costs["fp32"]) / costs["fp32"]
    print(f"\nheld-out, seeds {seeds.start}:{seeds.stop}: normalized cost fp32 "
          f"{costs['fp32'].mean():.3f} +- {costs['fp32'].std():.3f}, bf16 channels_last "
          f"{costs['bf16'].mean():.3f} +- {costs['bf16'].std():.3f}; per-seed relative "
          f"difference median {np.median(rel):.1e}, max {rel.max():.1e}")


if __name__ == "__main__":
    main()
