"""What the detector front-end's strip memo (``DetectorFrontEnd.memo``) saves a `--cnn
detector` training run: detector views per run with and without it, and one training
window's front-end pass cold and warm.

    .venv/bin/python -m bench detector_memo                    # ~30 s
    .venv/bin/python -m bench detector_memo --updates 500 --threads 1

The view counts are exact for the paper recipe's windows (``sample_windows`` with its batch,
window, early fraction and frames; N = 50, 100 steps, 15 expert episodes in phase 0 and 20
after the DAgger round): without the memo every window detects its distinct strips, with it a
phase detects each strip of its data once at most. The timing uses random strips of the
recipe's shape (36 x 256 gray), so the detector finds little in them: its cost does not depend
on what it finds.
"""

from __future__ import annotations

import argparse
import time

import torch

from vgai_agent.models.detector import VIEWS, DetectorFrontEnd
from vgai_train.config import preset
from vgai_train.ship import machine
from vgai_train.trainer import sample_windows


def views_per_phase(episodes: int, updates: int, n: int, steps: int, batch: int, win: int,
                    frames: int, early_frac: float, seed: int = 0) -> tuple[int, int]:
    """(views detected without the memo, with it) over one phase of ``updates`` windows."""
    gen = torch.Generator().manual_seed(seed)
    plain, seen = 0, set()
    for _ in range(updates):
        idx, t0 = sample_windows(gen, batch, episodes, steps, win, early_frac)
        for e, t in zip(idx.tolist(), t0.tolist(), strict=True):
            first = max(t - frames + 1, 0)
            plain += (t + win - first) * n * VIEWS
            seen.update((e, s) for s in range(first, t + win))
    return plain, len(seen) * n * VIEWS


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--updates", type=int, default=500, help="updates per phase (default 500)")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    flock, train, _ = preset("paper", "vis-grnn")
    m = machine()
    print(f"# {m['cpu']}, {m['cores']} cores, torch {m['torch']}, {args.threads} thread(s)")
    print(f"# bench/perf/detector_memo.py --updates {args.updates} --threads {args.threads}")
    total = [0, 0]
    for phase, eps in ((0, train.n_expert), (1, train.n_expert + train.n_dagger)):
        plain, memo = views_per_phase(eps, args.updates, flock.n, flock.steps, train.batch,
                                      train.window, train.frames, train.early_frac)
        total = [total[0] + plain, total[1] + memo]
        print(f"phase {phase} ({eps} episodes, {args.updates} windows): {plain:,} views "
              f"without the memo, {memo:,} with it ({plain / memo:.1f}x fewer)")
    print(f"run: {total[0]:,} -> {total[1]:,} detector views ({total[0] / total[1]:.1f}x)")

    g = torch.Generator().manual_seed(0)
    shape = (36, 64 * VIEWS)
    # one window: 8 steps x 50 agents, each a stack of 5 frames, 12 distinct strips per agent
    strips = torch.randint(0, 256, (flock.n, train.window + train.frames - 1, *shape),
                           generator=g, dtype=torch.uint8)
    idx = torch.arange(train.window)[:, None] + torch.arange(train.frames - 1, -1, -1)[None]
    stacks = strips[:, idx].flatten(0, 1)  # (window * n, frames, H, W)
    fe = DetectorFrontEnd(shape, 36 * train.frames, frames=train.frames)
    for label in ("cold (no strip seen)", "warm (every strip seen)"):
        t0 = time.perf_counter()
        with torch.no_grad():
            fe(stacks)
        dt = time.perf_counter() - t0
        print(f"one window's front-end pass, {label}: {dt * 1e3:.0f} ms "
              f"({len(stacks)} stacks, {len(fe.memo)} strips remembered)")


if __name__ == "__main__":
    main()
