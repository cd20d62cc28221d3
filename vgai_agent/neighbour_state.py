"""Perfect neighbour state over a one-step-latency radio, by exact dead reckoning.

An agent broadcasts at t its (r(t), v(t), u(t)) as float64. A receiver at t+1 reconstructs the
sender's state at t+1 with eq. (1): r + v T_s + u T_s^2/2, v + u T_s, the same arithmetic the
physics integrates exactly, so the perfect-state controllers see their neighbours' *current*
state, as the paper assumes, although every message arrives one T_s late.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from vgai_world.core.controller import Message
from vgai_world.core.plausibility import STATE_LEN as PLAUSIBLE_STATE_LEN

STATE_LEN = PLAUSIBLE_STATE_LEN
"""[r, v, u]: the head the world's plausibility check reads (``core.plausibility``)."""


def encode_state(r: np.ndarray, v: np.ndarray, u: np.ndarray) -> np.ndarray:
    return np.concatenate([r, v, u]).astype(np.float64)


def neighbour_states(inbox: Sequence[Message], ts: float, gain: float = 1.0
                     ) -> tuple[np.ndarray, np.ndarray]:
    """(positions (M, 2), velocities (M, 2)) of the senders now, from their messages of t-1.
    ``gain``: the plant's factor on the commanded u (``FlockConfig.u_gain``)."""
    if not len(inbox):
        return np.zeros((0, 2)), np.zeros((0, 2))
    return dead_reckon(_rows(inbox, STATE_LEN), ts, gain)


def dead_reckon(p: np.ndarray, ts: float, gain: float = 1.0
                ) -> tuple[np.ndarray, np.ndarray]:
    """``neighbour_states`` of message rows ``p`` (M, >= 6) float64: [r, v, u, ...] each."""
    r, v, u = p[:, 0:2], p[:, 2:4], p[:, 4:6]
    if gain != 1.0:
        u = gain * u
    return r + v * ts + u * ts**2 / 2, v + u * ts


def _rows(inbox: Sequence[Message], width: int) -> np.ndarray:
    """(M, width) float64: the first ``width`` values of each message's payload."""
    mat = getattr(inbox, "payloads", None)  # an Inbox received as one matrix: no stacking
    if mat is not None and mat.shape[1] >= width:
        return np.asarray(mat[:, :width], dtype=np.float64)
    return np.stack([np.asarray(m.payload[:width], dtype=np.float64) for m in inbox])


def stack_inboxes(inboxes: Sequence[Sequence[Message]], width: int
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(counts (K,) int64, rows (sum counts, width) float64): K inboxes' messages concatenated
    in inbox order, the first ``width`` values of each payload (an agent batch's input; with
    ``edges.inbox_edges(counts)`` row e is node K + e). ValueError for a payload shorter than
    ``width``, naming the inbox: the per-agent form cannot read it either."""
    counts = np.array([len(b) for b in inboxes], dtype=np.int64)
    parts = []
    for k, box in enumerate(inboxes):
        if not len(box):
            continue
        rows = _rows(box, width)
        if rows.shape != (len(box), width):
            raise ValueError(f"inbox {k}: a payload shorter than the {width} values this "
                             f"controller sends")
        parts.append(rows)
    return counts, (np.concatenate(parts) if parts else np.zeros((0, width)))
