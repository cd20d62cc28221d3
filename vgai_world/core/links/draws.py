"""Seeded random draws of the link models: pure functions of (run seed, stream, t, j, i).

Every random decision of a link model is a counter-based hash (``hashing.link_uniform``'s
splitmix64) of the run seed, a per-model stream salt, the step and the two agent ids, so the
same packet has the same fate in every driver and in any evaluation order, and one model's draws
are independent of another's (each has its own stream).
"""

from __future__ import annotations

import numpy as np

from vgai_world.core.hashing import link_uniform, mix64

# One stream per random decision; the values only need to differ (ASCII tags for readability).
SHADOW_A, SHADOW_B = 0x5348_4441, 0x5348_4442  # "SHDA", "SHDB": the two Box-Muller uniforms
PER = 0x5045_5252  # "PERR": a packet's bit-error fate
SLOT = 0x534C_4F54  # "SLOT": a sender's ALOHA slot
DELAY = 0x444C_4159  # "DLAY": a link's delay jitter

BROADCAST = 0xFFFF_FFFF
"""Receiver id for draws made once per sender (a broadcast's slot), not once per link."""


def stream_seed(seed: int, stream: int) -> int:
    """A 64-bit seed for ``stream`` of run ``seed``, hashed so streams never share draws
    (``seed ^ salt`` would make stream A of seed s equal stream B of seed s ^ A ^ B)."""
    with np.errstate(over="ignore"):
        x = mix64(np.uint64(seed) * np.uint64(0x9E3779B97F4A7C15) + np.uint64(stream))
    return int(x)


def uniform(seed: int, stream: int, t: np.ndarray | int, sender: np.ndarray | int,
            receiver: np.ndarray | int) -> np.ndarray:
    """Uniform [0, 1) for (seed, stream, t, sender, receiver); broadcasts like numpy."""
    t_arr = np.asarray(t, dtype=np.uint64)
    return link_uniform(stream_seed(seed, stream), t_arr, sender, receiver)  # type: ignore[arg-type]


def normal(seed: int, stream_a: int, stream_b: int, t: np.ndarray | int,
           sender: np.ndarray | int, receiver: np.ndarray | int) -> np.ndarray:
    """Standard normal for the same key, by Box-Muller from two independent uniforms."""
    u1 = uniform(seed, stream_a, t, sender, receiver)
    u2 = uniform(seed, stream_b, t, sender, receiver)
    return np.sqrt(-2.0 * np.log1p(-u1)) * np.cos(2.0 * np.pi * u2)  # 1 - u1 in (0, 1]


def pair_ids(n: int) -> tuple[np.ndarray, np.ndarray]:
    """(receiver, sender) id grids of shape (n, n), uint64, indexed [i, j]."""
    ar = np.arange(n, dtype=np.uint64)
    return np.meshgrid(ar, ar, indexing="ij")
