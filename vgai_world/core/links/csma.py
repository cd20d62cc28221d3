"""Carrier sense with random backoff, one MAC queue per sender: the shared medium's ``csma`` mode
(``medium.mac = "csma"``), what 802.11's DCF and 802.15.4's unslotted CSMA/CA do for broadcast
frames (no ACK, no retry), in place of slotted ALOHA.

Per relay step t, for the frames of s = t - 1, in seconds from the start of the run:

- sender j's frame is ready at r_j = max(s T_s + o_j, q_j): o_j uniform in [0, send_window_s)
  from u(seed, CSMA_SEND, s, j), q_j the end of j's previous frame (its queue);
- it attempts at a_j = r_j + difs_s + k_j slot_s, k_j uniform in {0 .. cw - 1} from
  u(seed, CSMA_BACKOFF, s, j);
- senders go in order of a_j. j starts at the first idle time >= a_j: while a frame j hears
  (``hear``: the graph, or every sender within ``interference_range_m``) is on the air at that
  time, j waits for its end plus difs_s plus its k_j slots again (it froze its backoff);
  j's frame ends airtime_j = preamble_s + 8 (L_j + overhead) / R_b later;
- two senders that hear each other and start within one slot_s both sensed the channel idle:
  their frames overlap. So do frames of senders that cannot hear each other (hidden
  terminals).

Receiver i loses j's frame (COLLIDED) when it was busy as j's frame began: receiving another
frame it hears that began before j's (or within the same slot: neither can be decoded), or,
half duplex, transmitting. A frame that begins while i decodes j's is the one lost: i stays
locked on the first preamble, as ns-3's PHY does. A frame that ends in step s + d arrives at
s + d (d >= 1 steps; d > 1: IN_FLIGHT); one that cannot start within ``max_steps`` steps of
s is dropped by the sender's MAC (its lifetime expired: LOST). Frames of later steps defer to
a late frame still on the air; a late frame's own fate is decided when its step is relayed,
against the frames known then. The queue state (q_j) carries over steps: reset it with a new
episode.
"""

from __future__ import annotations

import numpy as np

from vgai_world.core.edges import EdgeList
from vgai_world.core.links import draws

CSMA_SEND = 0x4353_4D53  # "CSMS": when a sender's frame reaches its MAC within the step
CSMA_BACKOFF = 0x4353_4D42  # "CSMB": its backoff slots


