"""The radio's impairments and link backends, one registry entry each: where a new one is added.

An impairment (``Impairment``) is one section of ``link_model`` (the config key and the
``--link-model`` flag keep their name: a user contract) with its config dataclass (an
``enabled`` flag, off by default), the model it builds for a team, and the stage of a step's
fates it acts in (``contract.STAGES``); ``LinkModel.fates_edges`` runs the enabled ones stage by
stage, in the order they were registered within a stage. A link backend (``Backend``) is a
section whose simulator decides whole stages itself (``contract.LinkBackend``).

``register_impairment`` / ``register_backend`` add one (tests/world/test_impairments.py and
tests/world/test_backends.py each register a toy one from a module of its own);
``LinkModelConfig`` then takes its section (``link_model.NAME``) and ``LinkModel`` runs it. The
built-in five and ns-3 are registered below, each an adapter from its module's model to the
stage contract.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from vgai_world.core.constants import ALTITUDE
from vgai_world.core.fields import ConfigError
from vgai_world.core.links.contract import STAGES, FateStep, LinkBackend
from vgai_world.core.links.delay import DelayConfig, link_delays_of
from vgai_world.core.links.failures import FailureConfig, FailureSchedule
from vgai_world.core.links.medium import Medium, MediumConfig
from vgai_world.core.links.ns3.config import Ns3Config
from vgai_world.core.links.pathloss import PathLoss, PathLossConfig
from vgai_world.core.links.terrain import TerrainConfig


@dataclass(frozen=True)
class Impairment:
    """One impairment: its ``link_model`` section and what it does in a step's fates."""

    name: str
    """Its section's key in ``link_model`` (``link_model.NAME.enabled=true``)."""
    config: type
    """The section's dataclass: an ``enabled`` attribute (False by default: off), built from
    a JSON dict by its ``from_dict`` if it has one, else by its keyword arguments."""
    stage: str
    """The stage it acts in, one of ``contract.STAGES``."""
    apply: Callable[[Any, FateStep], None]
    """(its model, the step) -> None: narrows the ``FateStep`` fields its stage owns."""
    doc: str
    """One line for docs and help."""
    build: Callable[[Any, Any, int, float], Any] | None = None
    """(its section, the whole ``LinkModelConfig``, n, T_s) -> its model for a team, built once
    per ``LinkModel`` (also while off); None: the section itself is the model."""
    check: Callable[[Any, Any], None] | None = None
    """(its section, the ``LinkModelConfig``) -> None, raising ``ConfigError`` for a
    combination of sections it cannot run in (run while it is on)."""
    delays: Callable[[Any], bool] | None = None
    """Its section -> True if frames may take more than one step (a delay line is needed)."""

    def __post_init__(self) -> None:
        if self.stage not in STAGES:
            raise ValueError(f"impairment {self.name!r}: stage={self.stage!r}, use one of "
                             f"{STAGES}")

    def model(self, section: Any, cfg: Any, n: int, ts: float) -> Any:
        """Its model for a team of ``n`` with step ``ts``."""
        return section if self.build is None else self.build(section, cfg, n, ts)


@dataclass(frozen=True)
class Backend:
    """One link backend: a ``link_model`` section whose simulator decides whole stages."""

    name: str
    config: type
    """The section's dataclass (``enabled``, off by default; ``from_dict`` if it has one)."""
    build: Callable[[Any, int, float, int, int], LinkBackend]
    """(its section, n, T_s, run seed, ``delay.max_steps``) -> a ``LinkBackend`` for one
    episode (``contract.LinkBackend``: how it is seeded and stepped)."""
    doc: str
    label: str
    """Its name in messages (e.g. 'ns-3')."""
    replaces: tuple[str, ...] = ("reach", "contention", "delay")
    """The stages it decides itself: their impairments must be off while it is on. Always
    'delay': ``LinkModel.fates_edges`` runs no delay stage while a backend is on (its frames
    arrive at t, or IN_FLIGHT later through ``LinkBackend.late``)."""
    shorthand: str | None = None
    """The field of its section that ``--link-model NAME:VALUE`` sets (and turns it on), as
    'ns3:lrwpan' sets ``ns3.profile``; None: no shorthand."""

    def __post_init__(self) -> None:
        if not set(self.replaces) <= set(STAGES):
            raise ValueError(f"backend {self.name!r}: replaces={self.replaces!r}, use stages of "
                             f"{STAGES}")
        if "delay" not in self.replaces:
            raise ValueError(f"backend {self.name!r}: replaces={self.replaces!r} must replace "
                             "'delay' (a backend decides when its frames arrive)")


IMPAIRMENTS: dict[str, Impairment] = {}
"""Every impairment by section name, in the order they were registered."""
BACKENDS: dict[str, Backend] = {}
"""Every link backend by section name."""


def register_impairment(impairment: Impairment) -> Impairment:
    """Add (or replace) an impairment; ``link_model.NAME`` is then a section."""
    return _register(IMPAIRMENTS, impairment, BACKENDS, "a link backend's")


def unregister_impairment(name: str) -> None:
    """Remove an impairment (a test's toy one)."""
    IMPAIRMENTS.pop(name, None)


def register_backend(backend: Backend) -> Backend:
    """Add (or replace) a link backend; ``link_model.NAME`` is then a section."""
    return _register(BACKENDS, backend, IMPAIRMENTS, "an impairment's")


def unregister_backend(name: str) -> None:
    """Remove a link backend (a test's toy one)."""
    BACKENDS.pop(name, None)


def _register(table: dict[str, Any], part: Any, other: dict[str, Any], whose: str) -> Any:
    """Put ``part`` in ``table`` under its name, unless the ``other`` registry holds it: one
    ``link_model`` section per name."""
    if part.name in other:
        raise ValueError(f"{part.name!r} is {whose} section")
    table[part.name] = part
    return part


