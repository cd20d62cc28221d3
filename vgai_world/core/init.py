"""Initial states (paper VI-A): positions uniform on a disc, velocities uniform plus a flock bias.

Rejection rules: every agent has >= ``min_degree`` disk-model neighbours and no pair is closer
than ``min_dist``. Rejecting whole swarms almost never succeeds at N = 50 (see docs/CORE.md,
"Initial states"), so only the offending agents are redrawn, one at a time, until the state
satisfies both rules; the number of redraws is bounded and exceeding it is a clear error.

The set of offenders is kept up to date incrementally (``_Violations``): per-agent disk degrees
and too-close pair counts live in arrays, and a redraw updates them only around the moved
agent's old and new positions, found through a uniform grid. A redraw costs O(local density),
so sampling is O(N log N + redraws x density) instead of O(N^2) per redraw. The draws are those
of the original whole-swarm re-check (``violations`` after every redraw): the same RNG calls on
the same sorted offender arrays, and the same distance arithmetic, so positions, velocities and
redraw counts are bit-identical to ``_sample_initial_state_reference``, which keeps that
re-check (tests/world/test_init.py compares the two).
"""

from __future__ import annotations

import logging
import math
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
    (for a too-close pair, the higher index is the offender). Whole-swarm check, O(N log N)."""
    deg = disk_graph(positions, cfg.radius).sum(axis=1)
    bad = set(np.flatnonzero(deg < cfg.min_degree).tolist())
    if cfg.spacing > 0:
        pairs = cKDTree(positions).query_pairs(cfg.spacing, output_type="ndarray")
        # query_pairs is inclusive; the rule forbids only strictly closer pairs
        for i, j in pairs:
            if np.linalg.norm(positions[i] - positions[j]) < cfg.spacing:
                bad.add(int(max(i, j)))
    return np.array(sorted(bad), dtype=int)


class _Violations:
    """The offenders of ``violations(pos, cfg)``, maintained under single-agent moves.

    Pair predicates use the arithmetic of ``violations`` exactly: a disk link (and a too-close
    candidate) is ``dx*dx + dy*dy <= r*r``, cKDTree's squared distance and inclusive test; a
    candidate is too close if ``np.linalg.norm(p_lo - p_hi) < min_dist``, called per pair as
    there, because the norm goes through a BLAS dot whose rounding may differ from dx*dx + dy*dy.
    """

    def __init__(self, pos: np.ndarray, cfg: FlockConfig, disc_radius: float) -> None:
        self.pos, self.n = pos, len(pos)
        self.min_degree, self.md = cfg.min_degree, cfg.spacing
        self.r2, self.md2 = cfg.radius * cfg.radius, cfg.spacing * cfg.spacing
        reach = max(cfg.radius, cfg.spacing)
        # Cells a bit wider than the largest search radius, so every pair that passes a
        # predicate (after rounding) lies in the same or an adjacent cell; at most ~1000 cells a
        # side, however small the radii.
        self.h = max(reach * (1 + 1e-6), disc_radius / 512)
        self.lo = -disc_radius - self.h
        self.w = int(math.floor((2 * disc_radius + 2 * self.h) / self.h)) + 3
        cells = self._cell_of(pos[:, 0], pos[:, 1])
        self.cell = cells.tolist()
        self.members: list[list[int]] = [[] for _ in range(self.w * self.w)]
        for k, c in enumerate(self.cell):
            self.members[c].append(k)
        w = self.w
        self.offsets = [dy * w + dx for dy in (-1, 0, 1) for dx in (-1, 0, 1)]

        # Initial counts from all pairs within reach (the KD-tree with a slightly larger radius
        # finds them), judged by the same pair predicates that the incremental updates use.
        pairs = cKDTree(pos).query_pairs(reach * (1 + 1e-6), output_type="ndarray")
        a, b = pairs[:, 0], pairs[:, 1]
        dx = pos[a, 0] - pos[b, 0]
        dy = pos[a, 1] - pos[b, 1]
        d2 = dx * dx + dy * dy
        link = d2 <= self.r2
        self.deg = np.bincount(a[link], minlength=self.n) + np.bincount(b[link], minlength=self.n)
        self.close_hi = np.zeros(self.n, dtype=np.int64)  # too-close pairs where k is the higher
        if self.md > 0:
            for i, j in pairs[d2 <= self.md2].tolist():
                lo, hi = (i, j) if i < j else (j, i)
                if np.linalg.norm(pos[lo] - pos[hi]) < self.md:
                    self.close_hi[hi] += 1
        self.bad = (self.deg < self.min_degree) | (self.close_hi > 0)

    def _cell_of(self, x, y):
        cx = np.floor((x - self.lo) / self.h).astype(np.int64)
        cy = np.floor((y - self.lo) / self.h).astype(np.int64)
        # the 3 x 3 block around a cell must stay inside the grid (no wrap-around)
        if np.any((np.minimum(cx, cy) < 1) | (np.maximum(cx, cy) > self.w - 2)):
            raise ValueError("a position lies outside the sampling disc")
        return cy * self.w + cx

    def offenders(self) -> np.ndarray:
        """Sorted indices of the agents that break a rule, as ``violations`` returns them."""
        return np.flatnonzero(self.bad)

    def counts(self) -> tuple[int, int]:
        """How many agents have too few neighbours, and how many are too close to another."""
        return int((self.deg < self.min_degree).sum()), int((self.close_hi > 0).sum())

    def _around(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Other agents within reach of agent i: indices, link mask, too-close mask."""
        c, members = self.cell[i], self.members
        cand = [k for o in self.offsets for k in members[c + o]]
        cand.remove(i)
        if not cand:
            empty = np.zeros(0, dtype=np.int64)
            return empty, empty.astype(bool), empty.astype(bool)
        j = np.array(cand, dtype=np.int64)
        p, pj = self.pos[i], self.pos[j]
        dx = p[0] - pj[:, 0]
        dy = p[1] - pj[:, 1]
        d2 = dx * dx + dy * dy
        link = d2 <= self.r2
        close = np.zeros(len(j), dtype=bool)
        if self.md > 0:
            for t in np.flatnonzero(d2 <= self.md2).tolist():
                k = int(j[t])
                lo, hi = (i, k) if i < k else (k, i)
                close[t] = bool(np.linalg.norm(self.pos[lo] - self.pos[hi]) < self.md)
        return j, link, close

    def move(self, i: int, new: np.ndarray) -> None:
        """Agent i jumps to ``new``: undo its pairs at the old place, add those at the new."""
        j, link, close = self._around(i)
        self.deg[j[link]] -= 1
        self.close_hi[j[close & (j > i)]] -= 1
        touched = [j[link], j[close]]

        self.members[self.cell[i]].remove(i)
        self.pos[i] = new
        c = int(self._cell_of(new[0], new[1]))
        self.cell[i] = c
        self.members[c].append(i)

        j, link, close = self._around(i)
        self.deg[j[link]] += 1
        self.deg[i] = int(link.sum())
        self.close_hi[j[close & (j > i)]] += 1
        self.close_hi[i] = int((close & (j < i)).sum())
        touched += [j[link], j[close], np.array([i])]
        t = np.concatenate(touched)
        self.bad[t] = (self.deg[t] < self.min_degree) | (self.close_hi[t] > 0)


