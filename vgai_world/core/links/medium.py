"""The shared medium: slotted ALOHA per step among the senders each receiver can hear.

Airtime: one step T_s is cut into S slots, each long enough for the step's largest frame,

    slot = 8 (L_max + overhead) / R_b + guard,      S = max(1, floor(T_s / slot))

(or S is configured). Every sender with a frame on the air picks one slot, uniformly and
seeded by (run seed, t, j). Receiver i loses j's frame (``LinkCode.COLLIDED``) when another
sender it hears (``interference_range_m``, default: the senders of its links) picked the same
slot, or, half duplex, when i itself transmits in that slot. With k contenders in i's
neighbourhood (j and, half duplex, i included) a frame survives with probability

    P(no collision) = (1 - 1/S)^(k - 1)                     (slotted ALOHA, Roberts 1975)

so dense flocks and large messages (fewer slots) lose more; the per-neighbourhood capacity is S
frames per step, i.e. about R_b T_s bits. Hidden terminals are modelled for free: two senders
that cannot hear each other still collide at a receiver that hears both. The Radio's byte
budget stays as the simpler, separate model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vgai_world.core.config import ConfigError
from vgai_world.core.links import draws


@dataclass
class MediumConfig:
    """Slotted-ALOHA contention for airtime within each receiver's hearing range."""

    enabled: bool = False
    """Off by default: every frame has the channel to itself, as before."""
    slots: int = 0
    """ALOHA slots per step S; 0 derives S from the airtime of the step's largest frame (see the
    module docstring), so capacity follows bitrate, T_s and message size."""
    guard_s: float = 130e-6
    """Per-slot overhead in seconds besides the frame: 130 us is the nRF24L01+'s TX settling
    time. With 48-byte messages, 9 bytes of framing, 2 Mbit/s and T_s = 10 ms it gives S = 27."""
    interference_range_m: float | None = None
    """Distance in metres within which a sender interferes at a receiver; None: exactly the
    senders of the receiver's links (the graph, after the path-loss cut-off), i.e. hearing and
    interference range are the same."""
    half_duplex: bool = True
    """A receiver cannot hear in the slot it transmits in (true of every single-antenna radio)."""

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Raise ConfigError, naming the fix, for the first bad value."""
        if not isinstance(self.slots, int) or self.slots < 0:
            raise ConfigError(f"medium.slots={self.slots!r}: use a positive number of slots, "
                              "or 0 to derive it from the airtime")
        if not (self.guard_s >= 0 and math.isfinite(self.guard_s)):
            raise ConfigError(f"medium.guard_s={self.guard_s!r}: must be >= 0 seconds")
        r = self.interference_range_m
        if r is not None and not r > 0:
            raise ConfigError(f"medium.interference_range_m={r!r}: use a positive distance in "
                              "metres, or None for the graph's links")


class Medium:
    """Which frames collide at which receivers at one relay step."""

    def __init__(self, cfg: MediumConfig, bitrate_bps: float, overhead_bytes: int,
                 ts: float) -> None:
        self.cfg, self.bitrate, self.overhead, self.ts = cfg, bitrate_bps, overhead_bytes, ts

    def slot_count(self, max_bytes: int) -> int:
        """S for a step whose largest frame has ``max_bytes`` payload bytes."""
        if self.cfg.slots:
            return self.cfg.slots
        slot = 8.0 * (max_bytes + self.overhead) / self.bitrate + self.cfg.guard_s
        # frames longer than a step all share one slot: any two contenders collide
        return max(1, math.floor(self.ts / slot + 1e-9))

    @staticmethod
    def slots_of(seed: int, t: int, n: int, slots: int) -> np.ndarray:
        """(n,) slot each sender picks at relay step t (once per sender: a broadcast)."""
        u = draws.uniform(seed, draws.SLOT, t, np.arange(n, dtype=np.uint64), draws.BROADCAST)
        return np.minimum((u * slots).astype(np.int64), slots - 1)

    def collided(self, positions: np.ndarray, t: int, seed: int, on_air: np.ndarray,
                 nbytes: np.ndarray, links: np.ndarray) -> np.ndarray:
        """(N, N) bool, [receiver i, sender j]: j's frame collided at i.

        ``on_air`` (N,) bool: senders transmitting a frame at this step (sent a message and
        radio up); ``nbytes`` (N,) their payload sizes; ``links`` (N, N) bool: who hears whom,
        used as the interference range unless ``interference_range_m`` is set. Only entries
        with ``links[i, j] & on_air[j]`` are meaningful.
        """
        n = len(on_air)
        if not on_air.any():
            return np.zeros((n, n), dtype=bool)
        slots = self.slot_count(int(np.max(np.where(on_air, nbytes, 0))))
        slot = self.slots_of(seed, t, n, slots)
        if self.cfg.interference_range_m is None:
            hear = links.copy()
        else:
            pos = np.asarray(positions, dtype=np.float64)
            dist = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=-1)
            hear = dist <= self.cfg.interference_range_m
        np.fill_diagonal(hear, self.cfg.half_duplex)  # i "hears" itself: it is deaf then
        loud = (hear & on_air[None, :]).astype(np.int32)  # [i, k]: k's frame reaches i
        same = (slot[:, None] == slot[None, :]).astype(np.int32)  # [k, j]: same slot
        # frames in j's slot at i, minus j's own (counted iff it reaches i)
        return (loud @ same - loud) > 0
