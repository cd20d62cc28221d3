"""The same radio sweeps through ns-3 and through the built-in link models, and the built-in
parameters fitted to ns-3 (``vgai radio compare``; issue 31, part 2).

Three sweeps, each run through the Radio exactly as a swarm uses it (``Radio.relay`` once per
step, every drone sending one ``PAYLOAD_BYTES`` frame per step, late arrivals counted):

- ``distance``: a pair at distance d; delivery ratio per d;
- ``load``: k senders on a disc of ``LOAD_RADIUS_M`` (all in range of each other); delivery
  ratio and mean delay (steps) per k;
- ``flight``: a 50-drone flock's recorded positions (the position-based controller's rollout);
  delivery ratio per link (pairs that had a link, i.e. in the flock's disk graph).

A frame counts as delivered when it reaches its receiver within ``delay.max_steps`` steps (the
Radio's late-arrival path); the last ``max_steps + 1`` steps' frames are not counted, so every
counted frame had its chance.

Calibration (``fit``): the built-in model for a profile is log-distance path loss with the
profile's transmit power, frequency (Friis at 1 m), rate and bandwidth, plus the shared medium.
Its free parameters are fitted to ns-3 by grid search on the built-in's closed forms: the
receiver's implementation loss and the shadowing std to the distance sweep (expected delivery
``1 - PathLoss.mean_per``), the medium's slot count to the load sweep (slotted ALOHA's
``(1 - 1/S)^(k-1)``). Then the fitted model runs through the same sweeps and the RMSE of the
delivery ratio is what is reported.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from vgai_world.core.links.model import LinkModelConfig
from vgai_world.core.links.ns3.config import (
    LRWPAN_MAC_OVERHEAD,
    Ns3Config,
    friis_loss_db,
)
from vgai_world.core.links.pathloss import PathLoss
from vgai_world.core.topology import DISK

log = logging.getLogger(__name__)

PAYLOAD_BYTES = 48
"""Each frame's payload: F = 12 float32 features (or the 12-number state), what a flock sends."""
LOAD_RADIUS_M = 5.0
"""The load sweep's senders sit on this disc: everyone hears everyone at every profile."""
DISTANCES_M = tuple(float(d) for d in np.round(np.geomspace(5.0, 5000.0, 28), 1))
LOADS = (2, 5, 10, 20, 35, 50, 75, 100)
PROFILE_RADIO = {
    # rate, bandwidth, MAC + PHY bytes around the payload + vgai's header, noise figure
    "wifi": {"bitrate_bps": 12e6, "bandwidth_hz": 20e6, "overhead_bytes": 36 + 22,
             "noise_figure_db": 7.0, "sense_dbm": -82.0},
    "lrwpan": {"bitrate_bps": 250e3, "bandwidth_hz": 2e6,
               "overhead_bytes": LRWPAN_MAC_OVERHEAD + 6 + 22, "noise_figure_db": 7.0,
               "sense_dbm": -96.6},
}
"""What the built-in model takes from each ns-3 profile before fitting: 802.11's 36 bytes are
the MAC header, FCS and LLC/SNAP, 802.15.4's 6 the PHY's preamble, SFD and length; 22 is vgai's
envelope (``Ns3Config.header_bytes``); 7 dB is ns-3's default receiver noise figure.
``sense_dbm``: the power above which ns-3's PHY senses the channel busy (802.11's CCA
sensitivity, -82 dBm; 802.15.4's energy detection at its sensitivity + 10 dB), which sets the
built-in medium's interference range: every sender within it contends, as on ns-3's one
channel, not only the graph's neighbours."""
PROFILE_CSMA = {
    "wifi": {"slot_s": 9e-6, "difs_s": 34e-6, "cw": 16, "preamble_s": 20e-6},
    "lrwpan": {"slot_s": 320e-6, "difs_s": 320e-6, "cw": 8, "preamble_s": 0.0},
}
"""The built-in csma medium's MAC timing per profile (``medium.mac = "csma"``): 802.11a's
9 us slot, DIFS and CWmin 15, its 20 us preamble and header; 802.15.4's 320 us unit backoff,
CCA plus turnaround, 2^macMinBE = 8 slots (its preamble is in the 6 PHY bytes)."""


