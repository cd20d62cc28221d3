"""Lying agents, for robustness studies and tests: what a compromised host may do to its own
agents' outboxes (docs/RUNTIME.md, "Trust model"), well formed and within ``MAX_MAGNITUDE``.

A ``Lie`` rewrites one agent's outgoing payload from what that agent knows (its observation
and inbox); the agent itself still acts on the truth. ``LyingPolicy`` / ``LyingBatch`` wrap an
honest ``AgentPolicy`` / ``AgentBatch`` and apply a lie to chosen agents; ``Ignoring`` is the
reference a rejected lie is compared with: a receiver that never hears the liars, as if every
one of their links were lost.

The state lies (``Offset``, ``Toward``, ``Away``, ``RandomState``) rewrite the ``[r, v, u]``
head that the ``local`` controller and the perfect-state DAGNN / GRNN send
(``vgai_agent.neighbour_state``); ``ScaleRegisters`` scales a learned controller's registers
(the vision controllers send nothing else).
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from typing import Protocol

import numpy as np

from vgai_world.core.controller import AgentBatch, AgentObs, AgentPolicy, Message
from vgai_world.core.hashing import link_uniform

_LIE_SALT = 0x4C49_4152  # "LIAR": a stream apart from the radio's draws of the same seed


class Lie(Protocol):
    """``lie(obs, inbox, payload) -> payload``: what the liar sends instead of ``payload``."""

    def __call__(self, obs: AgentObs, inbox: Sequence[Message], payload: np.ndarray
                 ) -> np.ndarray: ...


def _claim(payload: np.ndarray, r: np.ndarray | None = None, v: np.ndarray | None = None
           ) -> np.ndarray:
    out = np.array(payload, copy=True)
    if r is not None:
        out[0:2] = r
    if v is not None:
        out[2:4] = v
    return out


def _heard(inbox: Sequence[Message]) -> np.ndarray:
    """(M, 2) the positions the inbox's senders claimed (their r of the step they sent)."""
    if not len(inbox):
        return np.zeros((0, 2))
    return np.stack([np.asarray(m.payload[:2], dtype=np.float64) for m in inbox])


class Offset:
    """Claim to be ``offset`` (metres, (2,)) from where the agent is."""

    def __init__(self, offset: Sequence[float] = (1.0, 0.0)) -> None:
        self.offset = np.asarray(offset, dtype=np.float64)

    def __call__(self, obs: AgentObs, inbox: Sequence[Message], payload: np.ndarray
                 ) -> np.ndarray:
        return _claim(payload, np.asarray(obs.position) + self.offset)


class Toward:
    """Claim to sit ``gap`` metres from the nearest neighbour heard, on the line to it (issue
    32's lie: 5 cm, inside the potential's repulsive core, so that neighbour flees)."""

    def __init__(self, gap: float = 0.05) -> None:
        self.gap = float(gap)

    def __call__(self, obs: AgentObs, inbox: Sequence[Message], payload: np.ndarray
                 ) -> np.ndarray:
        r = np.asarray(obs.position, dtype=np.float64)
        heard = _heard(inbox)
        if not len(heard):
            return np.array(payload, copy=True)
        d = np.linalg.norm(heard - r, axis=1)
        j = int(np.argmin(d))
        if d[j] <= self.gap:
            return np.array(payload, copy=True)
        return _claim(payload, heard[j] + (r - heard[j]) * (self.gap / d[j]))


class Away:
    """Claim to be ``distance`` metres farther from the heard neighbours' centroid (the flock
    is pulled outwards after a member that is not there)."""

    def __init__(self, distance: float = 2.0) -> None:
        self.distance = float(distance)

    def __call__(self, obs: AgentObs, inbox: Sequence[Message], payload: np.ndarray
                 ) -> np.ndarray:
        r = np.asarray(obs.position, dtype=np.float64)
        heard = _heard(inbox)
        if not len(heard):
            return np.array(payload, copy=True)
        out = r - heard.mean(axis=0)
        norm = float(np.linalg.norm(out))
        unit = out / norm if norm > 0 else np.array([1.0, 0.0])
        return _claim(payload, r + self.distance * unit)


class RandomState:
    """Random plausible values: a position uniform in the disc of ``radius`` metres around the
    agent and a velocity uniform in the square of ``speed`` m/s, drawn anew every step from
    (``seed``, t, agent), so a run is reproducible."""

    def __init__(self, radius: float = 1.0, speed: float = 3.0, seed: int = 0) -> None:
        self.radius, self.speed, self.seed = float(radius), float(speed), int(seed)

    def __call__(self, obs: AgentObs, inbox: Sequence[Message], payload: np.ndarray
                 ) -> np.ndarray:
        u = [float(link_uniform(self.seed ^ _LIE_SALT, obs.t, obs.agent, k)) for k in range(4)]
        rad, ang = self.radius * np.sqrt(u[0]), 2 * np.pi * u[1]
        r = np.asarray(obs.position) + rad * np.array([np.cos(ang), np.sin(ang)])
        v = self.speed * (2 * np.array(u[2:4]) - 1)
        return _claim(payload, r, v)


class ScaleRegisters:
    """A learned controller's registers times ``factor``, from ``start`` (0 for a vision
    controller, whose payload is all registers; 6 after a perfect-state one's state)."""

    def __init__(self, factor: float = 10.0, start: int = 0) -> None:
        self.factor, self.start = float(factor), int(start)

    def __call__(self, obs: AgentObs, inbox: Sequence[Message], payload: np.ndarray
                 ) -> np.ndarray:
        out = np.array(payload, copy=True)
        out[self.start:] = out[self.start:] * np.asarray(self.factor, out.dtype)
        return out


class LyingPolicy:
    """``AgentPolicy`` that acts as ``inner`` does but sends ``lie`` of its payload."""

    def __init__(self, inner: AgentPolicy, lie: Lie) -> None:
        self.inner, self.lie = inner, lie

    def reset(self) -> None:
        self.inner.reset()

    def step(self, obs: AgentObs, inbox: Sequence[Message]) -> tuple[np.ndarray, np.ndarray]:
        u, payload = self.inner.step(obs, inbox)  # type: ignore[arg-type]
        return u, self.lie(obs, inbox, np.asarray(payload))


class LyingBatch:
    """``AgentBatch`` ``inner`` whose agents in ``liars`` send ``lie`` of their payloads."""

    def __init__(self, inner: AgentBatch, liars: Collection[int], lie: Lie) -> None:
        self.inner, self.liars, self.lie = inner, set(liars), lie
        self.ids = inner.ids
        self.atomic = inner.atomic

    def reset(self) -> None:
        self.inner.reset()

    def step(self, agents: Sequence[int], obs: Sequence[AgentObs],
             inboxes: Sequence[Sequence[Message]]
             ) -> tuple[np.ndarray, list[np.ndarray]]:
        u, payloads = self.inner.step(agents, obs, inboxes)
        out = [np.asarray(p) for p in payloads]
        for k, i in enumerate(agents):
            if i in self.liars:
                out[k] = self.lie(obs[k], inboxes[k], out[k])
        return u, out


class Ignoring:
    """``AgentPolicy`` ``inner`` that never hears ``senders``: every link from them lost (the
    reference of what dropping their messages costs)."""

    def __init__(self, inner: AgentPolicy, senders: Collection[int]) -> None:
        self.inner, self.senders = inner, set(senders)

    def reset(self) -> None:
        self.inner.reset()

    def step(self, obs: AgentObs, inbox: Sequence[Message]) -> tuple[np.ndarray, np.ndarray]:
        return self.inner.step(obs, [m for m in inbox if m.sender not in self.senders])
