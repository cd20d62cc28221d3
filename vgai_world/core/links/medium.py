"""The shared medium: slotted ALOHA per step among the senders each receiver can hear, or
(``mac = "csma"``) carrier sense with backoff and queues (``csma.py``).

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

from vgai_world.core.edges import EdgeList
from vgai_world.core.fields import ConfigError, check_field_types
from vgai_world.core.links import draws
from vgai_world.core.links.csma import Csma
from vgai_world.core.topology import disk_edges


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
    mac: str = "aloha"
    """'aloha': the slots above; 'csma': carrier sense with random backoff and a queue per
    sender (``csma.py``), whose frames can finish steps late. The fields below are csma's."""
    slot_s: float = 9e-6
    """csma: backoff slot (9 us: 802.11 OFDM; 802.15.4's unit backoff period is 320 us)."""
    difs_s: float = 34e-6
    """csma: idle time sensed before the backoff (802.11a DIFS = SIFS 16 + 2 slots; 802.15.4:
    CCA 128 us + RX-TX turnaround 192 us)."""
    cw: int = 16
    """csma: backoff slots drawn uniformly from 0..cw-1 (802.11 CWmin 15 + 1; 802.15.4 2^BE
    with macMinBE 3: 8)."""
    preamble_s: float = 20e-6
    """csma: PHY preamble and header time before the frame's bits (802.11a: 20 us)."""
    send_window_s: float = 0.005
    """csma: a sender's frame reaches its MAC at a seeded time in [0, send_window_s) of the
    step (as the ns-3 backend's), half the 10 ms step."""

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Raise ConfigError, naming the fix, for the first bad value."""
        check_field_types(self, "medium.")
        if not isinstance(self.slots, int) or self.slots < 0:
            raise ConfigError(f"medium.slots={self.slots!r}: use a positive number of slots, "
                              "or 0 to derive it from the airtime")
        if not (self.guard_s >= 0 and math.isfinite(self.guard_s)):
            raise ConfigError(f"medium.guard_s={self.guard_s!r}: must be >= 0 seconds")
        r = self.interference_range_m
        if r is not None and not r > 0:
            raise ConfigError(f"medium.interference_range_m={r!r}: use a positive distance in "
                              "metres, or None for the graph's links")
        if self.mac not in ("aloha", "csma"):
            raise ConfigError(f"medium.mac={self.mac!r}: use 'aloha' or 'csma'")
        for name in ("slot_s", "difs_s", "preamble_s", "send_window_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"medium.{name}={v!r}: use seconds >= 0")
        if self.cw < 1:
            raise ConfigError(f"medium.cw={self.cw!r}: use 1 or more backoff slots")


class Medium:
    """Which frames collide at which receivers at one relay step."""

    def __init__(self, cfg: MediumConfig, bitrate_bps: float, overhead_bytes: int,
                 ts: float, n: int = 0) -> None:
        self.cfg, self.bitrate, self.overhead, self.ts = cfg, bitrate_bps, overhead_bytes, ts
        self.csma = None if cfg.mac != "csma" else Csma(
            n, ts, cfg.slot_s, cfg.difs_s, cfg.cw, cfg.preamble_s, cfg.send_window_s,
            bitrate_bps, overhead_bytes, cfg.half_duplex)

    def reset(self) -> None:
        """A new episode: every sender's queue empty (csma)."""
        if self.csma is not None:
            self.csma.reset()

    def csma_edges(self, positions: np.ndarray, t: int, seed: int, on_air: np.ndarray,
                   nbytes: np.ndarray, links: EdgeList, max_steps: int
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """csma: (collided, delay in steps, expired) per edge of ``links`` (``csma.py``)."""
        hear = links if self.cfg.interference_range_m is None else disk_edges(
            np.asarray(positions, dtype=np.float64), self.cfg.interference_range_m)
        return self.csma.step(t, seed, on_air, nbytes, hear, links, max_steps)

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

    def collided_edges(self, positions: np.ndarray, t: int, seed: int, on_air: np.ndarray,
                       nbytes: np.ndarray, links: EdgeList) -> np.ndarray:
        """(E,) bool over the edges of ``links`` (who hears whom, after the path-loss cut):
        the sender's frame collided at the receiver.

        ``on_air`` (N,) bool: senders transmitting a frame at this step (sent a message and
        radio up); ``nbytes`` (N,) their payload sizes. The interference range is ``links``
        itself unless ``interference_range_m`` is set (then every pair within it, by a
        KD-tree). Only edges whose sender is on the air are meaningful. O(E + N): per receiver
        the frames on the air in each slot are counted once, and j's frame collided at i iff
        another one (or i's own, half duplex) shares its slot.
        """
        n, e = len(on_air), len(links)
        if not on_air.any() or not e:
            return np.zeros(e, dtype=bool)
        slots = self.slot_count(int(np.max(np.where(on_air, nbytes, 0))))
        slot = self.slots_of(seed, t, n, slots)
        if self.cfg.interference_range_m is None:
            hear = links
        else:
            hear = disk_edges(np.asarray(positions, dtype=np.float64),
                              self.cfg.interference_range_m)
        loud = on_air[hear.send]  # hear edge (i, k): k's frame reaches i
        r, k = hear.recv[loud], hear.send[loud]
        if self.cfg.half_duplex:  # i "hears" itself in its own slot: it is deaf then
            me = np.flatnonzero(on_air)
            r, k = np.concatenate([r, me]), np.concatenate([k, me])
        keys, counts = np.unique(r * slots + slot[k], return_counts=True)
        q = links.recv * slots + slot[links.send]
        pos = np.minimum(np.searchsorted(keys, q), len(keys) - 1)
        in_slot = np.where(keys[pos] == q, counts[pos], 0)  # frames in j's slot at i
        own = on_air[links.send]  # j's own frame, counted iff it reaches i
        if hear is not links:
            own &= hear.contains(links.recv, links.send)
        return (in_slot - own) > 0

    def collided(self, positions: np.ndarray, t: int, seed: int, on_air: np.ndarray,
                 nbytes: np.ndarray, links: np.ndarray) -> np.ndarray:
        """Dense form of ``collided_edges``: (N, N) bool, [receiver i, sender j], False off
        the links of the dense (N, N) bool ``links`` (small N)."""
        edges = EdgeList.from_dense(links)
        hit = self.collided_edges(positions, t, seed, on_air, nbytes, edges)
        return edges.scatter(hit, False, bool)
