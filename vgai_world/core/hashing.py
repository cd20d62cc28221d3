"""The counter-based hash behind every seeded per-link draw: a pure function of (seed, step,
sender, receiver), so a packet's fate does not depend on evaluation order or on the driver. A
leaf, shared by the graph's loss draw and the link models' streams (``links.draws``)."""

from __future__ import annotations

import numpy as np

_LOSS_SALT = 0x5647_4149  # "VGAI": separates the loss stream from other uses of the seed


def link_uniform(seed: int, step: int, sender: np.ndarray | int, receiver: np.ndarray | int
                 ) -> np.ndarray:
    """Uniform [0, 1) from a splitmix64 hash of (seed, step, sender, receiver)."""
    with np.errstate(over="ignore"):
        x = np.uint64(_LOSS_SALT) ^ (np.uint64(seed) * np.uint64(0x9E3779B97F4A7C15))
        x = mix64(x + np.uint64(step))
        x = mix64(x + np.asarray(sender, dtype=np.uint64) * np.uint64(0xBF58476D1CE4E5B9))
        x = mix64(x + np.asarray(receiver, dtype=np.uint64) * np.uint64(0x94D049BB133111EB))
    return (x >> np.uint64(11)).astype(np.float64) / float(1 << 53)


def mix64(z: np.ndarray) -> np.ndarray:
    """splitmix64's finalizer, elementwise on uint64."""
    with np.errstate(over="ignore"):
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        return z ^ (z >> np.uint64(31))
