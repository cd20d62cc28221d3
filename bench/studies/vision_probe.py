"""Is there anything in the camera strips to learn? A CNN-only probe of the expert's action.

Trains DroNet (+ a 256-unit head, no GNN, no radio) to predict each agent's expert action from
its own strips, on stored VGAI training episodes, and scores held-out episodes against the
constant-zero predictor (the L1 median of the labels). Half of every batch comes from the first
15 steps, where the expert acts. Used to find why VGAI collapsed (RESULTS.md):

    .venv/bin/python -m bench vision_probe --data runs/vgai/data/round0 --frames 1 --init default
    .venv/bin/python -m bench vision_probe --data runs/vgai/data/round0 --frames 2
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch

from vgai_agent.models.cnn import CNN_REGISTRY, make_cnn
from vgai_agent.models.policy import stack_window


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, required=True, help="a round0 directory of episodes")
    ap.add_argument("--frames", type=int, default=2)
    ap.add_argument("--init", choices=("he", "default"), default="he")
    ap.add_argument("--updates", type=int, default=300)
    ap.add_argument("--episodes", type=int, default=15)
    args = ap.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    files = sorted(args.data.glob("ep*.npz"))[: args.episodes]
    eps = [np.load(f) for f in files]
    imgs = torch.from_numpy(np.stack([e["images"] for e in eps]))  # (E, T, N, H, W)
    lab = torch.from_numpy(np.stack([e["expert"] for e in eps])).float() / 30.0
    n_ep, n_t, n = imgs.shape[:3]
    shape = tuple(imgs.shape[3:])
    cnn = (make_cnn("dronet", shape, 24, frames=args.frames) if args.init == "he"
           else CNN_REGISTRY["dronet"](shape, 24, frames=args.frames))
    head = torch.nn.Sequential(torch.nn.Linear(24, 256), torch.nn.ReLU(), torch.nn.Linear(256, 2))
    opt = torch.optim.Adam([*cnn.parameters(), *head.parameters()], 1e-3)
    gen = torch.Generator().manual_seed(0)

    def batch(pool: torch.Tensor, size: int, t_max: int):
        e = pool[torch.randint(len(pool), (size,), generator=gen)]
        t = torch.randint(t_max, (size,), generator=gen)
        i = torch.randint(n, (size,), generator=gen)
        x = torch.stack([stack_window(imgs[a], b[None], args.frames)[0, c]
                         for a, b, c in zip(e, t, i, strict=True)])
        return x, lab[e, t, i]

    train, test = torch.arange(n_ep - 2), torch.arange(n_ep - 2, n_ep)
    t0 = time.monotonic()
    for u in range(args.updates):
        xa, ya = batch(train, 128, n_t)
        xb, yb = batch(train, 128, 15)
        x, y = torch.cat([xa, xb]), torch.cat([ya, yb])
        feats = cnn(x)
        loss = (head(feats) - y).abs().mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        if (u + 1) % 50 == 0:
            spread = float(feats.detach().std(0).mean())
            print(f"update {u + 1}: L1 {loss.item() * 30:.2f} m/s^2, feature std {spread:.1e}"
                  f" ({time.monotonic() - t0:.0f} s)", flush=True)
    print(f"frames={args.frames} init={args.init} updates={args.updates}, held-out episodes:")
    with torch.no_grad():
        for name, t_max in (("t < 10", 10), ("all t", n_t)):
            x, y = batch(test, 2000, t_max)
            p = torch.cat([head(cnn(x[k:k + 250])) for k in range(0, 2000, 250)])
            print(f"  {name}: L1 model {float((p - y).abs().mean()) * 30:.2f}, "
                  f"zero {float(y.abs().mean()) * 30:.2f} m/s^2")


if __name__ == "__main__":
    main()
