"""Latency: seeded integer per-link delays d >= 1 steps, and the ``DelayLine`` that holds frames.

A frame j sent at t_s that got through the channel at relay step t_s + 1 reaches i at
t_s + d_ij, with

    d_ij = min(max_steps, base_steps + floor(steps_per_metre * |r_i - r_j|) + J_ij)

where the jitter J_ij is 0 ('none'), uniform on {0, ..., jitter_steps} ('uniform': mean J/2,
variance ((J+1)^2 - 1)/12), or geometric ('geometric': the retries of an ARQ link whose tries each
fail with ``retry_prob`` p; P(J >= k) = p^k, mean p/(1-p), variance p/(1-p)^2). J_ij is drawn
from u(seed, DELAY, t, j, i), so each link's delay is seeded per packet. d = 1 is the current
one-step exchange; d > 1 frames are ``IN_FLIGHT`` at t_s + 1 and wait in the ``DelayLine``.

Inbox policy for late and out-of-order arrivals: 'newest' (default) gives the controller, per
neighbour, only the newest frame arriving at t, and drops a frame older than one already given
(a sequence-number filter: a flocking controller wants the freshest state); 'all' gives every
arrival. Each arrival carries its age t - t_s >= 1.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Generic, TypeVar

import numpy as np

from vgai_world.core.fields import ConfigError, check_field_types
from vgai_world.core.links import draws

JITTERS = ("none", "uniform", "geometric")
INBOX_POLICIES = ("newest", "all")
T = TypeVar("T")


@dataclass
class DelayConfig:
    """Per-link delays in whole steps, with jitter, and the inbox policy for late frames."""

    enabled: bool = False
    """Off by default: every frame takes exactly one step, as before."""
    base_steps: int = 1
    """Fixed part of the delay in steps, >= 1 (1: sent at t, heard at t+1, the paper's timing)."""
    steps_per_metre: float = 0.0
    """Distance-dependent part: floor(steps_per_metre * d) extra steps (e.g. a relayed mesh);
    0 because propagation itself takes nanoseconds."""
    jitter: str = "none"
    """Random part: 'none', 'uniform' (0..jitter_steps) or 'geometric' (ARQ retries)."""
    jitter_steps: int = 2
    """Largest uniform jitter in steps (2: a frame may slip up to two 10 ms steps)."""
    retry_prob: float = 0.1
    """Geometric jitter: probability p that a try fails and costs one more step (0.1: a link at
    10 % PER with one retry per step)."""
    max_steps: int = 10
    """Cap on the delay in steps (longer draws are clipped), bounding the DelayLine: 10 steps =
    0.1 s at T_s = 10 ms, past which a neighbour's state is of little use to a flock."""
    inbox: str = "newest"
    """'newest': per neighbour only the newest frame, older ones dropped; 'all': every arrival."""

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Raise ConfigError, naming the fix, for the first bad value."""
        check_field_types(self, "delay.")
        if not isinstance(self.base_steps, int) or self.base_steps < 1:
            raise ConfigError(f"delay.base_steps={self.base_steps!r}: use an integer >= 1 "
                              "(a frame sent at t is heard at t+1 at the earliest)")
        if not (self.steps_per_metre >= 0 and math.isfinite(self.steps_per_metre)):
            raise ConfigError(f"delay.steps_per_metre={self.steps_per_metre!r}: must be >= 0")
        if self.jitter not in JITTERS:
            raise ConfigError(f"delay.jitter={self.jitter!r}: use one of {JITTERS}")
        if not isinstance(self.jitter_steps, int) or self.jitter_steps < 0:
            raise ConfigError(f"delay.jitter_steps={self.jitter_steps!r}: use an integer >= 0")
        if not 0.0 <= self.retry_prob < 1.0:
            raise ConfigError(f"delay.retry_prob={self.retry_prob!r}: a probability in [0, 1)")
        if not isinstance(self.max_steps, int) or self.max_steps < self.base_steps:
            raise ConfigError(f"delay.max_steps={self.max_steps!r}: use an integer >= "
                              f"base_steps={self.base_steps}")
        if self.inbox not in INBOX_POLICIES:
            raise ConfigError(f"delay.inbox={self.inbox!r}: use one of {INBOX_POLICIES}")


def link_delays(cfg: DelayConfig, positions: np.ndarray, t: int, seed: int) -> np.ndarray:
    """(N, N) int64 delays d[i, j] >= 1 in steps of j's frame towards i, decided at relay step t
    (formula in the module docstring); all 1 when the model is off. Dense form of
    ``link_delays_of`` (small N)."""
    n = len(positions)
    if not cfg.enabled:
        return np.ones((n, n), dtype=np.int64)
    recv, send = draws.pair_ids(n)
    return link_delays_of(cfg, positions, t, seed, recv.astype(np.int64), send.astype(np.int64))


def link_delays_of(cfg: DelayConfig, positions: np.ndarray, t: int, seed: int,
                   recv: np.ndarray, send: np.ndarray) -> np.ndarray:
    """int64 delays >= 1 of the links ``send -> recv`` (int arrays of any one shape, e.g. an
    ``EdgeList``'s (E,) arrays), the same numbers as ``link_delays`` at those entries."""
    recv = np.asarray(recv, dtype=np.int64)
    send = np.asarray(send, dtype=np.int64)
    if not cfg.enabled:
        return np.ones(recv.shape, dtype=np.int64)
    pos = np.asarray(positions, dtype=np.float64)
    d = np.full(recv.shape, cfg.base_steps, dtype=np.int64)
    if cfg.steps_per_metre > 0:
        dist = np.linalg.norm(pos[recv] - pos[send], axis=-1)
        d += np.floor(cfg.steps_per_metre * dist).astype(np.int64)
    if cfg.jitter != "none":
        u = draws.uniform(seed, draws.DELAY, t, send.astype(np.uint64), recv.astype(np.uint64))
        d += jitter_from_uniform(cfg, u)
    return np.minimum(d, cfg.max_steps)


def jitter_from_uniform(cfg: DelayConfig, u: np.ndarray) -> np.ndarray:
    """Jitter in steps from uniforms in [0, 1) by inversion (exact for both distributions)."""
    if cfg.jitter == "uniform":
        return np.minimum((u * (cfg.jitter_steps + 1)).astype(np.int64), cfg.jitter_steps)
    if cfg.jitter == "geometric" and cfg.retry_prob > 0:
        # P(J >= k) = P(1 - u <= p^k) = p^k; cap before the cast so a huge draw cannot overflow
        j = np.floor(np.log1p(-u) / math.log(cfg.retry_prob))
        return np.minimum(j, cfg.max_steps).astype(np.int64)
    return np.zeros(np.shape(u), dtype=np.int64)


@dataclass(frozen=True)
class Arrival(Generic[T]):
    """One frame reaching its receiver."""

    sender: int
    t_sent: int
    age: int
    """t_now - t_sent >= 1 steps."""
    item: T


class _LastGiven:
    """Per (receiver, sender) link: the newest t_sent handed to the receiver so far, for the
    links that ever had one (sorted int64 keys ``recv * n + send``; O(links used), not n^2)."""

    NONE = -(2**62)

    def __init__(self, n: int) -> None:
        self.n = n
        self.reset()

    def reset(self) -> None:
        self._keys = np.zeros(0, dtype=np.int64)
        self._vals = np.zeros(0, dtype=np.int64)

    def get(self, recv: np.ndarray, send: np.ndarray) -> np.ndarray:
        q = recv * self.n + send
        if not len(self._keys):
            return np.full(len(q), self.NONE, dtype=np.int64)
        pos = np.minimum(np.searchsorted(self._keys, q), len(self._keys) - 1)
        return np.where(self._keys[pos] == q, self._vals[pos], self.NONE)

    def update_max(self, recv: np.ndarray, send: np.ndarray, t_sent: np.ndarray) -> None:
        """Raise each link's entry to ``t_sent`` (max over repeated links)."""
        if not len(recv):
            return
        keys = np.concatenate([self._keys, recv * self.n + send])
        vals = np.concatenate([self._vals, t_sent])
        order = np.lexsort((vals, keys))  # by key, then value: each key's last is its max
        keys, vals = keys[order], vals[order]
        last = np.ones(len(keys), dtype=bool)
        last[:-1] = keys[1:] != keys[:-1]
        self._keys, self._vals = keys[last], vals[last]


@dataclass(frozen=True)
class ArrivalArrays(Generic[T]):
    """The arrivals of one ``DelayLine.pop_arrays``, as arrays sorted by receiver, then sender,
    then t_sent (the order of ``pop``'s lists)."""

    recv: np.ndarray
    """(M,) int64 receiver ids."""
    send: np.ndarray
    """(M,) int64 sender ids."""
    t_sent: np.ndarray
    """(M,) int64 steps the frames were sent at."""
    items: tuple[Mapping[int, T], ...]
    """The ``items`` mapping each frame was pushed with: frame m is ``items[batch[m]][send[m]]``."""
    batch: np.ndarray
    """(M,) int64 index into ``items``."""

    def item(self, m: int) -> T:
        return self.items[int(self.batch[m])][int(self.send[m])]


class DelayLine(Generic[T]):
    """Frames in flight, per (receiver, sender), released at their arrival step.

    ``push`` then ``pop`` at each relay step t: push the frames of t-1 that got through with
    their per-link delays (d = 1 arrives in the same step's pop), pop(t) returns, per receiver,
    what arrives at t (and anything due earlier that a skipped step never popped) in a
    deterministic order: sender ascending, then t_sent ascending. Pure: no clock, no threads.
    ``push_edges`` / ``pop_arrays`` are the same with per-link arrays instead of (N, N)
    matrices and per-receiver lists (memory O(frames in flight + links used), not N^2).
    """

    def __init__(self, n: int, inbox: str = "newest") -> None:
        if inbox not in INBOX_POLICIES:
            raise ValueError(f"inbox={inbox!r}: use one of {INBOX_POLICIES}")
        self.n, self.inbox = n, inbox
        self.dropped_stale = 0
        """Frames the 'newest' policy dropped (superseded in the same pop, or out of order)."""
        self._due: dict[int, list[tuple[np.ndarray, np.ndarray, int, Mapping[int, T]]]] = {}
        self._newest = _LastGiven(n)  # last t_sent given, per (i, j)

    def reset(self) -> None:
        self._due.clear()
        self._newest.reset()
        self.dropped_stale = 0

    def __len__(self) -> int:
        """Frames (per link) still in flight."""
        return sum(len(r) for batches in self._due.values() for r, _, _, _ in batches)

    def push(self, t_sent: int, items: Mapping[int, T], delays: np.ndarray,
             through: np.ndarray) -> None:
        """Queue ``items[j]`` towards every i with ``through[i, j]``, arriving at
        t_sent + delays[i, j] (delays >= 1 there). ``items`` must hold every such j."""
        recv, send = np.nonzero(through)
        self.push_edges(t_sent, items, recv, send, np.asarray(delays)[recv, send])

    def push_edges(self, t_sent: int, items: Mapping[int, T], recv: np.ndarray,
                   send: np.ndarray, delays: np.ndarray) -> None:
        """Queue ``items[send[e]]`` towards ``recv[e]``, arriving at t_sent + delays[e] (>= 1)."""
        recv = np.asarray(recv, dtype=np.int64)
        send = np.asarray(send, dtype=np.int64)
        if not len(recv):
            return
        d = np.asarray(delays, dtype=np.int64)
        if (d < 1).any():
            raise ValueError("delays must be >= 1 step on every link that got through")
        missing = [j for j in np.unique(send).tolist() if j not in items]
        if missing:
            raise ValueError(f"push: no item for senders {sorted(missing)}")
        for arrive in np.unique(d):
            sel = d == arrive
            self._due.setdefault(t_sent + int(arrive), []).append(
                (recv[sel], send[sel], t_sent, items))

    def pop_arrays(self, t: int) -> ArrivalArrays[T]:
        """The arrivals at step t under the inbox policy, as arrays (see ``ArrivalArrays``)."""
        batches = [b for k in sorted(k for k in self._due if k <= t) for b in self._due.pop(k)]
        if not batches:
            z = np.zeros(0, dtype=np.int64)
            return ArrivalArrays(z, z, z, (), z)
        recv = np.concatenate([b[0] for b in batches])
        send = np.concatenate([b[1] for b in batches])
        tsent = np.concatenate([np.full(len(b[0]), b[2], dtype=np.int64) for b in batches])
        which = np.concatenate([np.full(len(b[0]), k, dtype=np.int64)
                                for k, b in enumerate(batches)])
        order = np.lexsort((tsent, send, recv))  # receiver, then sender, then t_sent
        recv, send, tsent, which = recv[order], send[order], tsent[order], which[order]
        if self.inbox == "newest":
            # last of each (i, j) run is the newest; keep it only if newer than the last given
            last = np.ones(len(recv), dtype=bool)
            last[:-1] = (recv[1:] != recv[:-1]) | (send[1:] != send[:-1])
            keep = last & (tsent > self._newest.get(recv, send))
            self.dropped_stale += int((~keep).sum())
            recv, send, tsent, which = recv[keep], send[keep], tsent[keep], which[keep]
        self._newest.update_max(recv, send, tsent)
        return ArrivalArrays(recv, send, tsent, tuple(b[3] for b in batches), which)

    def pop(self, t: int) -> list[list[Arrival[T]]]:
        """inboxes[i]: the arrivals at i at step t under the inbox policy."""
        a = self.pop_arrays(t)
        out: list[list[Arrival[T]]] = [[] for _ in range(self.n)]
        for m, (i, j, ts) in enumerate(zip(a.recv.tolist(), a.send.tolist(), a.t_sent.tolist(),
                                           strict=True)):
            out[i].append(Arrival(j, ts, t - ts, a.item(m)))
        return out
