"""Where a vision training run's time goes, and the limit this machine sets (issue 29).

    .venv/bin/python -m bench profile_training [--threads 2] [--updates 20]

1. **Update** (``vgai train``'s step in the vision paper preset: vis-grnn, one window of 8
   steps x 50 agents, 5 frames of 36 x 256, ``precision auto``, Adam), split into: window
   assembly (frame stacks, GSO, labels), CNN forward, GNN forward + L1 loss, backward
   (the CNN's share measured apart: the same forward, ``features.sum().backward()``), Adam.
2. **DAgger rollout step** (``data.collect_episode`` with the shipped vis-grnn-disk as learner,
   beta 0.33, N = 50, 100 steps, its renderer): render (the renderer's draw / read-back /
   convert), CNN, GNN, and the rest (expert labels, radio, physics).
3. **The limit**: DroNet's multiply-adds per strip stack (counted by forward hooks), the cores'
   measured peak (a 2048^3 fp32 and bf16 GEMM on 1 and 2 threads), and what a training update
   would take at that peak (forward + backward = 3x the forward's FLOPs).
"""

from __future__ import annotations

import argparse
import logging
import os
import platform
import statistics
import time

import torch

from bench.perf.train import synthetic_data
from vgai_agent.models.policy import build_policy
from vgai_train.config import TrainConfig
from vgai_train.trainer import resolve_precision, window_batch, window_loss


def update_split(updates: int) -> dict[str, float]:
    data = synthetic_data(50, 100, (36, 256))
    train = TrainConfig(arch="vis-grnn", window=8, batch=1, max_rows=0, frames=5,
                        feature_norm=True)
    torch.manual_seed(0)
    policy = build_policy("vis-grnn", train.model_dict(), (36, 256))
    policy.set_precision(resolve_precision(train.precision))
    opt = torch.optim.Adam(policy.parameters(), lr=1e-3)
    gen = torch.Generator().manual_seed(0)
    win, k = train.window, train.taps
    ms: dict[str, list[float]] = {}

    def rec(name: str, t0: float) -> float:
        t = time.perf_counter()
        ms.setdefault(name, []).append(1e3 * (t - t0))
        return t

    for u in range(updates + 2):
        idx = torch.randint(len(data.obs), (1,), generator=gen)
        st = torch.randint(100 - win + 1, (1,), generator=gen)
        t = time.perf_counter()
        obs, gso, tgt, mask = window_batch(policy, data, idx, st, win, k)
        t = rec("window assembly", t)
        x = policy.features(obs)
        t = rec("CNN forward", t)
        pred = policy.gnn.forward_seq(x, gso, train.tbptt or k)[mask]
        loss = (pred - tgt[mask]).abs().mean()
        t = rec("GNN forward + loss", t)
        opt.zero_grad()
        loss.backward()
        t = rec("backward", t)
        opt.step()
        t = rec("Adam", t)
        # the CNN's own backward: the same forward, a loss on its features only
        x = policy.features(obs)
        t = time.perf_counter()
        x.float().sum().backward()
        rec("  of which CNN backward", t)
        opt.zero_grad()
        if u < 2:  # warm-up updates
            ms.clear()
    # the whole update as vgai train runs it, for the total
    for u in range(updates + 1):
        idx = torch.randint(len(data.obs), (1,), generator=gen)
        st = torch.randint(100 - win + 1, (1,), generator=gen)
        t = time.perf_counter()
        loss = window_loss(policy, data, idx, st, win, train, gen)
        opt.zero_grad()
        loss.backward()
        opt.step()
        if u:
            rec("update (window_loss, backward, Adam)", t)
    out = {name: statistics.median(v) for name, v in ms.items()}
    out["scored agent-steps per update"] = float(((torch.arange(win) >= k - 1).sum()) * 50)
    return out


