"""Per-register bounds of a learned controller's messages, for clipping what a receiver folds
(issue 32: a learned feature vector cannot be checked against a true state, so a receiver
bounds it to the range an honest sender produces).

Two sources, best first:

- **calibrated** (``register_bounds.json`` next to ``model.pt``, written by ``calibrate`` +
  ``save``): per-register min / max of every register the controller sent over in-process
  episodes of its training setting (the checkpoint's flock config, its training seeds), so the
  range seen on the training distribution. ``vgai train`` writes it when a run finishes, and
  ``python -m vgai_train.bounds DIR`` for an older checkpoint (``vgai_train.bounds``: the
  training seeds of every round, a 10 % margin); the shipped GNN checkpoints carry theirs.
- **architectural** (no file): what the network guarantees. A GRNN's hidden-state taps
  (``_nw``) and readout taps (``_nc``) are tanh outputs, folded by a 'mean' GSO (a convex
  combination), so they lie in [-1, 1]; every feature tap (the CNN's or the perfect-state
  features) and, under an 'adjacency' GSO, every tap is unbounded (+-inf: not clipped).

Clipping is at the receiver, per message, before the fold (``LearnedController(bounds=...)``),
so one liar's registers move a neighbour's fold by at most (hi - lo) times its weight.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

BOUNDS_FILE = "register_bounds.json"


@dataclass(frozen=True)
class RegisterBounds:
    """Per-register [lo, hi] ((D,) float64 each; +-inf: unbounded) and where they came from."""

    lo: np.ndarray
    hi: np.ndarray
    source: str

    def clip(self, regs: np.ndarray) -> np.ndarray:
        """``regs`` (..., D) clipped into [lo, hi] per register, as float64."""
        return np.clip(np.asarray(regs, dtype=np.float64), self.lo, self.hi)

    def to_dict(self) -> dict[str, Any]:
        def finite(x: np.ndarray) -> list[float | None]:
            return [float(v) if np.isfinite(v) else None for v in x]

        return {"lo": finite(self.lo), "hi": finite(self.hi), "source": self.source}

    def save(self, checkpoint: Path) -> Path:
        """Write ``checkpoint/register_bounds.json`` (None: unbounded); returns its path."""
        path = Path(checkpoint) / BOUNDS_FILE
        path.write_text(json.dumps(self.to_dict()))
        return path


def architectural_bounds(gnn: Any, gso: str) -> RegisterBounds:
    """What the graph network ``gnn`` (``models.gnn``) guarantees (module docstring)."""
    d = int(gnn.msg_dim)
    lo, hi = np.full(d, -np.inf), np.full(d, np.inf)
    ny = getattr(gnn, "_ny", None)
    if ny is not None and gso == "mean":  # a GRNN: the tanh taps after the feature taps
        lo[ny:], hi[ny:] = -1.0, 1.0
    return RegisterBounds(lo, hi, f"architecture ({type(gnn).__name__}, gso {gso})")


def load_bounds(checkpoint: Path | None, gnn: Any, gso: str) -> RegisterBounds:
    """``checkpoint/register_bounds.json`` if there is one (the calibrated range, tightened
    by the architecture's), else ``architectural_bounds``. ValueError, naming the file, for a
    file of another register count (it belongs to another network)."""
    arch = architectural_bounds(gnn, gso)
    path = None if checkpoint is None else Path(checkpoint) / BOUNDS_FILE
    if path is None or not path.is_file():
        return arch
    doc = json.loads(path.read_text())

    def read(key: str, missing: float) -> np.ndarray:
        return np.array([missing if v is None else float(v) for v in doc[key]], np.float64)

    lo, hi = read("lo", -np.inf), read("hi", np.inf)
    if lo.shape != arch.lo.shape or hi.shape != arch.hi.shape or (lo > hi).any():
        raise ValueError(f"{path}: {len(lo)} registers (lo <= hi), where this network sends "
                         f"{len(arch.lo)}; re-run register_bounds.calibrate on this checkpoint")
    return RegisterBounds(np.maximum(lo, arch.lo), np.minimum(hi, arch.hi),
                          f"calibrated ({path})")


def calibrate(controller: Any, cfg: Any, seeds: Iterable[int], images: Any = None,
              margin: float = 0.0) -> RegisterBounds:
    """Per-register min / max of what the batched ``controller`` (a ``LearnedController``)
    sends over in-process episodes of ``cfg`` on ``seeds`` (its training setting and seeds),
    widened by ``margin`` times each register's range. ``images``: the image source of a
    vision controller (``core.rollout``)."""
    from vgai_world.core.rollout import rollout

    d = int(controller.policy.gnn.msg_dim)
    lo, hi = np.full(d, np.inf), np.full(d, -np.inf)
    act = controller.act

    def watched(step: Any) -> np.ndarray:
        u = act(step)
        sent = controller._sent.double().numpy()
        np.minimum(lo, sent.min(axis=0, initial=np.inf), out=lo)
        np.maximum(hi, sent.max(axis=0, initial=-np.inf), out=hi)
        return u

    controller.act = watched
    try:
        for seed in seeds:
            rollout(cfg, controller, seed=int(seed), images=images)
    finally:
        del controller.act  # the instance attribute: the class's act again
    width = np.where(np.isfinite(hi - lo), hi - lo, 0.0)
    return RegisterBounds(lo - margin * width, hi + margin * width,
                          f"calibrated on seeds of {cfg.n} agents")
