"""The contract every impairment and every link backend is written to (a leaf: numpy and the
edge type only, so an impairment's module, the registry and a backend all import it without
importing each other).

Two kinds of part decide the fates of the links of a step (``LinkModel.fates_edges``):

- An *impairment* (path loss, medium, delay, failures, terrain, ... ``impairments.IMPAIRMENTS``)
  is one ``link_model`` section that acts in one of the ``STAGES``: it reads and narrows a
  ``FateStep``, the step's decision in the making. It draws its randomness per (seed, stream,
  t, sender, receiver) (``draws``), so its fates depend neither on evaluation order nor on the
  driver.
- A *link backend* (ns-3, ``ns3/backend.py``) is a simulator that decides the stages it
  replaces itself (``impairments.Backend.replaces``); it is written to ``LinkBackend``.

Either kind is an entry of ``impairments``: a new one is one module plus one
``register_impairment`` / ``register_backend`` call.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from vgai_world.core.edges import EdgeList

STAGES: tuple[str, ...] = ("budget", "reach", "radios", "contention", "delay")
"""The stages of a step's fates, in the order they run (each impairment acts in one):

- budget: extra loss per link in dB (terrain), which reach's link budget and a backend pay;
- reach: which links exist (NO_LINK beyond a cut-off) and which pass a loss draw (path loss);
- radios: whose radio sends and hears at t-1 (failures);
- contention: frames colliding on the shared medium, MAC queues (medium);
- delay: steps from sending to arrival of each frame that got through (delay).

An explicit order, not a generic chain, because the causes are not independent: the link
budget needs the blocking loss, the medium contends only among the frames really on the air,
a delay belongs only to a frame that got through, and the first cause a link meets is its
``LinkCode`` (``model``'s docstring). A backend (``LinkBackend``) steps at the start of
contention, after radios, and decides the stages it replaces."""

STAGE_WORDS = {"budget": "blocking losses", "reach": "path loss", "radios": "radio failures",
               "contention": "the medium", "delay": "delays"}
"""What each stage models, in words (error messages)."""


@dataclass
class FateStep:
    """One relay step's decision in the making, for the frames sent at t-1 over each link of
    ``edges``: what the stages read and narrow. Impairments change only the fields their stage
    owns (the docs below say which); ``LinkModel.fates_edges`` turns the result into one
    ``LinkCode`` per link."""

    pos: np.ndarray
    """(N, 2) float64 positions at t."""
    t: int
    seed: int
    sizes: np.ndarray
    """(N,) int64 payload bytes of each sender's frame."""
    edges: EdgeList
    """The topology's graph at t (``FlockConfig.comm``); pairs off it are NO_LINK."""
    sent: np.ndarray
    """(N,) bool: who sent a frame at t-1."""
    ok: np.ndarray
    """(E,) bool: no loss draw failed so far (the ``--loss`` draw, reach's, contention's MAC
    drops); False ends as LOST. Stages may only clear it."""
    max_steps: int
    """The oldest a frame may arrive, in steps (``delay.max_steps``): the MAC queues' and a
    backend's horizon, the cap of a queued frame's delay."""
    link: np.ndarray = field(init=False)
    """(E,) bool: the link exists. reach may clear it (NO_LINK)."""
    extra_db: np.ndarray | None = None
    """(E,) float64 extra loss per link in dB (budget), or None: none."""
    tx: np.ndarray = field(init=False)
    """(N,) bool: j's radio sends at t-1 (radios may clear it: SENDER_DOWN)."""
    rx: np.ndarray = field(init=False)
    """(N,) bool: i's radio hears at t-1 (radios may clear it: RECEIVER_DOWN)."""
    on_air: np.ndarray = field(init=False)
    """(N,) bool: ``sent & tx``, set before contention: the frames really on the air."""
    rest: np.ndarray = field(init=False)
    """(E,) bool: links still undecided. Set before contention (linked, on the air, heard)
    and before delay (and neither collided nor lost: the frames that got through)."""
    collided: np.ndarray = field(init=False)
    """(E,) bool: contention's verdict, COLLIDED where a link is still undecided."""
    queued: np.ndarray | None = None
    """(E,) int64 steps each frame waited in a MAC queue (1: none), added to its delay; or
    None: no queue."""
    delay: np.ndarray = field(init=False)
    """(E,) int64 steps from sending to arrival; the delay stage sets it where ``rest`` (1
    before it: the next step)."""

    def __post_init__(self) -> None:
        e, n = len(self.edges), len(self.sent)
        self.link = np.ones(e, dtype=bool)
        self.tx = np.ones(n, dtype=bool)
        self.rx = np.ones(n, dtype=bool)
        self.on_air = self.sent.copy()
        self.rest = np.ones(e, dtype=bool)
        self.collided = np.zeros(e, dtype=bool)
        self.delay = np.zeros(e, dtype=np.int64)


class BackendFates(Protocol):
    """A backend's decision at relay step t for the frames of t-1, per link of the graph.

    ``code`` is all a backend must give. One that also has ns-3's per-link detail, (E,)
    ``reason``, ``rx_dbm`` and ``snr_db`` (as ``ns3.backend.Ns3Fates``), has the Radio pass it
    on (``Relay.detail``, the world's ``link_edges`` message); without ``reason`` none is."""

    code: np.ndarray
    """(E,) uint8 ``LinkCode``: DELIVERED (arrives at t), LOST, COLLIDED, IN_FLIGHT (its fate
    comes later, through ``LinkBackend.late``), or SILENT (nothing sent)."""


@dataclass(frozen=True)
class LateArrivals:
    """Frames a backend decided IN_FLIGHT earlier that reached their receiver in the last
    step."""

    recv: np.ndarray
    send: np.ndarray
    t_sent: np.ndarray
    """(M,) int64 each: receiver, sender and the step the frame was sent at."""
    lost: int
    """IN_FLIGHT frames that ended lost or collided, or were too late to use (> max_steps)."""


class LinkBackend(Protocol):
    """A simulator that decides the fates of links itself (ns-3: ``ns3.backend.Ns3Radio``).

    Built by ``LinkModel`` at t = 0 of every episode (and on first use) from its section, the
    team size n, the step T_s, the run seed and ``delay.max_steps``
    (``impairments.Backend.build``). Seeding: every random choice derives from the run seed, the
    config and the inputs, so the same run gives the same fates in every driver. Stepped once
    per relay step, t = 0, 1, 2, ... in order (a backend may refuse any other order).
    """

    def step(self, t: int, positions: np.ndarray, on_air: np.ndarray, sizes: np.ndarray,
             edges: EdgeList, extra_db: np.ndarray | None = None) -> BackendFates:
        """The fates at relay step t of the frames of t-1: senders ``on_air`` (N,) bool with
        payloads of ``sizes`` (N,) bytes, from ``positions`` (N, 2) at t, over every link of
        ``edges``; ``extra_db`` (E,): the budget stage's extra loss per link."""
        ...

    def late(self, t: int) -> LateArrivals:
        """The frames an earlier step left IN_FLIGHT that reached their receivers by t (called
        after ``step(t)``, through ``LinkModel.late``)."""
        ...


__all__ = ["STAGES", "STAGE_WORDS", "BackendFates", "FateStep", "LateArrivals", "LinkBackend"]
