"""``LinkModelConfig`` (the ``link_model`` sections of every impairment and link backend, all off
by default) and ``LinkModel.fates_edges``: one ``LinkCode`` per link of the step's graph
(``EdgeFates``, O(E)), the one call the Radio makes per step; ``fates`` is its dense (N, N) form
for small N. The impairments and backends are registry entries (``impairments``), written to
``contract``; this module runs them.

``fates_edges(positions at t, t, seed, sizes, edges, sent, passed)`` decides, for the frames
senders sent at t-1 over each link of ``edges`` (an ``EdgeList``, the topology's graph; pairs off
it are NO_LINK), by running the enabled impairments stage by stage (``contract.STAGES``: budget,
reach, radios, contention, delay), in this order of causes (the first cause wins, as
``LinkCode`` lists):

1. NO_LINK: not in ``edges`` (the graph of ``FlockConfig.comm``), or beyond the path-loss
   cut-off (reach);
2. SENDER_DOWN / SILENT: j's radio is off at t-1 (radios: the failure schedule) / j sent
   nothing;
3. RECEIVER_DOWN: i's radio is off at t-1 (radios);
4. COLLIDED: shared-medium contention among the frames on the air (contention);
5. LOST: ``passed`` (the existing ``--loss`` draw) is False, or a loss draw failed (reach's
   path-loss PER, contention's MAC drops);
6. IN_FLIGHT if the link's delay d > 1 (delay, plus contention's queueing), else DELIVERED.

With a link backend on (``ns3``, ``ns3/``), it decides 4-6 instead of the medium, path loss and
delay models: COLLIDED, LOST, DELIVERED in one step, or IN_FLIGHT with the delay it gives later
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

from vgai_world.core.edges import EdgeList
from vgai_world.core.fields import ConfigError, check_field_types, known_fields
from vgai_world.core.links.codes import LinkCode
from vgai_world.core.links.contract import STAGE_WORDS, STAGES, FateStep
from vgai_world.core.links.delay import DelayConfig
from vgai_world.core.links.failures import FailureConfig
from vgai_world.core.links.impairments import BACKENDS, IMPAIRMENTS, sections
from vgai_world.core.links.medium import MediumConfig
from vgai_world.core.links.ns3.config import Ns3Config
from vgai_world.core.links.pathloss import PathLossConfig
from vgai_world.core.links.terrain import TerrainConfig

if TYPE_CHECKING:
    from vgai_world.core.links.contract import BackendFates, LateArrivals, LinkBackend
    from vgai_world.core.links.failures import FailureSchedule
    from vgai_world.core.links.medium import Medium
    from vgai_world.core.links.pathloss import PathLoss
    from vgai_world.core.links.terrain import SceneBlockage

_FIELD_SECTIONS = ("pathloss", "medium", "delay", "failures", "ns3", "terrain")
"""The built-in sections, typed fields of ``LinkModelConfig`` (a registered impairment's or
backend's section beyond them lives in ``LinkModelConfig.added``)."""
_ALWAYS_WRITTEN = ("pathloss", "medium", "delay", "failures")
"""Sections ``to_dict`` writes even while off: the ones configs had before any other, so those
configs stay byte-identical; every later section is written only while on."""


@dataclass
class LinkModelConfig:
    """The radio's link model (``FlockConfig.link_model``, ``--link-model``): its impairments'
    and backend's sections (``impairments.IMPAIRMENTS``, ``BACKENDS``), every one off by
    default (the paper's radio). Any registered section is an attribute (``cfg.NAME``)."""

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
    added: dict[str, Any] = field(default_factory=dict)
    """The sections of impairments and backends registered beyond the built-in ones, by name
    (``register_impairment``); a registered section not here is at its defaults (off)."""

    def __getattr__(self, name: str) -> Any:
        # a registered section beyond the fields: given (``added``) or at its defaults
        if not name.startswith("__"):
            added = self.__dict__.get("added") or {}
            if name in added:
                return added[name]
            cls = sections().get(name)
            if cls is not None:
                return cls()
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def section(self, name: str) -> Any:
        """The section of the impairment or backend ``name`` (KeyError: none registered)."""
        if name not in _FIELD_SECTIONS and name not in sections():
            raise KeyError(f"no link-model section {name!r}; known: {sorted(sections())}")
        return getattr(self, name)

    def __post_init__(self) -> None:
        check_field_types(self, "link_model.")
        if not (self.bitrate_bps > 0 and math.isfinite(self.bitrate_bps)):
            raise ConfigError(f"bitrate_bps={self.bitrate_bps!r}: must be a positive rate in "
                              "bit/s (2e6 for 2 Mbit/s)")
        if not isinstance(self.overhead_bytes, int) or self.overhead_bytes < 0:
            raise ConfigError(f"overhead_bytes={self.overhead_bytes!r}: use an integer >= 0")
        strays = sorted(set(self.added) - (set(sections()) - set(_FIELD_SECTIONS)))
        if strays:
            raise ConfigError(f"link_model.added {strays}: not the section of a registered "
                              "impairment or backend beyond the built-in ones")
        for name, cls in sections().items():
            if not isinstance(self.section(name), cls):
                raise ConfigError(f"{name}: expected a {cls.__name__}; build it with "
                                  f"LinkModelConfig.from_dict")
        for name, imp in IMPAIRMENTS.items():
            if imp.check is not None and self.section(name).enabled:
                imp.check(self.section(name), self)  # terrain: needs a link budget
        on = [name for name in BACKENDS if self.section(name).enabled]
        if len(on) > 1:
            raise ConfigError(f"link backends {', '.join(on)} are on: one radio at a time")
        for name in on:
            backend = BACKENDS[name]
            clash = [s for s, imp in IMPAIRMENTS.items()
                     if imp.stage in backend.replaces and self.section(s).enabled]
            if clash:
                words = [STAGE_WORDS[s] for s in STAGES if s in backend.replaces]
                what = ", ".join(words[:-1]) + " and " + words[-1] if len(words) > 1 else words[0]
                raise ConfigError(f"{name} is on with {', '.join(clash)}: {backend.label} "
                                  f"models {what} itself; turn those off (delay.max_steps and "
                                  "delay.inbox still apply)")

    @property
    def enabled(self) -> bool:
        """True if any section is on (else ``fates`` reproduces the current radio)."""
        return any(self.section(name).enabled for name in sections())

    @property
    def delays(self) -> bool:
        """True if frames may take more than one step (delays on, or queues: a backend's,
        csma's)."""
        return (any(imp.delays(self.section(name)) for name, imp in IMPAIRMENTS.items()
                    if imp.delays is not None)
                or any(self.section(name).enabled for name in BACKENDS))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict: the scalars, then each section (``_ALWAYS_WRITTEN`` always, every
        other one only while on), by its own ``to_dict`` where it has one."""
        out = dataclasses.asdict(self)
        del out["added"]
        for name in sections():
            sec = self.section(name)
            if name not in _ALWAYS_WRITTEN and not sec.enabled:
                out.pop(name, None)
            else:
                out[name] = sec.to_dict() if hasattr(sec, "to_dict") else dataclasses.asdict(sec)
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> LinkModelConfig:
        """Build from a (JSON) dict, rejecting unknown keys at every level."""
        secs = sections()
        known = {f.name for f in dataclasses.fields(cls)} - {"added"} | set(secs)
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f"unknown link model keys {unknown}; known keys are "
                              f"{sorted(known)}")
        data, added = dict(data), {}
        for name, sec in secs.items():
            if isinstance(data.get(name), dict):
                data[name] = (sec.from_dict(data[name]) if hasattr(sec, "from_dict") else
                              sec(**known_fields(sec, data[name], f"link model {name}")))
            if name in data and name not in _FIELD_SECTIONS:
                added[name] = data.pop(name)
        return cls(**data, added=added)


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
    radio: BackendFates | None = field(default=None, repr=False)
    """The link backend's per-link detail when one decided (ns-3's ``Ns3Fates``: drop
    reason, rx power, SNR)."""

    @property
    def through(self) -> np.ndarray:
        """(E,) bool: DELIVERED or IN_FLIGHT (reaches the receiver at (t-1) + delay)."""
        return (self.status == LinkCode.DELIVERED) | (self.status == LinkCode.IN_FLIGHT)

    def dense(self) -> LinkFates:
        """The (N, N) ``LinkFates`` (small N)."""
        return LinkFates(self.t, self.edges.scatter(self.status, LinkCode.NO_LINK, np.uint8),
                         self.edges.scatter(self.delay, 0, np.int64))


class LinkModel:
    """The configured link model for a team of ``n`` with step ``ts`` seconds: every registered
    impairment's model (built also while off: the failure schedule answers ``acts``), and the
    link backend once a step needs it."""

    def __init__(self, cfg: LinkModelConfig, n: int, ts: float) -> None:
        self.cfg, self.n, self.ts = cfg, n, ts
        self.models: dict[str, Any] = {name: imp.model(cfg.section(name), cfg, n, ts)
                                       for name, imp in IMPAIRMENTS.items()}
        """Each impairment's model by section name (``Impairment.build``)."""
        self._stages = {stage: [(imp.apply, self.models[name])
                                for name, imp in IMPAIRMENTS.items()
                                if imp.stage == stage and cfg.section(name).enabled]
                        for stage in STAGES}
        self._backend_of = next((b for name, b in BACKENDS.items() if cfg.section(name).enabled),
                                None)
        self._backend: LinkBackend | None = None

    @property
    def pathloss(self) -> PathLoss:
        return self.models["pathloss"]

    @property
    def medium(self) -> Medium:
        return self.models["medium"]

    @property
    def schedule(self) -> FailureSchedule:
        """The failure schedule (who sends, hears and acts when)."""
        return self.models["failures"]

    @property
    def scene(self) -> SceneBlockage | None:
        """What blocks the radio (``terrain``): set by the driver that has the scene; None:
        the process's (``terrain.get_scene``)."""
        return self.models["terrain"].scene

    @scene.setter
    def scene(self, scene: SceneBlockage | None) -> None:
        self.models["terrain"].scene = scene

    def reset(self) -> None:
        """Start a new episode: the backend's simulation and every model with a ``reset`` (the
        csma queues) start again."""
        self._backend = None
        for model in self.models.values():
            if callable(getattr(model, "reset", None)):
                model.reset()

    def late(self, t: int) -> LateArrivals | None:
        """The frames an earlier step left IN_FLIGHT that reached their receivers by t (a link
        backend only; call after ``fates_edges`` at t); None without one."""
        return self._backend.late(t) if self._backend is not None else None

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
        ok = np.ones(e, dtype=bool) if passed is None else np.asarray(passed, dtype=bool).copy()
        if ok.shape != (e,):
            raise ValueError(f"fates: passed of shape {ok.shape} for {e} edges")
        step = FateStep(pos, t, seed, sizes, edges, sent, ok, self.cfg.delay.max_steps)
        for stage in ("budget", "reach", "radios"):
            self._run(stage, step)
        link, tx, rx = step.link, step.tx, step.rx
        step.on_air = sent & tx
        status = np.full(e, LinkCode.NO_LINK, dtype=np.uint8)
        status[link] = LinkCode.DELIVERED
        step.rest = link & step.on_air[send] & rx[recv]  # still undecided after causes 1-3
        detail = None
        if self._backend_of is not None:  # it decides its stages: their impairments are off
            if self._backend is None or t == 0:
                self._backend = self._backend_of.build(self.cfg.section(self._backend_of.name),
                                                       n, self.ts, seed, step.max_steps)
            detail = self._backend.step(t, pos, step.on_air, sizes, edges, step.extra_db)
            step.collided |= detail.code == LinkCode.COLLIDED
            step.ok &= detail.code != LinkCode.LOST
        self._run("contention", step)
        rest = step.rest
        status[rest & step.collided] = LinkCode.COLLIDED
        rest &= ~step.collided
        status[rest & ~step.ok] = LinkCode.LOST
        rest &= step.ok
        if detail is not None:
            flying = rest & (detail.code == LinkCode.IN_FLIGHT)
            status[flying] = LinkCode.IN_FLIGHT
            step.delay[rest & ~flying] = 1
        else:
            step.delay[rest] = 1
            self._run("delay", step)
            if step.queued is not None:  # the steps the frame waited in its queue and backoff
                step.delay[rest] = np.minimum(step.delay[rest] + step.queued[rest] - 1,
                                              max(step.max_steps, 1))
            status[rest & (step.delay > 1)] = LinkCode.IN_FLIGHT
        # causes 1-3 last, so each overwrites the later ones: the first cause wins
        status[link & ~rx[recv]] = LinkCode.RECEIVER_DOWN
        status[link & ~sent[send]] = LinkCode.SILENT
        status[link & ~tx[send]] = LinkCode.SENDER_DOWN
        return EdgeFates(t, edges, status, step.delay, detail)

    def _run(self, stage: str, step: FateStep) -> None:
        """The enabled impairments of ``stage``, in the order they were registered."""
        for apply, model in self._stages[stage]:
            apply(model, step)


def link_fates(cfg: LinkModelConfig, positions: np.ndarray, t: int, seed: int,
               sizes: np.ndarray, reach: np.ndarray, sent: np.ndarray | None = None,
               passed: np.ndarray | None = None, *, ts: float) -> LinkFates:
    """``LinkModel(cfg, len(positions), ts).fates(...)`` in one call."""
    return LinkModel(cfg, len(positions), ts).fates(positions, t, seed, sizes, reach, sent,
                                                    passed)