@dataclass
class Sweep:
    """One sweep's delivery ratio (and mean delay in steps) per point."""

    name: str
    x: list[float]
    delivery: list[float]
    delay: list[float] = field(default_factory=list)


def ns3_link_model(profile: str, **ns3: Any) -> LinkModelConfig:
    """The ns-3 backend with a profile's defaults (``ns3`` overrides ``Ns3Config`` fields);
    the 'all' inbox so every late arrival is counted."""
    return LinkModelConfig.from_dict({"ns3": {"enabled": True, "profile": profile, **ns3},
                                      "delay": {"inbox": "all"}})


def builtin_link_model(profile: str, implementation_loss_db: float, shadowing_db: float,
                       slots: int, mac: str = "aloha") -> LinkModelConfig:
    """The built-in model standing in for ns-3 ``profile`` with the given free parameters;
    ``mac`` 'csma' puts the profile's carrier sense in place of ALOHA's ``slots``."""
    radio = Ns3Config(enabled=True, profile=profile).radio
    r = PROFILE_RADIO[profile]
    ref = friis_loss_db(radio.frequency_hz)
    sense_m = 10 ** ((radio.tx_power_dbm - ref - r["sense_dbm"]) / (10 * radio.channel.exponent))
    medium = ({"enabled": True, "slots": int(slots)} if mac == "aloha" else
              {"enabled": True, "mac": "csma", **PROFILE_CSMA[profile]})
    medium["interference_range_m"] = round(sense_m, 1)
    return LinkModelConfig.from_dict({
        "bitrate_bps": r["bitrate_bps"], "overhead_bytes": r["overhead_bytes"],
        "pathloss": {"enabled": True, "tx_power_dbm": radio.tx_power_dbm,
                     "ref_loss_db": round(friis_loss_db(radio.frequency_hz), 2),
                     "exponent": radio.channel.exponent, "shadowing_db": shadowing_db,
                     "bandwidth_hz": r["bandwidth_hz"], "noise_figure_db": r["noise_figure_db"],
                     "implementation_loss_db": implementation_loss_db, "max_range_m": 1e5},
        "medium": medium,
        "delay": {"inbox": "all"}})


