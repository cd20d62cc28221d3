"""The world's plausibility check of state messages: a claim against the sender's true state.

The position-based ``local`` controller and the perfect-state DAGNN / GRNN broadcast their own
state first in every outbox, float64 ``[r (2), v (2), u (2), ...]`` (``STATE_LEN`` values:
position at the step it was sent, velocity, the command it applied; vgai_agent.neighbour_state).
Access control cannot stop a host from misstating its *own* agents (docs/RUNTIME.md, "Trust
model"): such a lie is well formed, so only a comparison with an independent measurement of the
sender catches it. The world knows every sender's true state, so it plays that measurement:
with a tolerance ``tol`` (``RuntimeConfig.plausibility``, ``Episode(plausibility=...)``) a
message is implausible when any claimed value is off by more than ``tol`` in its own unit
(m, m/s, and the command's unit) or it carries no state at all, and the radio drops it before
any receiver sees it (``RadioCounters.dropped_implausible``, per link it would have reached).

Real-world analogue: a receiver cross-checking a neighbour's broadcast position against its
own radar / GNSS-relative measurement of that neighbour (the ADS-B plausibility checks of
aviation); ``tol`` is that measurement's accuracy. Here the reference is exact, the best case.

Pure functions only: the episode (``core.episode``) calls them, whichever driver runs it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

STATE_LEN = 6
"""Values of the state every state-broadcasting controller sends first: r, v, u (2 each)."""


def state_errors(payloads: Sequence[np.ndarray], r: np.ndarray, v: np.ndarray, u: np.ndarray
                 ) -> np.ndarray:
    """(M,) the largest deviation of message m's claimed [r, v, u] from its sender's true
    ``r[m]``, ``v[m]``, ``u[m]`` ((M, 2) each), the claim read as float64; +inf for a payload
    of fewer than ``STATE_LEN`` values (it claims no state, so it cannot be checked) or a
    non-finite claim."""
    m = len(payloads)
    err = np.full(m, np.inf)
    ok = np.array([np.asarray(p).size >= STATE_LEN for p in payloads], bool)
    if not ok.any():
        return err
    claim = np.stack([np.asarray(p).reshape(-1)[:STATE_LEN].astype(np.float64)
                      for p, good in zip(payloads, ok, strict=True) if good])
    truth = np.concatenate([r, v, u], axis=1)[ok]
    with np.errstate(invalid="ignore"):
        dev = np.abs(claim - truth).max(axis=1)
    err[ok] = np.where(np.isfinite(dev), dev, np.inf)
    return err


def implausible(payloads: Sequence[np.ndarray], r: np.ndarray, v: np.ndarray, u: np.ndarray,
                tol: float) -> np.ndarray:
    """(M,) bool: message m misstates its sender by more than ``tol`` (``state_errors``)."""
    if not tol > 0:
        raise ValueError(f"plausibility tolerance {tol!r}: give a positive number (metres, "
                         f"m/s), e.g. 0.1; 0 turns the check off")
    return state_errors(payloads, r, v, u) > tol