def rollout_split() -> dict[str, float]:
    from vgai_agent.registry import make_controller
    from vgai_train.checkpoint import make_images
    from vgai_train.data import collect_episode
    from vgai_world.core.config import FlockConfig

    logging.disable(logging.WARNING)
    cfg = FlockConfig(n=50)
    ctrl = make_controller("vis-grnn-disk", cfg)
    with make_images(ctrl, cfg) as images:
        collect_episode(cfg, 3, ctrl, 0.33, images, keep_images=True, rnd=1)  # warm-up
        images.phases.reset()
        ctrl.phases.reset()
        t0 = time.perf_counter()
        collect_episode(cfg, 4, ctrl, 0.33, images, keep_images=True, rnd=1)
        total = time.perf_counter() - t0
        out = {f"render/{k}": v for k, v in images.phases.per_step_ms(cfg.steps).items()}
    out.update({f"learner/{k}": v for k, v in ctrl.phases.per_step_ms(cfg.steps).items()})
    out["step"] = 1e3 * total / cfg.steps
    return out


def macs_per_stack() -> int:
    train = TrainConfig(arch="vis-grnn", frames=5, feature_norm=True)
    policy = build_policy("vis-grnn", train.model_dict(), (36, 256))
    total = 0

    def hook(m: torch.nn.Module, inp: tuple, out: torch.Tensor) -> None:
        nonlocal total
        if isinstance(m, torch.nn.Conv2d):
            total += out.numel() * m.in_channels // m.groups * m.kernel_size[0] * \
                m.kernel_size[1]
        elif isinstance(m, torch.nn.Linear):
            total += out.numel() * m.in_features

    for m in policy.frontend.modules():
        if isinstance(m, (torch.nn.Conv2d, torch.nn.Linear)):
            m.register_forward_hook(hook)
    with torch.no_grad():
        policy.features(torch.zeros(1, 5, 36, 256, dtype=torch.uint8))
    return total


def gemm_peak(threads: int, dtype: torch.dtype, size: int = 2048, seconds: float = 2.0
              ) -> float:
    torch.set_num_threads(threads)
    a = torch.randn(size, size).to(dtype)
    b = torch.randn(size, size).to(dtype)
    a @ b
    t0, k = time.perf_counter(), 0
    while time.perf_counter() - t0 < seconds:
        a @ b
        k += 1
    return 2 * size**3 * k / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--threads", type=int, default=2, help="torch threads of the update")
    ap.add_argument("--updates", type=int, default=20)
    a = ap.parse_args()
    print(f"# bench/perf/profile_training.py  {time.strftime('%Y-%m-%d %H:%M')}  "
          f"{platform.processor() or platform.machine()} cores={os.cpu_count()}  torch "
          f"{torch.__version__}, update on {a.threads} threads, precision "
          f"{resolve_precision('auto')}")
    torch.set_num_threads(a.threads)
    up = update_split(a.updates)
    print("\n## One update (ms, median)")
    for name, v in up.items():
        print(f"  {name:<40} {v:9.1f}")
    torch.set_num_threads(1)
    ro = rollout_split()
    print("\n## One DAgger rollout step (ms per step, torch 1 thread)")
    for name, v in ro.items():
        print(f"  {name:<40} {v:9.2f}")
    macs = macs_per_stack()
    print("\n## The limit")
    print(f"  DroNet on a 5 x 36 x 256 stack: {macs / 1e6:.1f} M multiply-adds "
          f"({2 * macs / 1e6:.1f} MFLOP) forward")
    peaks = {}
    for dt in (torch.float32, torch.bfloat16):
        for th in (1, 2):
            peaks[dt, th] = gemm_peak(th, dt)
            print(f"  GEMM 2048^3 {str(dt).removeprefix('torch.'):<9} {th} thread(s): "
                  f"{peaks[dt, th] / 1e9:7.1f} GFLOP/s")
    stacks = 400  # a window: 8 steps x 50 agents
    flop = 3 * 2 * macs * stacks  # forward + backward (2x) of every stack of the window
    best = max(peaks.values())
    scored = up["scored agent-steps per update"]
    print(f"  an update's CNN: {flop / 1e9:.1f} GFLOP (fwd + bwd of {stacks} stacks): "
          f"{1e3 * flop / best:.0f} ms at the best GEMM rate; measured "
          f"{up['update (window_loss, backward, Adam)']:.0f} ms")
    print(f"  => at most {scored / (flop / best):.0f} scored agent-steps/s on this machine "
          f"(measured {scored / up['update (window_loss, backward, Adam)'] * 1e3:.0f})")


if __name__ == "__main__":
    main()