def run_links(lm: LinkModelConfig, positions: np.ndarray, seed: int,
              comm_radius: float = 1e9) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fly ``positions`` (T, N, 2) through a Radio with link model ``lm``, every drone sending
    each step: (sent, arrived, delay_sum) per link, (N, N) [receiver, sender], over the frames
    sent before the last ``max_steps + 1`` steps. Links: pairs within ``comm_radius``."""
    from vgai_world.core.config import FlockConfig
    from vgai_world.core.radio import Radio

    steps, n = positions.shape[:2]
    tail = lm.delay.max_steps + 1
    if steps <= tail:
        raise ValueError(f"run_links: need more than {tail} steps, got {steps}")
    cfg = FlockConfig(n=n, steps=steps, comm=DISK, radius=comm_radius, link_model=lm,
                      min_degree=min(2, n - 1))
    radio = Radio(cfg, seed)
    payload = np.zeros(PAYLOAD_BYTES // 4, np.float32)
    sent = np.zeros((n, n))
    arrived = np.zeros((n, n))
    dsum = np.zeros((n, n))
    counted = steps - tail
    for t in range(steps):
        relay = radio.relay(t, positions[t])
        if 0 < t <= counted:
            np.add.at(sent, (relay.links.recv, relay.links.send), 1)
        recv, send, tsent, _, _ = relay.frames()
        ok = tsent < counted
        np.add.at(arrived, (recv[ok], send[ok]), 1)
        np.add.at(dsum, (recv[ok], send[ok]), t - tsent[ok])
        radio.submit_all(t, payload)
    return sent, arrived, dsum


def distance_sweep(lm: LinkModelConfig, seed: int = 0, steps: int = 200,
                   distances: tuple[float, ...] = DISTANCES_M,
                   progress: Callable[[str], None] | None = None) -> Sweep:
    out = Sweep("distance", list(distances), [], [])
    for d in distances:
        pos = np.zeros((steps, 2, 2))
        pos[:, 1, 0] = d
        _measure(out, lm, pos, seed)
        if progress:
            progress(f"distance {d:g} m: {out.delivery[-1]:.3f}")
    return out


def _measure(out: Sweep, lm: LinkModelConfig, pos: np.ndarray, seed: int) -> None:
    """One sweep point: ``run_links`` over ``pos``, its delivery ratio and mean delay added."""
    sent, arrived, dsum = run_links(lm, pos, seed)
    out.delivery.append(float(arrived.sum() / max(sent.sum(), 1)))
    out.delay.append(float(dsum.sum() / max(arrived.sum(), 1)))


def load_positions(k: int, seed: int) -> np.ndarray:
    """k senders uniform on the load disc (seeded)."""
    rng = np.random.default_rng(seed + 7919 * k)
    r = LOAD_RADIUS_M * np.sqrt(rng.uniform(size=k))
    a = rng.uniform(0, 2 * math.pi, size=k)
    return np.stack([r * np.cos(a), r * np.sin(a)], -1)


def load_sweep(lm: LinkModelConfig, seed: int = 0, steps: int = 60,
               loads: tuple[int, ...] = LOADS,
               progress: Callable[[str], None] | None = None) -> Sweep:
    out = Sweep("load", [float(k) for k in loads], [], [])
    for k in loads:
        _measure(out, lm, np.repeat(load_positions(k, seed)[None], steps, axis=0), seed)
        if progress:
            progress(f"load {k} senders: {out.delivery[-1]:.3f}, delay {out.delay[-1]:.2f}")
    return out


def flight_positions(n: int = 50, steps: int = 100, seed: int = 0) -> tuple[np.ndarray, float]:
    """A flock's positions (T, N, 2), the centralized expert's rollout in the paper's setting
    (its radio ideal, so the flight does not depend on the radio under test), and the disk
    graph's radius."""
    from vgai_world.core.config import FlockConfig
    from vgai_world.core.expert import CentralizedController
    from vgai_world.core.rollout import rollout

    cfg = FlockConfig(n=n, steps=steps)
    traj = rollout(cfg, CentralizedController.from_config(cfg), seed=seed)
    return np.asarray(traj.positions, dtype=np.float64), cfg.radius


def flight_links(lm: LinkModelConfig, positions: np.ndarray, radius: float,
                 seed: int = 0) -> np.ndarray:
    """Per-link delivery ratio over a flight: (E,) for the pairs linked at least once."""
    sent, arrived, _ = run_links(lm, positions, seed, comm_radius=radius)
    used = sent > 0
    return arrived[used] / sent[used]


def rmse(a: list[float] | np.ndarray, b: list[float] | np.ndarray) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.sqrt(np.mean((a - b) ** 2)))


@dataclass
class Fit:
    """The built-in parameters fitted to ns-3 for one profile."""

    profile: str
    implementation_loss_db: float
    shadowing_db: float
    slots: int
    """ALOHA slots (0 with mac 'csma')."""
    mac: str = "aloha"

    def link_model(self) -> LinkModelConfig:
        return builtin_link_model(self.profile, self.implementation_loss_db, self.shadowing_db,
                                  self.slots, self.mac)


