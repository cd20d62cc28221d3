"""Learning throughput on this machine: training samples/s and CNN inference images/s, with
the vision rows in fp32 and in bf16 (TrainConfig.precision) side by side.

    .venv/bin/python -m bench train                 # all rows, ~2-3 minutes
    .venv/bin/python -m bench train --threads 1 --vision-only

A training *sample* is one agent-step whose action enters the L1 loss (eq. 13). Synthetic
inputs (random features / images of the right shapes) keep the benchmark independent of the
renderer; the models and the training step are the ones `vgai train` runs (vgai_train.trainer).
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import torch

from vgai_agent.models.cnn import make_cnn
from vgai_agent.models.policy import build_policy
from vgai_train.config import TrainConfig
from vgai_train.data import Dataset
from vgai_train.trainer import cpu_has_bf16, window_loss


def synthetic_data(n: int, t_len: int, image: tuple[int, ...] | None) -> Dataset:
    """Four episodes of random strips (``image``) or state features, a random graph (~8
    neighbours), random labels: the shapes ``vgai train`` sees, without rendering."""
    g = torch.Generator().manual_seed(0)
    adj = torch.rand(4, t_len, n, n, generator=g) < 8 / n
    s = adj.float() / adj.float().sum(-1, keepdim=True).clamp_min(1)
    if image:
        obs = torch.randint(0, 256, (4, t_len, n, *image), generator=g, dtype=torch.uint8)
    else:
        obs = torch.randn(4, t_len, n, 6, generator=g)
    return Dataset(obs, s, torch.randn(4, t_len, n, 2, generator=g) * 10)


def bench_train(arch: str, train: TrainConfig, n: int, image: tuple[int, ...] | None,
                seconds: float, precision: str = "fp32") -> tuple[float, float]:
    data = synthetic_data(n, 100, image)
    torch.manual_seed(0)
    policy = build_policy(arch, train.model_dict(), image)
    policy.set_precision(precision)
    opt = torch.optim.Adam(policy.parameters(), lr=1e-3)
    gen = torch.Generator().manual_seed(0)
    win = train.window or 100
    done = samples = 0
    t0 = None
    while True:
        idx = torch.randint(4, (train.batch,), generator=gen)
        st = torch.randint(100 - win + 1, (train.batch,), generator=gen)
        loss = window_loss(policy, data, idx, st, win, train, gen)
        opt.zero_grad()
        loss.backward()
        opt.step()
        if t0 is None:  # first update is warm-up
            t0 = time.perf_counter()
            continue
        done += 1
        counted = ((torch.arange(win)[None] >= train.taps - 1) | (st[:, None] == 0)).sum()
        rows = int(counted) * n
        samples += min(rows, train.max_rows) if "dagnn" == arch and train.max_rows else rows
        if time.perf_counter() - t0 > seconds:
            break
    dt = time.perf_counter() - t0
    return samples / dt, dt / done


def bench_cnn(name: str, shape: tuple[int, int], batch: int, seconds: float,
              precision: str = "fp32") -> float:
    net = make_cnn(name, shape, 24).eval()
    bf16 = precision == "bf16"
    if bf16:  # the layout FlockPolicy.set_precision picks
        net = net.to(memory_format=torch.channels_last)
    x = torch.randint(0, 256, (batch, *shape), dtype=torch.uint8)
    with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
        net(x)
        t0, k = time.perf_counter(), 0
        while time.perf_counter() - t0 < seconds:
            net(x)
            k += 1
    return k * batch / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--vision-only", action="store_true", help="skip the perfect-state rows")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    print(f"# bench_train  {platform.machine()} cores={os.cpu_count()} torch threads="
          f"{a.threads} torch {torch.__version__}")
    perf = ("fp32", "bf16") if cpu_has_bf16() else ("fp32",)
    if not a.vision_only:
        rows = [
            ("dagnn", TrainConfig(arch="dagnn"), None, "paper MLP 4x1024, 1024 rows/update"),
            ("grnn", TrainConfig(arch="grnn"), None, "H=64, whole 100-step episodes, batch 2"),
        ]
        print(f"{'arch':<10} {'N':>3} {'samples/s':>10} {'s/update':>9}  setting")
        for arch, tc, image, note in rows:
            sps, spu = bench_train(arch, tc, 50, image, a.seconds)
            print(f"{arch:<10} {50:>3} {sps:>10.0f} {spu:>9.3f}  {note}")
    # the vision paper preset: one window of 8 steps x 50 agents per update, 5 frames per CNN
    # input (400 stacks), at the 36 x 64 per camera we train at and the renderer's 72 x 128
    print(f"{'arch':<10} {'strip':>9} {'prec':>5} {'updates/s':>9} {'samples/s':>10} "
          f"{'speed-up':>8}")
    for arch in ("vis-grnn", "vis-dagnn"):
        for shape in ((36, 256), (72, 512)):
            tc = TrainConfig(arch=arch, window=8, batch=1, max_rows=0, frames=5,
                             feature_norm=True)
            base = None
            for p in perf:
                sps, spu = bench_train(arch, tc, 50, shape, a.seconds, p)
                base = base or sps
                print(f"{arch:<10} {shape[0]:>3}x{shape[1]:<5} {p:>5} {1 / spu:>9.3f} "
                      f"{sps:>10.0f} {sps / base:>7.2f}x")
    print(f"{'cnn':<8} {'strip':>9} {'prec':>5} {'images/s':>9}  (inference, batch 50 = one "
          f"team step)")
    for name in ("dronet", "vgg"):
        for shape in ((36, 256), (72, 512)):
            for p in perf:
                print(f"{name:<8} {shape[0]:>3}x{shape[1]:<5} {p:>5} "
                      f"{bench_cnn(name, shape, 50, a.seconds / 2, p):>9.0f}")

if __name__ == "__main__":
    main()
