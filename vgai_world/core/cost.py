"""The flocking cost, eq. (2), and the quantities the evaluation reports."""

from __future__ import annotations

import numpy as np


def velocity_spread(velocities: np.ndarray) -> np.ndarray:
    """Per state, the mean over agents of ||v_i - v_bar||^2. Accepts (N, 2) or (T, N, 2)."""
    v = np.asarray(velocities, dtype=np.float64)
    dev = v - v.mean(axis=-2, keepdims=True)
    return (dev**2).sum(axis=-1).mean(axis=-1)


def trajectory_cost(velocities: np.ndarray, cost_from: int = 1) -> float:
    """Eq. (2) over a trajectory of T+1 states v(0..T).

    ``cost_from=1`` (the paper setting): the spread summed over t = 1..T, i.e. every one of the
    T actions is charged for the state it produces. v(0) is left out because it is the same for
    every controller and would pull all ratios toward 1. ``cost_from=0`` (the published code,
    ``FlockConfig.cost_from``): summed over t = 0..T-1, every action charged for the state it
    acts on, so v(0) counts and the final state does not."""
    v = np.asarray(velocities)
    if cost_from not in (0, 1):
        raise ValueError(f"cost_from={cost_from!r}: 0 or 1")
    return float(velocity_spread(v[1:] if cost_from else v[:-1]).sum())