def fit(profile: str, distance: Sweep, load: Sweep, rounds: int = 3, mac: str = "aloha") -> Fit:
    """Grid search of the built-in's free parameters against ns-3's sweeps, on the closed forms:
    the pair's delivery (1 - mean PER(d)) (1 - 1/S) (the two of a pair contend too), and the
    load's (1 - PER(LOAD_RADIUS_M)) (1 - 1/S)^(k - 1); path loss and slots alternately. With
    ``mac`` 'csma' the medium has no free parameter (its timing is the profile's): only the path
    loss is fitted, the pair's contention taken from a csma run of the pair at 5 m."""
    if mac == "csma":
        near = distance_sweep(builtin_link_model(profile, -30.0, 0.0, 0, "csma"),
                              distances=(LOAD_RADIUS_M,)).delivery[0]
        return _fit_pathloss(profile, distance, near, mac)
    base = builtin_link_model(profile, 0.0, 0.0, 1)
    nbytes = PAYLOAD_BYTES + base.overhead_bytes
    d = np.asarray(distance.x)
    k = np.asarray(load.x)
    impl, sigma, slots = 0.0, 0.0, 1000

    def pathloss(i: float, s: float) -> PathLoss:
        return PathLoss(dataclasses.replace(base.pathloss, shadowing_db=float(s),
                                            implementation_loss_db=float(i)),
                        base.bitrate_bps, base.overhead_bytes)

    def best(grid: list[tuple[float, float]], pair: float) -> tuple[float, float]:
        return min(grid, key=lambda g: rmse(pair * (1.0 - pathloss(*g).mean_per(
            d, PAYLOAD_BYTES)), distance.delivery))

    for _ in range(rounds):
        pair = 1 - 1 / slots
        # 1 dB steps, then 0.25 dB around the best
        i0, s0 = best([(i, s) for s in np.arange(0.0, 12.01) for i in np.arange(-20.0, 40.01)],
                      pair)
        impl, sigma = best([(i0 + a, max(0.0, s0 + b)) for a in np.arange(-1, 1.01, 0.25)
                            for b in np.arange(-1, 1.01, 0.25)], pair)
        near = 1.0 - float(pathloss(impl, sigma).mean_per(np.array([LOAD_RADIUS_M]),
                                                          PAYLOAD_BYTES)[0])
        slots = min(range(1, 1001), key=lambda s: rmse(near * (1 - 1 / s) ** (k - 1),
                                                       load.delivery))
    impl, sigma = float(impl), float(sigma)
    log.info("fit %s: implementation loss %.1f dB, shadowing %.1f dB, %d slots (%d bytes)",
             profile, impl, sigma, slots, nbytes)
    return Fit(profile, impl, sigma, slots)


def _fit_pathloss(profile: str, distance: Sweep, pair: float, mac: str) -> Fit:
    """Implementation loss and shadowing fitted to the distance sweep, contention fixed."""
    base = builtin_link_model(profile, 0.0, 0.0, 1)
    d = np.asarray(distance.x)

    def err(i: float, s: float) -> float:
        pl = PathLoss(dataclasses.replace(base.pathloss, shadowing_db=float(s),
                                          implementation_loss_db=float(i)),
                      base.bitrate_bps, base.overhead_bytes)
        return rmse(pair * (1.0 - pl.mean_per(d, PAYLOAD_BYTES)), distance.delivery)

    i0, s0 = min(((i, s) for s in np.arange(0.0, 12.01) for i in np.arange(-20.0, 40.01)),
                 key=lambda g: err(*g))
    impl, sigma = min(((i0 + a, max(0.0, s0 + b)) for a in np.arange(-1, 1.01, 0.25)
                       for b in np.arange(-1, 1.01, 0.25)), key=lambda g: err(*g))
    log.info("fit %s (%s): implementation loss %.2f dB, shadowing %.2f dB", profile, mac,
             impl, sigma)
    return Fit(profile, float(impl), float(sigma), 0, mac)