def sections() -> dict[str, type]:
    """Every ``link_model`` section's config class by name: impairments, then backends."""
    return {**{k: v.config for k, v in IMPAIRMENTS.items()},
            **{k: v.config for k, v in BACKENDS.items()}}


# ------------------------------------------------------------------- the built-in impairments

class _Terrain:
    """The terrain's model: its section, the frequency it diffracts at and the scene."""

    def __init__(self, cfg: TerrainConfig, frequency_hz: float | None) -> None:
        self.cfg, self.frequency_hz = cfg, frequency_hz
        self.scene: Any = None
        """What blocks the radio (a ``SceneBlockage``): set by the driver that has the scene;
        None: the process's (``terrain.get_scene``)."""


def _terrain_model(sec: TerrainConfig, cfg: Any, n: int, ts: float) -> _Terrain:
    # under ns-3 the knife edge diffracts at the profile's frequency, else at terrain's own
    return _Terrain(sec, cfg.ns3.radio.frequency_hz if cfg.ns3.enabled else None)


def _terrain(m: _Terrain, step: FateStep) -> None:
    from vgai_world.core.links.terrain import get_scene

    scene = m.scene if m.scene is not None else get_scene()
    if scene is None:
        raise ConfigError("link_model.terrain needs the scene: fly with --env mountain "
                          "(vgai eval, vgai world), or give the driver a SceneBlockage")
    xyz = np.column_stack([step.pos, np.full(len(step.pos), ALTITUDE)])
    db = scene.extra_loss_db(xyz, step.edges.recv, step.edges.send, m.cfg, m.frequency_hz)
    step.extra_db = db if step.extra_db is None else step.extra_db + db


def _terrain_check(sec: TerrainConfig, cfg: Any) -> None:
    if not (cfg.pathloss.enabled or cfg.ns3.enabled):
        raise ConfigError("terrain is on without a link budget: turn on pathloss or ns3, "
                          "whose received power the blocking loss lowers")


def _pathloss(m: PathLoss, step: FateStep) -> None:
    in_range, passed = m.passes_edges(step.pos, step.t, step.seed, step.sizes, step.edges,
                                      step.extra_db)
    step.link = step.link & in_range
    step.ok &= passed


def _failures(m: FailureSchedule, step: FateStep) -> None:
    step.tx = step.tx & m.transmitting(step.t - 1, step.pos)
    step.rx = step.rx & m.receiving(step.t - 1, step.pos)


def _medium(m: Medium, step: FateStep) -> None:
    link, e = step.link, len(step.edges)
    heard = step.edges if link.all() else step.edges.select(link)
    hit = np.zeros(e, dtype=bool)
    if m.csma is not None:
        if step.t == 0:
            m.reset()
        late = np.ones(e, dtype=np.int64)
        expired = np.zeros(e, dtype=bool)
        hit[link], late[link], expired[link] = m.csma_edges(
            step.pos, step.t, step.seed, step.on_air, step.sizes, heard, step.max_steps)
        step.ok &= ~expired  # its MAC dropped it: too late to send
        step.queued = late if step.queued is None else step.queued + late - 1
    else:
        hit[link] = m.collided_edges(step.pos, step.t, step.seed, step.on_air, step.sizes, heard)
    step.collided |= hit


def _delay(cfg: DelayConfig, step: FateStep) -> None:
    r = step.rest
    step.delay[r] = link_delays_of(cfg, step.pos, step.t, step.seed, step.edges.recv[r],
                                   step.edges.send[r])


def _ns3(sec: Ns3Config, n: int, ts: float, seed: int, max_steps: int) -> LinkBackend:
    from vgai_world.core.links.ns3.backend import Ns3Radio  # imports ns-3

    return Ns3Radio(sec, n, ts, seed, max_steps)


# Registered in the order configs list their sections (the order of messages that name them).
register_impairment(Impairment(
    "pathloss", PathLossConfig, "reach", _pathloss,
    "log-distance path loss, log-normal shadowing, SNR -> BER -> PER (pathloss.py)",
    build=lambda sec, cfg, n, ts: PathLoss(sec, cfg.bitrate_bps, cfg.overhead_bytes)))
register_impairment(Impairment(
    "medium", MediumConfig, "contention", _medium,
    "slotted ALOHA or carrier sense among the frames on the air (medium.py, csma.py)",
    build=lambda sec, cfg, n, ts: Medium(sec, cfg.bitrate_bps, cfg.overhead_bytes, ts, n),
    delays=lambda sec: sec.enabled and sec.mac == "csma"))
register_impairment(Impairment(
    "delay", DelayConfig, "delay", _delay, "per-link integer delays with jitter (delay.py)",
    delays=lambda sec: sec.enabled))
register_impairment(Impairment(
    "failures", FailureConfig, "radios", _failures,
    "dropouts and radio-silence windows (failures.py)",
    build=lambda sec, cfg, n, ts: FailureSchedule(sec, n)))
register_impairment(Impairment(
    "terrain", TerrainConfig, "budget", _terrain,
    "the scene blocks links: a knife-edge diffraction loss (terrain.py)",
    build=_terrain_model, check=_terrain_check))
register_backend(Backend("ns3", Ns3Config, _ns3,
                         "802.11 or 802.15.4 simulated by ns-3 (ns3/)", "ns-3",
                         shorthand="profile"))

__all__ = ["BACKENDS", "IMPAIRMENTS", "Backend", "Impairment", "register_backend",
           "register_impairment", "sections", "unregister_backend", "unregister_impairment"]
