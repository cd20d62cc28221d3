"""``LinkModelConfig`` (every link model's section, all off by default) and
``LinkModel.fates_edges``: one ``LinkCode`` per link of the step's graph (``EdgeFates``, O(E)),
the one call the Radio makes per step; ``fates`` is its dense (N, N) form for small N.

``fates_edges(positions at t, t, seed, sizes, edges, sent, passed)`` decides, for the frames
senders sent at t-1 over each link of ``edges`` (an ``EdgeList``; pairs off it are NO_LINK), in
this order (the first cause wins, as ``LinkCode`` lists):

1. NO_LINK: not in ``edges`` (the graph of ``FlockConfig.comm``), or beyond the path-loss
   cut-off;
2. SENDER_DOWN / SILENT: j's radio is off at t-1 (failure schedule) / j sent nothing;
3. RECEIVER_DOWN: i's radio is off at t-1;
4. COLLIDED: shared-medium contention among the frames on the air;
5. LOST: ``passed`` (the existing ``--loss`` draw) is False, or the path-loss PER draw fails;
6. IN_FLIGHT if the link's delay d > 1, else DELIVERED.

With ``ns3`` on (``ns3/``), ns-3 decides 4-6 instead of the medium, path loss and delay models:
COLLIDED, LOST, DELIVERED in one step, or IN_FLIGHT with the delay ns-3 gives later
(``LinkModel.late``); 1-3 and ``passed`` apply as before.

With every section off, the result equals the current Radio's status (budget 0): NO_LINK,
SILENT, LOST from ``passed``, DELIVERED (tested). Every draw is keyed by (seed, t, j, i) in its
own stream (``draws``), so fates do not depend on evaluation order or on the driver.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from vgai_world.core.constants import ALTITUDE
from vgai_world.core.edges import EdgeList
from vgai_world.core.fields import ConfigError, check_field_types, known_fields
from vgai_world.core.links.codes import LinkCode
from vgai_world.core.links.delay import DelayConfig, link_delays_of
from vgai_world.core.links.failures import FailureConfig, FailureSchedule
from vgai_world.core.links.medium import Medium, MediumConfig
from vgai_world.core.links.ns3.config import Ns3Config

if TYPE_CHECKING:
    from vgai_world.core.links.ns3.backend import LateArrivals, Ns3Fates, Ns3Radio
    from vgai_world.core.links.terrain import SceneBlockage
from vgai_world.core.links.pathloss import PathLoss, PathLossConfig
from vgai_world.core.links.terrain import TerrainConfig

_SECTIONS: dict[str, type] = {"pathloss": PathLossConfig, "medium": MediumConfig,
                              "delay": DelayConfig, "failures": FailureConfig,
                              "terrain": TerrainConfig}


@dataclass
class LinkModelConfig:
    """The radio's link models; every section is off by default (current behaviour)."""

    bitrate_bps: float = 2e6
    """Air bit rate R_b in bit/s (2 Mbit/s: the nRF24L01+'s fastest mode); sets Eb/N0 for path
    loss and the airtime of a frame for the medium."""
    overhead_bytes: int = 9
    """Framing bytes added to every payload on the air: nRF24 Enhanced ShockBurst's preamble
    (1), address (5), control field (9 bits, ~1) and CRC (2)."""
    pathloss: PathLossConfig = field(default_factory=PathLossConfig)
    """Log-distance path loss, shadowing, PER (``pathloss.py``)."""
    medium: MediumConfig = field(default_factory=MediumConfig)
    """Slotted-ALOHA contention (``medium.py``)."""
    delay: DelayConfig = field(default_factory=DelayConfig)
    """Per-link delays and the inbox policy (``delay.py``)."""
    failures: FailureConfig = field(default_factory=FailureConfig)
    """Dropouts and radio silence (``failures.py``)."""
    ns3: Ns3Config = field(default_factory=Ns3Config)
    """The radio simulated by ns-3 (``ns3/``): in place of path loss, medium and delays."""
    terrain: TerrainConfig = field(default_factory=TerrainConfig)
    """Links the scene blocks pay a diffraction loss (``terrain.py``), in path loss or ns-3."""

    def __post_init__(self) -> None:
        check_field_types(self, "link_model.")
        if not (self.bitrate_bps > 0 and math.isfinite(self.bitrate_bps)):
            raise ConfigError(f"bitrate_bps={self.bitrate_bps!r}: must be a positive rate in "
                              "bit/s (2e6 for 2 Mbit/s)")
        if not isinstance(self.overhead_bytes, int) or self.overhead_bytes < 0:
            raise ConfigError(f"overhead_bytes={self.overhead_bytes!r}: use an integer >= 0")
        for name, cls in {**_SECTIONS, "ns3": Ns3Config}.items():
            if not isinstance(getattr(self, name), cls):
                raise ConfigError(f"{name}: expected a {cls.__name__}; build it with "
                                  f"LinkModelConfig.from_dict")
        if self.terrain.enabled and not (self.pathloss.enabled or self.ns3.enabled):
            raise ConfigError("terrain is on without a link budget: turn on pathloss or ns3, "
                              "whose received power the blocking loss lowers")
        if self.ns3.enabled:
            clash = [s for s in ("pathloss", "medium", "delay") if getattr(self, s).enabled]
            if clash:
                raise ConfigError(f"ns3 is on with {', '.join(clash)}: ns-3 models path loss, "
                                  "the medium and delays itself; turn those off (delay.max_steps "
                                  "and delay.inbox still apply)")

    @property
    def enabled(self) -> bool:
        """True if any model is on (else ``fates`` reproduces the current radio)."""
        return (self.pathloss.enabled or self.medium.enabled or self.delay.enabled
                or self.failures.enabled or self.ns3.enabled)

    @property
    def delays(self) -> bool:
        """True if frames may take more than one step (delays on, or queues: ns-3's, csma's)."""
        return self.delay.enabled or self.ns3.enabled or (self.medium.enabled
                                                          and self.medium.mac == "csma")

    def to_dict(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        out["failures"] = self.failures.to_dict()
        for name in ("ns3", "terrain"):  # configs written before these stay byte-identical
            if not getattr(self, name).enabled:
                del out[name]
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> LinkModelConfig:
        """Build from a (JSON) dict, rejecting unknown keys at every level."""
        data = dict(known_fields(cls, data, "link model"))
        for name, sec in _SECTIONS.items():
            if name in data and isinstance(data[name], dict):
                data[name] = sec(**known_fields(sec, data[name], f"link model {name}"))
        if isinstance(data.get("ns3"), dict):
            data["ns3"] = Ns3Config.from_dict(data["ns3"])
        return cls(**data)


@dataclass
class LinkFates:
    """The link models' decisions at relay step t for the frames of t-1, dense (N, N)."""

    t: int
    status: np.ndarray
    """(N, N) uint8 ``LinkCode``, [receiver i, sender j]."""
    delay: np.ndarray = field(repr=False)
    """(N, N) int64 steps from sending to arrival where the frame got through, else 0."""

    @property
    def through(self) -> np.ndarray:
        """(N, N) bool: DELIVERED or IN_FLIGHT (reaches i at (t-1) + delay)."""
        return (self.status == LinkCode.DELIVERED) | (self.status == LinkCode.IN_FLIGHT)


@dataclass
class EdgeFates:
    """The link models' decisions at relay step t for the frames of t-1, per link of the
    graph: the sparse form of ``LinkFates`` (``dense()`` gives it back)."""

    t: int
    edges: EdgeList
    """The graph at t (``FlockConfig.comm``); every pair not in it is ``NO_LINK``."""
    status: np.ndarray
    """(E,) uint8 ``LinkCode`` per edge, in ``edges`` order (NO_LINK where the path-loss
    cut-off removed the link)."""
    delay: np.ndarray = field(repr=False)
    """(E,) int64 steps from sending to arrival where the frame got through, else 0; 0 also
    for an ns-3 IN_FLIGHT frame, whose delay ns-3 decides later (``LinkModel.late``)."""
    radio: Ns3Fates | None = field(default=None, repr=False)
    """ns-3's per-link detail (drop reason, rx power, SNR) when the ns-3 backend decided."""

    @property
    def through(self) -> np.ndarray:
        """(E,) bool: DELIVERED or IN_FLIGHT (reaches the receiver at (t-1) + delay)."""
        return (self.status == LinkCode.DELIVERED) | (self.status == LinkCode.IN_FLIGHT)

    def dense(self) -> LinkFates:
        """The (N, N) ``LinkFates`` (small N)."""
        return LinkFates(self.t, self.edges.scatter(self.status, LinkCode.NO_LINK, np.uint8),
                         self.edges.scatter(self.delay, 0, np.int64))


class LinkModel:
    """The configured link models for a team of ``n`` with step ``ts`` seconds."""

    def __init__(self, cfg: LinkModelConfig, n: int, ts: float) -> None:
        self.cfg, self.n, self.ts = cfg, n, ts
        self.pathloss = PathLoss(cfg.pathloss, cfg.bitrate_bps, cfg.overhead_bytes)
        self.medium = Medium(cfg.medium, cfg.bitrate_bps, cfg.overhead_bytes, ts, n)
        self.schedule = FailureSchedule(cfg.failures, n)
        self._ns3: Ns3Radio | None = None
        self.scene: SceneBlockage | None = None
        """What blocks the radio (``terrain``): set by the driver that has the scene."""

    def reset(self) -> None:
        """Start a new episode: the ns-3 backend's simulation and the csma queues start again."""
        self._ns3 = None
        self.medium.reset()

    def _terrain_db(self, pos: np.ndarray, edges: EdgeList) -> np.ndarray:
        """(E,) dB of blocking loss per link from the scene, at the flight altitude."""
        from vgai_world.core.links.terrain import get_scene

        scene = self.scene if self.scene is not None else get_scene()
        if scene is None:
            raise ConfigError("link_model.terrain needs the scene: fly with --env mountain "
                              "(vgai eval, vgai world), or give the driver a SceneBlockage")
        xyz = np.column_stack([pos, np.full(len(pos), ALTITUDE)])
        freq = self.cfg.ns3.radio.frequency_hz if self.cfg.ns3.enabled else None
        return scene.extra_loss_db(xyz, edges.recv, edges.send, self.cfg.terrain, freq)

    def late(self, t: int) -> LateArrivals | None:
        """The frames an earlier step left IN_FLIGHT that reached their receivers by t (the ns-3
        backend only; call after ``fates_edges`` at t); None without ns-3."""
        return self._ns3.late(t) if self._ns3 is not None else None

    def acts(self, i: int, t: int) -> bool:
        """Whether the world applies agent i's action of step t."""
        return self.schedule.acts(i, t)

    def fates(self, positions: np.ndarray, t: int, seed: int, sizes: np.ndarray,
              reach: np.ndarray, sent: np.ndarray | None = None,
              passed: np.ndarray | None = None) -> LinkFates:
        """Fates at relay step t of the frames sent at t-1 (see the module docstring); the
        dense form of ``fates_edges`` (small N).

        positions (N, 2) at t; sizes (N,) payload bytes of j's frame; reach (N, N) bool graph at
        t; sent (N,) bool, who sent a frame at t-1 (None: everyone); passed (N, N) bool, links
        the existing ``--loss`` draw let through (``step_graph``'s second output; None: reach).
        """
        n = self.n
        if np.shape(reach) != (n, n):
            raise ValueError(f"fates: need reach ({n}, {n}); got {np.shape(reach)}")
        edges = EdgeList.from_dense(np.asarray(reach, dtype=bool))
        ok = None if passed is None else edges.lookup(np.asarray(passed, dtype=bool))
        return self.fates_edges(positions, t, seed, sizes, edges, sent, ok).dense()

    def fates_edges(self, positions: np.ndarray, t: int, seed: int, sizes: np.ndarray,
                    edges: EdgeList, sent: np.ndarray | None = None,
                    passed: np.ndarray | None = None) -> EdgeFates:
        """Fates at relay step t of the frames sent at t-1, per link of the graph ``edges``
        (an ``EdgeList`` of the graph at t): O(E) work and memory (see the module docstring).

        positions (N, 2) at t; sizes (N,) payload bytes of j's frame; sent (N,) bool, who sent a
        frame at t-1 (None: everyone); passed (E,) bool per edge, the links the existing
        ``--loss`` draw let through (``graph.delivered_mask``; None: all).
        """
        n = self.n
        pos = np.asarray(positions, dtype=np.float64)
        sizes = np.asarray(sizes, dtype=np.int64)
        e = len(edges)
        if pos.shape != (n, 2) or sizes.shape != (n,) or edges.n != n:
            raise ValueError(f"fates: need positions ({n}, 2), sizes ({n},), a graph on {n} "
                             f"agents; got {pos.shape}, {sizes.shape}, {edges.n}")
        sent = np.ones(n, dtype=bool) if sent is None else np.asarray(sent, dtype=bool)
        recv, send = edges.recv, edges.send
        link = np.ones(e, dtype=bool)
        ok = link.copy() if passed is None else np.asarray(passed, dtype=bool).copy()
        if ok.shape != (e,):
            raise ValueError(f"fates: passed of shape {ok.shape} for {e} edges")
        extra = self._terrain_db(pos, edges) if self.cfg.terrain.enabled else None
        if self.cfg.pathloss.enabled:
            in_range, pl_ok = self.pathloss.passes_edges(pos, t, seed, sizes, edges, extra)
            link, ok = in_range, ok & pl_ok
        tx = self.schedule.transmitting(t - 1, pos)
        rx = self.schedule.receiving(t - 1, pos)
        on_air = sent & tx
        status = np.full(e, LinkCode.NO_LINK, dtype=np.uint8)
        status[link] = LinkCode.DELIVERED
        rest = link & on_air[send] & rx[recv]  # still undecided after steps 1-3
        detail = None
        if self.cfg.ns3.enabled:
            if self._ns3 is None or t == 0:
                from vgai_world.core.links.ns3.backend import Ns3Radio  # imports ns-3

                self._ns3 = Ns3Radio(self.cfg.ns3, n, self.ts, seed, self.cfg.delay.max_steps)
            detail = self._ns3.step(t, pos, on_air, sizes, edges, extra)
            hit = rest & (detail.code == LinkCode.COLLIDED)
            status[hit] = LinkCode.COLLIDED
            rest &= ~hit
            ok &= detail.code != LinkCode.LOST
        late = None
        if self.cfg.medium.enabled:
            heard = edges if link.all() else edges.select(link)
            hit = np.zeros(e, dtype=bool)
            if self.medium.csma is not None:
                if t == 0:
                    self.medium.reset()
                late = np.ones(e, dtype=np.int64)
                expired = np.zeros(e, dtype=bool)
                hit[link], late[link], expired[link] = self.medium.csma_edges(
                    pos, t, seed, on_air, sizes, heard, self.cfg.delay.max_steps)
                ok &= ~expired  # its MAC dropped it: too late to send
            else:
                hit[link] = self.medium.collided_edges(pos, t, seed, on_air, sizes, heard)
            status[rest & hit] = LinkCode.COLLIDED
            rest &= ~hit
        status[rest & ~ok] = LinkCode.LOST
        rest &= ok
        delay = np.zeros(e, dtype=np.int64)
        if detail is not None:
            flying = rest & (detail.code == LinkCode.IN_FLIGHT)
            status[flying] = LinkCode.IN_FLIGHT
            delay[rest & ~flying] = 1
        else:
            delay[rest] = link_delays_of(self.cfg.delay, pos, t, seed, recv[rest], send[rest])
            if late is not None:  # csma: the steps the frame waited in its queue and backoff
                delay[rest] = np.minimum(delay[rest] + late[rest] - 1,
                                         max(self.cfg.delay.max_steps, 1))
            status[rest & (delay > 1)] = LinkCode.IN_FLIGHT
        # causes 1-3 last, so each overwrites the later ones: the first cause wins
        status[link & ~rx[recv]] = LinkCode.RECEIVER_DOWN
        status[link & ~sent[send]] = LinkCode.SILENT
        status[link & ~tx[send]] = LinkCode.SENDER_DOWN
        return EdgeFates(t, edges, status, delay, detail)


def link_fates(cfg: LinkModelConfig, positions: np.ndarray, t: int, seed: int,
               sizes: np.ndarray, reach: np.ndarray, sent: np.ndarray | None = None,
               passed: np.ndarray | None = None, *, ts: float) -> LinkFates:
    """``LinkModel(cfg, len(positions), ts).fates(...)`` in one call."""
    return LinkModel(cfg, len(positions), ts).fates(positions, t, seed, sizes, reach, sent,
                                                    passed)
