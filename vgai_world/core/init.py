"""Initial states (paper VI-A): positions uniform on a disc, velocities uniform plus a flock bias.

Rejection rules: every agent has >= ``min_degree`` disk-model neighbours and no pair is closer
than ``min_dist``. Rejecting whole swarms almost never succeeds at N = 50 (see docs/INIT.md), so
only the offending agents are redrawn, one at a time, until the state satisfies both rules; the
number of redraws is bounded and exceeding it is a clear error.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from vgai_world.core.config import ConfigError, FlockConfig
from vgai_world.core.graph import disk_graph

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class InitialState:
    positions: np.ndarray
    velocities: np.ndarray
    redraws: int


def rng_for(seed: int, stream: str) -> np.random.Generator:
    """A generator for one named use of a seed; PCG64 gives the same numbers on every machine."""
    tag = int.from_bytes(stream.encode()[:8].ljust(8, b"\0"), "little")
    return np.random.Generator(np.random.PCG64([seed, tag]))


def _uniform_disc(rng: np.random.Generator, k: int, radius: float) -> np.ndarray:
    r = radius * np.sqrt(rng.random(k))
    th = 2 * np.pi * rng.random(k)
    return np.stack([r * np.cos(th), r * np.sin(th)], axis=1)


def violations(positions: np.ndarray, cfg: FlockConfig) -> np.ndarray:
    """Indices of agents that break a rule: too few disk neighbours, or too close to another
    (for a too-close pair, the higher index is the offender)."""
    deg = disk_graph(positions, cfg.radius).sum(axis=1)
    bad = set(np.flatnonzero(deg < cfg.min_degree).tolist())
    if cfg.min_dist > 0:
        pairs = cKDTree(positions).query_pairs(cfg.min_dist, output_type="ndarray")
        # query_pairs is inclusive; the rule forbids only strictly closer pairs
        for i, j in pairs:
            if np.linalg.norm(positions[i] - positions[j]) < cfg.min_dist:
                bad.add(int(max(i, j)))
    return np.array(sorted(bad), dtype=int)


def sample_initial_state(cfg: FlockConfig, seed: int | None = None) -> InitialState:
    """Draw the initial state of episode ``seed`` (default ``cfg.seed``)."""
    seed = cfg.seed if seed is None else seed
    rng = rng_for(seed, "init")
    pos = _uniform_disc(rng, cfg.n, cfg.disc_radius)
    redraws = 0
    while True:
        bad = violations(pos, cfg)
        if len(bad) == 0:
            break
        if redraws >= cfg.max_redraws:
            raise ConfigError(
                f"no valid initial state for n={cfg.n}, radius={cfg.radius}, disc radius "
                f"{cfg.disc_radius:.2f} after {redraws} redraws ({len(bad)} agents still break "
                f"min_degree={cfg.min_degree} / min_dist={cfg.min_dist}); use a denser disc "
                f"(--init-disc quarter_n), a larger --radius or a smaller --min-degree"
            )
        # Redraw one offender (chosen at random) at a time: the rest of the disc's uniform
        # sample is kept, and a redraw cannot undo a fix made earlier except by chance.
        i = int(rng.choice(bad))
        pos[i] = _uniform_disc(rng, 1, cfg.disc_radius)[0]
        redraws += 1
    vel = rng.uniform(-cfg.v_init, cfg.v_init, size=(cfg.n, 2))
    vel += rng.uniform(-0.3 * cfg.v_init, 0.3 * cfg.v_init, size=(1, 2))
    log.debug("seed %d: initial state after %d redraws", seed, redraws)
    return InitialState(pos, vel, redraws)