def _sample_initial_state_reference(cfg: FlockConfig, seed: int) -> InitialState:
    """The sampler as it was before the incremental offender set: ``violations`` over the whole
    swarm after every redraw, O(N^2) per redraw (6.4 s at N = 1000, 443 s at N = 2000). Kept
    only as the reference ``sample_initial_state`` must match bit for bit (tests, bench)."""
    rng = rng_for(seed, "init")
    pos = _uniform_disc(rng, cfg.n, cfg.disc_radius)
    redraws = 0
    while True:
        bad = violations(pos, cfg)
        if len(bad) == 0:
            break
        if redraws >= cfg.max_redraws:
            raise ConfigError(f"no valid initial state after {redraws} redraws (reference)")
        i = int(rng.choice(bad))
        pos[i] = _uniform_disc(rng, 1, cfg.disc_radius)[0]
        redraws += 1
    vel = rng.uniform(-cfg.v_init, cfg.v_init, size=(cfg.n, 2))
    vel += rng.uniform(-cfg.bias_fraction * cfg.v_init, cfg.bias_fraction * cfg.v_init,
                       size=(1, 2))
    return InitialState(pos, vel, redraws)


def sample_initial_state(cfg: FlockConfig, seed: int | None = None) -> InitialState:
    """Draw the initial state of episode ``seed`` (default ``cfg.seed``)."""
    seed = cfg.seed if seed is None else seed
    rng = rng_for(seed, "init")
    pos = _uniform_disc(rng, cfg.n, cfg.disc_radius)
    state = _Violations(pos, cfg, cfg.disc_radius)
    redraws = 0
    while True:
        bad = state.offenders()
        if len(bad) == 0:
            break
        if redraws >= cfg.max_redraws:
            few, close = state.counts()
            raise ConfigError(
                f"no valid initial state for n={cfg.n}, radius={cfg.radius}, disc radius "
                f"{cfg.disc_radius:.2f} ({cfg.init_disc}) after {redraws} redraws: {len(bad)} "
                f"agents still break a rule ({few} have fewer than min_degree={cfg.min_degree} "
                f"disk neighbours, {close} are closer than min_dist={cfg.spacing} to another). "
                f"Too few neighbours: use a denser disc (--init-disc quarter_n), a larger "
                f"--radius or a smaller --min-degree; too close: a sparser disc (--init-disc "
                f"constant_density) or a smaller --min-dist"
            )
        # Redraw one offender (chosen at random) at a time: the rest of the disc's uniform
        # sample is kept, and a redraw cannot undo a fix made earlier except by chance.
        i = int(rng.choice(bad))
        state.move(i, _uniform_disc(rng, 1, cfg.disc_radius)[0])
        redraws += 1
    vel = rng.uniform(-cfg.v_init, cfg.v_init, size=(cfg.n, 2))
    vel += rng.uniform(-cfg.bias_fraction * cfg.v_init, cfg.bias_fraction * cfg.v_init,
                       size=(1, 2))
    log.debug("seed %d: initial state after %d redraws", seed, redraws)
    return InitialState(pos, vel, redraws)
