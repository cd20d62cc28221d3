"""Configuration of the distributed runtime (world, radio, agent hosts): one validated dataclass."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from vgai_world.core.config import ConfigError, FlockConfig, known_fields
from vgai_world.core.topology import topology
from vgai_world.runtime.protocol import ProtocolError, check_run

FALLBACKS = ("zero", "hold")


@dataclass
class RuntimeConfig:
    """How the world runs the lockstep protocol; the flocking problem itself is FlockConfig."""

    run: str = "vgai"
    """Run id: the key prefix vgai/@v1/<run>/, so runs on the same router never meet."""
    deadline: float = 5.0
    """Seconds the world waits each step for every live agent's action and outbox."""
    fallback: str = "zero"
    """Action of an agent that missed its deadline or is gone: 'zero' (no acceleration) or
    'hold' (its last applied action)."""
    wait_timeout: float = 60.0
    """Seconds the world waits at start for the next agent's liveliness token: once the first
    agent is up (see start_timeout) it gives up when this long passes without a new one
    appearing, so a slow but steady start of many agents is not held against the swarm."""
    start_timeout: float = 0.0
    """Seconds the world waits at start for the first agent (0: wait_timeout). Raise it where
    agents take long to appear, e.g. containers that are still being created."""
    id_lease: float = 60.0
    """Seconds an agent id claimed with ``vgai agent --id auto`` (runs without access control)
    waits for its agent's liveliness token; then the id is free again for another claimant
    (``id_claim``: a claimant that never comes no longer locks the run out)."""
    budget_bytes: int = 0
    """Per-agent receive budget of the radio in payload bytes per step (0: unlimited, the
    paper)."""
    images: bool = False
    """Serve each agent its camera strip in the observation (vision controllers)."""
    publish_records: bool = True
    """Publish world/state and world/links every step (for recorders and monitors)."""
    wait_recorder: bool = False
    """Also wait (up to wait_timeout) for a recorder's liveliness token vgai/@v1/<run>/recorder/
    alive before step 0, so nothing goes unrecorded when start order is not controlled; and,
    after the end message, for that token to go (the recorder has finished its file), so the
    world exits last of the run's work (docker compose --exit-code-from world stops the rest)."""
    realtime: bool = False
    """Step on a wall clock (one step every ts * time_scale seconds) instead of waiting for
    every agent: an action not in by the tick gets the fallback and its lateness is recorded
    (docs/RUNTIME.md, "Real-time mode"). Off: the lockstep protocol."""
    time_scale: float = 1.0
    """Real-time mode: wall seconds per simulated second (1: real time, T_s = 10 ms per step;
    2: half speed, for slow machines)."""
    ros2: bool = False
    """Also publish the swarm as ROS 2 topics over Zenoh the way rmw_zenoh does (poses, /tf,
    camera images when rendered; docs/ROS2.md), so ROS 2 tools with rmw_zenoh_cpp see it."""
    ros2_domain: int = 0
    """ROS_DOMAIN_ID of those topics (0..232; the first part of their Zenoh keys)."""
    plausibility: float = 0.0
    """Tolerance of the world's plausibility check of state messages (controllers local,
    dagnn, grnn; 0: off): an outbox whose claimed r, v or u is off the sender's true state by
    more than this (m, m/s, command units), or that carries no state, is dropped before any
    receiver sees it, counted dropped_implausible (docs/RUNTIME.md, "Trust model")."""

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        try:
            check_run(self.run)
        except ProtocolError as e:
            raise ConfigError(f"run={self.run!r}: {e}; e.g. --run swarm_01") from None
        if not (self.deadline > 0 and math.isfinite(self.deadline)):
            raise ConfigError(f"deadline={self.deadline!r}: give a positive number of seconds")
        if self.fallback not in FALLBACKS:
            raise ConfigError(f"fallback={self.fallback!r}: use one of {FALLBACKS}")
        if not (self.wait_timeout > 0 and math.isfinite(self.wait_timeout)):
            raise ConfigError(f"wait_timeout={self.wait_timeout!r}: give a positive number of "
                              f"seconds, e.g. --wait-timeout 60")
        if not (self.start_timeout >= 0 and math.isfinite(self.start_timeout)):
            raise ConfigError(f"start_timeout={self.start_timeout!r}: give 0 (= wait_timeout) or "
                              f"a positive number of seconds, e.g. --start-timeout 600")
        if not (self.id_lease > 0 and math.isfinite(self.id_lease)):
            raise ConfigError(f"id_lease={self.id_lease!r}: give a positive number of "
                              f"seconds, e.g. --id-lease 60")
        if not (self.time_scale > 0 and math.isfinite(self.time_scale)):
            raise ConfigError(f"time_scale={self.time_scale!r}: give a positive factor, e.g. "
                              "--time-scale 1 (real time) or 5 (five times slower)")
        if (not isinstance(self.ros2_domain, int) or isinstance(self.ros2_domain, bool)
                or not 0 <= self.ros2_domain <= 232):
            raise ConfigError(f"ros2_domain={self.ros2_domain!r}: use a ROS_DOMAIN_ID in "
                              f"0..232, e.g. --ros2-domain 0")
        if not (self.plausibility >= 0 and math.isfinite(self.plausibility)):
            raise ConfigError(f"plausibility={self.plausibility!r}: give 0 (off) or a "
                              f"tolerance in metres and m/s, e.g. --plausibility 0.1")
        if not isinstance(self.budget_bytes, int) or self.budget_bytes < 0:
            raise ConfigError(f"budget_bytes={self.budget_bytes!r}: use 0 (unlimited) or a "
                              f"positive byte count, e.g. --budget-bytes 480")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RuntimeConfig:
        return cls(**known_fields(cls, data, "runtime config"))


def expected_degree(cfg: FlockConfig, margin: float = 2.0) -> float:
    """Links per agent to plan memory for, as the topology plans it (``Topology.degree``): K
    (2K for a 'union' KNN), or for the disk the initial disc's density times pi R^2, times
    ``margin`` (a converging flock contracts); N - 1 for a topology that does not say."""
    return topology(cfg.comm).expected_degree(cfg, margin)


def run_bytes(cfg: FlockConfig) -> int:
    """Bytes the world holds for a run of ``cfg``: per step the states (r, v, u: 48 bytes per
    agent) and the link record (``Episode.links`` with codes and ``Episode.received``: 17 bytes
    per link), plus one step's per-link work arrays (~200 bytes per link: graph keys, fates,
    delays, message folds). All O(N + E); nothing is (N, N) any more."""
    n, steps = cfg.n, cfg.steps
    links = n * expected_degree(cfg)
    return int(steps * (48 * n + 17 * links) + 200 * links + 48 * n)


def check_run_size(cfg: FlockConfig, fraction: float = 0.5) -> None:
    """ConfigError if the run's per-step records need more than ``fraction`` of this machine's
    RAM (the world would swap or be killed by the OOM killer hours into the run)."""
    import os

    try:
        ram = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError):  # not a POSIX system: no bound rather than a wrong one
        return
    need = run_bytes(cfg)
    if need > fraction * ram:
        n_max = cfg.n
        while n_max > 2 and run_bytes(cfg.replace(n=n_max)) > fraction * ram:
            n_max = int(n_max * 0.8)
        raise ConfigError(f"--n {cfg.n} with --steps {cfg.steps} needs ~{need / 2**30:.1f} GiB of "
                          f"per-step states and link records, more than "
                          f"{'half' if fraction == 0.5 else f'{fraction:.0%}'} of this "
                          f"machine's {ram / 2**30:.1f} GiB; use --n {n_max} or fewer, or fewer "
                          f"--steps")
