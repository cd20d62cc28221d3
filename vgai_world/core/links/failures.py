"""The failure schedule of a run: agent dropouts and radio-silence windows, fixed in the config.

Windows are half-open step ranges [start, stop); ``stop=None`` means forever. Step semantics:
``transmits(j, t)`` is whether j's outbox of step t goes on the air (the Radio relays it at
t+1), ``receives(i, t)`` whether i's radio can hear frames sent at t, ``acts(i, t)`` whether the
world applies i's action of step t (else the fallback, as for a late agent). A schedule is
deterministic: nothing here is random, so every driver sees the same failures.

- ``Dropout``: the listed agents stop transmitting, receiving and/or acting (each a flag).
- ``Silence``: every radio selected is off (no transmit, no receive): all agents, a set of
  agents, and/or those inside a disc ``region`` (x, y, radius) in metres at the relay's
  positions, e.g. a jammer or a building's radio shadow.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from vgai_world.core.fields import ConfigError, check_field_types, known_fields


def _window_check(label: str, start: int, stop: int | None) -> None:
    if not isinstance(start, int) or start < 0:
        raise ConfigError(f"{label}.start={start!r}: use the first affected step, an int >= 0")
    if stop is not None and (not isinstance(stop, int) or stop <= start):
        raise ConfigError(f"{label}.stop={stop!r}: use a step after start={start} (exclusive), "
                          "or None for forever")


def _active(start: int, stop: int | None, t: int) -> bool:
    return start <= t and (stop is None or t < stop)


@dataclass(frozen=True)
class Dropout:
    """Agents that fail at step ``start`` (until ``stop``, exclusive, or forever)."""

    agents: tuple[int, ...]
    """Agent ids that drop out."""
    start: int
    """First step affected."""
    stop: int | None = None
    """First step no longer affected; None: they never come back."""
    transmit: bool = True
    """They stop transmitting (neighbours see ``SENDER_DOWN``)."""
    receive: bool = True
    """They stop receiving (their links show ``RECEIVER_DOWN``)."""
    act: bool = True
    """They stop acting: the world applies the fallback action (``acts`` is False)."""

    def __post_init__(self) -> None:
        check_field_types(self, "dropout.")
        object.__setattr__(self, "agents", tuple(int(a) for a in self.agents))
        if not self.agents or min(self.agents) < 0:
            raise ConfigError(f"dropout.agents={self.agents!r}: list one or more agent ids >= 0")
        _window_check("dropout", self.start, self.stop)


@dataclass(frozen=True)
class Silence:
    """Radios off during [start, stop): all of them, an agent set and/or a region."""

    start: int
    """First step affected."""
    stop: int | None = None
    """First step no longer affected; None: forever."""
    agents: tuple[int, ...] | None = None
    """Only these agents (None: any agent)."""
    region: tuple[float, float, float] | None = None
    """Only agents inside the disc (x, y, radius) in metres (None: anywhere)."""

    def __post_init__(self) -> None:
        check_field_types(self, "silence.")
        if self.agents is not None:
            object.__setattr__(self, "agents", tuple(int(a) for a in self.agents))
            if min(self.agents, default=0) < 0:
                raise ConfigError(f"silence.agents={self.agents!r}: agent ids are >= 0")
        if self.region is not None:
            region = tuple(float(v) for v in self.region)
            if len(region) != 3 or not region[2] > 0:
                raise ConfigError(f"silence.region={self.region!r}: use (x, y, radius) in "
                                  "metres with a positive radius")
            object.__setattr__(self, "region", region)
        _window_check("silence", self.start, self.stop)


@dataclass
class FailureConfig:
    """The run's failure schedule; empty (no failures) by default."""

    dropouts: tuple[Dropout, ...] = ()
    """Agent dropouts."""
    silences: tuple[Silence, ...] = ()
    """Radio-silence windows."""

    def __post_init__(self) -> None:
        self.dropouts = tuple(d if isinstance(d, Dropout) else Dropout(**known_fields(
            Dropout, d, "failures.dropouts[]")) for d in self.dropouts)
        self.silences = tuple(s if isinstance(s, Silence) else Silence(**known_fields(
            Silence, s, "failures.silences[]")) for s in self.silences)

    @property
    def enabled(self) -> bool:
        return bool(self.dropouts or self.silences)

    def to_dict(self) -> dict[str, Any]:
        return {"dropouts": [dataclasses.asdict(d) for d in self.dropouts],
                "silences": [dataclasses.asdict(s) for s in self.silences]}


class FailureSchedule:
    """Vectorized and per-agent queries of a ``FailureConfig`` for a team of ``n``."""

    def __init__(self, cfg: FailureConfig, n: int) -> None:
        for d in cfg.dropouts:
            if max(d.agents) >= n:
                raise ConfigError(f"dropout.agents={d.agents}: ids must be below n={n}")
        for s in cfg.silences:
            if s.agents is not None and max(s.agents, default=0) >= n:
                raise ConfigError(f"silence.agents={s.agents}: ids must be below n={n}")
        self.cfg, self.n = cfg, n

    @property
    def needs_positions(self) -> bool:
        """True if some silence has a region, so radio queries need positions."""
        return any(s.region is not None for s in self.cfg.silences)

    def _silenced(self, t: int, positions: np.ndarray | None) -> np.ndarray:
        off = np.zeros(self.n, dtype=bool)
        for s in self.cfg.silences:
            if not _active(s.start, s.stop, t):
                continue
            sel = np.ones(self.n, dtype=bool)
            if s.agents is not None:
                sel[:] = False
                sel[list(s.agents)] = True
            if s.region is not None:
                if positions is None:
                    raise ValueError("a silence window has a region: pass positions")
                x, y, r = s.region
                pos = np.asarray(positions, dtype=np.float64)
                sel &= np.hypot(pos[:, 0] - x, pos[:, 1] - y) <= r
            off |= sel
        return off

    def _dropped(self, t: int, flag: str) -> np.ndarray:
        off = np.zeros(self.n, dtype=bool)
        for d in self.cfg.dropouts:
            if getattr(d, flag) and _active(d.start, d.stop, t):
                off[list(d.agents)] = True
        return off

    def transmitting(self, t: int, positions: np.ndarray | None = None) -> np.ndarray:
        """(n,) bool: whose outbox of step t goes on the air."""
        return ~(self._dropped(t, "transmit") | self._silenced(t, positions))

    def receiving(self, t: int, positions: np.ndarray | None = None) -> np.ndarray:
        """(n,) bool: whose radio hears frames sent at step t."""
        return ~(self._dropped(t, "receive") | self._silenced(t, positions))

    def acting(self, t: int) -> np.ndarray:
        """(n,) bool: whose action of step t the world applies."""
        return ~self._dropped(t, "act")

    def transmits(self, i: int, t: int, positions: np.ndarray | None = None) -> bool:
        return bool(self.transmitting(t, positions)[i])

    def receives(self, i: int, t: int, positions: np.ndarray | None = None) -> bool:
        return bool(self.receiving(t, positions)[i])

    def acts(self, i: int, t: int) -> bool:
        return bool(self.acting(t)[i])