class Csma:
    """The CSMA medium's state over an episode (each sender's queue) and its per-step fates."""

    def __init__(self, n: int, ts: float, slot_s: float, difs_s: float, cw: int,
                 preamble_s: float, send_window_s: float, bitrate_bps: float,
                 overhead_bytes: int, half_duplex: bool = True) -> None:
        self.n, self.ts = n, ts
        self.slot, self.difs, self.cw = slot_s, difs_s, cw
        self.preamble, self.window = preamble_s, send_window_s
        self.bitrate, self.overhead, self.half_duplex = bitrate_bps, overhead_bytes, half_duplex
        self.reset()

    def reset(self) -> None:
        self.queue_free = np.zeros(self.n)
        """End time (s) of each sender's last frame: its MAC is busy until then."""
        self._air: list[tuple[int, float, float]] = []  # (sender, start, end) still relevant

    def airtime(self, nbytes: np.ndarray) -> np.ndarray:
        return self.preamble + 8.0 * (np.asarray(nbytes, np.float64) + self.overhead) / self.bitrate

    def step(self, t: int, seed: int, on_air: np.ndarray, nbytes: np.ndarray, hear: EdgeList,
             links: EdgeList, max_steps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(collided, delay, expired), each (E,) over ``links``, for the frames of t-1 of the
        senders ``on_air``: collided at the receiver, steps to arrival (>= 1), dropped by the
        sender's MAC. ``hear``: who hears whom (carrier sense and interference)."""
        s = t - 1
        e = len(links)
        senders = np.flatnonzero(on_air)
        if not len(senders) or s < 0:
            return np.zeros(e, bool), np.ones(e, np.int64), np.zeros(e, bool)
        t0 = s * self.ts
        js = senders.astype(np.uint64)
        offset = draws.uniform(seed, CSMA_SEND, s, js, draws.BROADCAST) * self.window
        k = np.minimum((draws.uniform(seed, CSMA_BACKOFF, s, js, draws.BROADCAST)
                        * self.cw).astype(np.int64), self.cw - 1)
        ready = np.maximum(t0 + offset, self.queue_free[senders])
        attempt = ready + self.difs + k * self.slot
        air = self.airtime(np.asarray(nbytes)[senders])
        hears = [set() for _ in range(self.n)]  # hears[j]: senders j can hear
        for i, kk in zip(hear.recv.tolist(), hear.send.tolist(), strict=True):
            hears[i].add(kk)
        # frames of earlier steps still on the air at t0 hold the channel for those who hear them
        on = [(j, a, b) for j, a, b in self._air if b > t0]
        start = np.zeros(self.n)
        end = np.zeros(self.n)
        lifetime = t0 + max_steps * self.ts
        expired = np.zeros(self.n, bool)
        for m in np.argsort(attempt, kind="stable").tolist():
            j = int(senders[m])
            st = float(attempt[m])
            backoff = self.difs + float(k[m]) * self.slot
            heard = [(a, b) for kk, a, b in on if kk in hears[j]]
            moved = True
            while moved:  # wait out every frame j hears on the air when it would start
                moved = False
                for a, b in heard:
                    if a + self.slot <= st < b:
                        st, moved = b + backoff, True
            if st > lifetime:
                expired[j] = True
                continue
            start[j], end[j] = st, st + float(air[m])
            on.append((j, start[j], end[j]))
            self.queue_free[j] = end[j]
        self._air = [x for x in on if x[2] > t0]
        collided = self._overlaps(on, start, end, on_air & ~expired, hear, links)
        send = links.send
        arrive = np.ceil(end[send] / self.ts - 1e-9).astype(np.int64)
        delay = np.maximum(arrive - s, 1)
        return collided, delay, expired[send]

    def _overlaps(self, on: list[tuple[int, float, float]], start: np.ndarray, end: np.ndarray,
                  sent: np.ndarray, hear: EdgeList, links: EdgeList) -> np.ndarray:
        """(E,) bool: receiver i was already busy when j's frame began: another frame it hears
        (or, half duplex, its own) started before, or within the slot of, j's start and had
        not ended. A frame that begins later, while i decodes j's, does not take it: i stays
        locked on the first preamble, as ns-3's PHY does (the later one is the one dropped).
        Vectorized per receiver: the frames on the air at i at time a that started before
        a + slot number #(starts < a + slot) - #(ends <= a)."""
        e = len(links)
        if not on or not e:
            return np.zeros(e, bool)
        fs = np.array([x[0] for x in on], np.int64)
        fa = np.array([x[1] for x in on])
        fb = np.array([x[2] for x in on])
        # (receiver, frame) pairs: frame f of sender k reaches i when i hears k (or i == k)
        by_send = np.argsort(fs, kind="stable")
        first = np.searchsorted(fs[by_send], np.arange(self.n))
        count = np.searchsorted(fs[by_send], np.arange(self.n), side="right") - first
        pairs_r = [hear.recv]
        pairs_k = [hear.send]
        if self.half_duplex:
            me = np.unique(fs)
            pairs_r.append(me)
            pairs_k.append(me)
        r = np.concatenate(pairs_r)
        kk = np.concatenate(pairs_k)
        reps = count[kk]
        rr = np.repeat(r, reps)
        base = np.repeat(first[kk], reps)
        within = np.arange(len(rr)) - np.repeat(np.cumsum(reps) - reps, reps)
        f = by_send[base + within]
        span = float(max(fb.max(), 1.0)) + 1.0  # receivers' blocks apart on one time axis
        starts = np.sort(rr * span + fa[f])
        ends = np.sort(rr * span + fb[f])
        i, j = links.recv, links.send
        a = i * span + start[j]
        n_over = (np.searchsorted(starts, a + self.slot, side="left")
                  - np.searchsorted(ends, a, side="right"))
        own = sent[j].astype(np.int64)  # j's own frame, counted iff i hears j
        if hear is not links:
            own = own * hear.contains(i, j)
        return sent[j] & ((n_over - own) > 0)
