"""How much of the expert's action do the detector's box features hold? A linear probe.

On stored training episodes (a `--cnn detector` run's round 0: the expert's states and its
rendered strips), computes each agent's 180 box features (the frozen detector, 9 per view x 4
views x 5 frames, as the GNN receives them), the mean of its disk neighbours' (one exchange),
and the 6 perfect-state features (the DAGNN's / GRNN's input), and fits a ridge regression from
each to the expert's action on a random 70 % of the agent-steps. Prints the held-out R^2 over
all steps, over the expert's transient (t < 10) and over the rest. A front-end whose features
hold none of the action leaves imitation nothing to learn but u = 0. ``--spacing k`` stacks
frames k steps apart (a longer look back for the same 5 frames). ``--policy DIR`` adds the
same rows for a trained vision run's own front-end (its CNN's features after its feature norm),
for comparison. The geometry rows read the same detections as neighbours' positions
(``box_offsets``: bearing from the column, range from the width) and sum them into the
perfect-state features' terms (``geometry_features``, 7 per frame, stacked as the GNN's input
is: [f(t), f(t) - f(t-1), ...]); the "true geometry" row computes the same 7 per frame from the
true positions of every drone within ``--sight`` m, the most such features could hold.

    .venv/bin/python -m bench detector_information \\
        --data runs/experiments/paper/disk-vis-grnn-detector-plain-u500/data/round0 \\
        --policy checkpoints/experiments/paper/disk-vis-grnn-u500
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

from vgai_agent import zoo
from vgai_agent.models.detector import (
    BOX_FEATURES,
    VIEWS,
    DetectorFrontEnd,
    geometry_features,
    stack_frames,
)
from vgai_agent.registry import make_controller
from vgai_world.core.config import FlockConfig
from vgai_world.core.expert import relative_features
from vgai_world.core.graph import disk_graph, shift_operator

TRANSIENT = 10


def sighted(pos: np.ndarray, sight: float) -> torch.Tensor:
    """``geometry_features`` of every agent from the true offsets of all drones within
    ``sight`` m: (N, 7)."""
    off = torch.from_numpy(pos[None, :, :] - pos[:, None, :])
    d = off.norm(dim=-1)
    return geometry_features(off, (d > 0) & (d < sight)).float()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, required=True, help="a round0 folder of episodes")
    ap.add_argument("--episodes", type=int, default=6)
    ap.add_argument("--steps", type=int, default=40, help="first steps of each episode")
    ap.add_argument("--frames", type=int, default=5)
    ap.add_argument("--radius", type=float, default=1.5, help="disk radius of the neighbours")
    ap.add_argument("--spacing", type=int, default=1,
                    help="steps between the stacked frames (1: consecutive, as the controllers "
                         "are trained; k: frame f is step t - f k, a longer look back)")
    ap.add_argument("--sight", type=float, default=4.0,
                    help="range (m) of the true-geometry row's neighbours")
    ap.add_argument("--policy", type=Path, action="append", default=[],
                    help="a vision run whose front-end's features to probe too (repeatable)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    files = sorted(args.data.glob("ep*.npz"))[: args.episodes]
    if not files:
        raise SystemExit(f"error: no ep*.npz in {args.data}; pass a run's data/round0")
    fronts = {}
    for run in args.policy:
        meta = zoo.read_config(run)
        ctrl = make_controller(meta["train"]["arch"], FlockConfig.from_dict(meta["flock"]),
                               checkpoint=run)
        fronts[str(run)] = ctrl.policy.eval().features
    feats = None
    box, geo, true_geo, ps, y, ts = [], [], [], [], [], []
    other: dict[str, list] = {k: [] for k in fronts}
    for f in files:
        d = np.load(f)
        im, pos, vel = d["images"], d["positions"], d["velocities"]
        if feats is None:
            feats = DetectorFrontEnd(im.shape[2:], BOX_FEATURES * VIEWS * args.frames,
                                     frames=args.frames)
        for t in range(min(args.steps, len(im))):
            idx = [max(t - k * args.spacing, 0) for k in range(args.frames)]  # frame 0 = now
            stack = torch.from_numpy(np.ascontiguousarray(im[idx].transpose(1, 0, 2, 3)))
            with torch.no_grad():
                x = feats(stack).numpy()
                g = torch.stack([feats.geometry_frame_features(stack[:, k])
                                 for k in range(args.frames)], 1)
                geo.append(stack_frames(g).numpy())
                true_geo.append(stack_frames(torch.stack([sighted(pos[s], args.sight)
                                                          for s in idx], 1)).numpy())
                for name, fn in fronts.items():
                    other[name].append(fn(stack).numpy())
            adj = disk_graph(pos[t], args.radius)
            nbr = shift_operator(adj, "mean") @ x
            box.append(np.c_[x, nbr])
            ps.append(relative_features(pos[t], vel[t], adj))
            y.append(d["expert"][t])
            ts.append(np.full(len(x), t))
    box, geo, true_geo, ps, y, ts = map(np.concatenate, (box, geo, true_geo, ps, y, ts))
    train = np.random.default_rng(0).random(len(y)) < 0.7

    def r2(x: np.ndarray, mask: np.ndarray) -> float:
        x = (x - x[train].mean(0)) / (x[train].std(0) + 1e-6)
        x = np.c_[x, np.ones(len(x))]
        w = np.linalg.solve(x[train].T @ x[train] + np.eye(x.shape[1]), x[train].T @ y[train])
        test = ~train & mask
        err = x[test] @ w - y[test]
        return float(1 - (err ** 2).sum() / ((y[test] - y[test].mean(0)) ** 2).sum())

    k = box.shape[1] // 2
    print(f"# {' '.join(sys.argv)}  ({len(y)} agent-steps, {len(files)} episodes)")
    print("| features | R^2 all | R^2 t < 10 | R^2 t >= 10 |")
    print("|---|---|---|---|")
    for name, x in ((f"box features, own ({k})", box[:, :k]),
                    (f"box, own + neighbours' mean ({2 * k})", box),
                    (f"detections as geometry ({geo.shape[1]})", geo),
                    (f"true geometry within {args.sight:g} m ({true_geo.shape[1]})", true_geo),
                    ("perfect-state (6)", ps),
                    *((f"{name}'s front-end ({other[name][0].shape[1]})",
                       np.concatenate(other[name])) for name in fronts)):
        print(f"| {name} | {r2(x, ts >= 0):.3f} | {r2(x, ts < TRANSIENT):.3f} | "
              f"{r2(x, ts >= TRANSIENT):.3f} |")


if __name__ == "__main__":
    main()
