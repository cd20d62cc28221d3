"""``Ns3Radio``: one run's radio simulated by ns-3, stepped by the Radio once per vgai step; a
link backend (``links.contract.LinkBackend``, registered as ``ns3`` in ``links.impairments``).

Timing contract (docs/RUNTIME.md, "ns-3 link backend"). At relay step t the Radio holds the
frames of step s = t - 1. ``step`` puts sender j's frame on the air at s T_s + o_j, with o_j
uniform in [0, ``send_window_s``) drawn from (run seed, NS3_SEND, s, j), of
``payload + header_bytes`` bytes, from the drones' positions at t lifted to 3-D (altitude +
antenna height); then ns-3 runs to t T_s. Per link (i, j) of the step's graph:

- DELIVERED: i's device handed the frame up by t T_s (it arrives at t, one step, as always);
- COLLIDED: i's PHY dropped it because it was busy (receiving another frame or sending);
- LOST: decoding failed (SINR too low), i never detected it, or j's MAC dropped it;
- IN_FLIGHT: still queued behind CSMA/CA backoff or on the air at t T_s. Its fate comes later:
  ``late(t')`` at a later relay step returns the frames that arrived in ((t'-1) T_s, t' T_s],
  which reach their receivers at t' (delay t' - s), and counts the ones that ended lost, or
  were still pending after ``max_steps`` steps (too old to use: dropped as late).

ns-3 runs one simulation per process (its Simulator is a singleton): building a second
``Ns3Radio`` ends the first, which then refuses to step. RngSeed and RngRun derive from the run
seed, and the event order depends only on the inputs, so the same seed, config and messages give
the same fates in every driver.
"""

from __future__ import annotations

import contextlib
import importlib.util
import logging
import os
from dataclasses import dataclass
from importlib import resources
from typing import Any

import numpy as np

from vgai_world.core.constants import ALTITUDE
from vgai_world.core.edges import EdgeList
from vgai_world.core.fields import ConfigError
from vgai_world.core.hashing import link_uniform
from vgai_world.core.links.contract import LateArrivals, LinkBackend
from vgai_world.core.links.ns3.config import Ns3Config

log = logging.getLogger(__name__)

NS3_SEND = 0x4E53_3353  # "NS3S": the send-offset stream
INSTALL_HINT = "the ns3 link backend needs ns-3's Python bindings: pip install 'vgai[ns3]'"

_kernel: Any = None  # the compiled C++ class, once per process
_current: dict[str, Any] = {"generation": 0, "radio": None}


@dataclass(frozen=True)
class Ns3Fates:
    """ns-3's decisions at relay step t for the frames of t-1, per link of the graph."""

    code: np.ndarray
    """(E,) uint8 LinkCode: DELIVERED, LOST, COLLIDED, IN_FLIGHT, or SILENT (nothing sent)."""
    reason: np.ndarray
    """(E,) uint8: ns-3's WifiPhyRxfailureReason of a PHY drop, or 252 802.15.4 PHY drop, 253
    not detected, 254 payload decode failed, 255 the sender's MAC dropped it (vgai_ns3.h)."""
    rx_dbm: np.ndarray
    """(E,) float32 received power in dBm (wifi, frames received), else NaN."""
    snr_db: np.ndarray
    """(E,) float32 SNR (wifi) or SINR (802.15.4) in dB of a received frame, else NaN."""


def load_ns3() -> tuple[Any, Any]:
    """(ns, the compiled kernel class): ns-3's bindings, imported once per process. A missing
    package is one ConfigError saying how to install it."""
    global _kernel
    if not available():
        raise ConfigError(INSTALL_HINT)
    with _quiet_stderr():  # cling's harmless "Failed to materialize symbols" lines
        from ns import ns
    if _kernel is None:
        import cppyy
        header = resources.files("vgai_world.core.links.ns3").joinpath("vgai_ns3.h")
        with resources.as_file(header) as path:
            cppyy.include(str(path))
        _kernel = cppyy.gbl.vgai_ns3.Kernel
    return ns, _kernel


def available() -> bool:
    """Whether ns-3's bindings are installed (without importing them: the ``ns`` stub calls
    exit() when they are missing)."""
    return importlib.util.find_spec("ns3") is not None and \
        importlib.util.find_spec("cppyy") is not None


@contextlib.contextmanager
def _quiet_stderr():  # noqa: ANN202
    fd = os.dup(2)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            yield
    finally:
        os.dup2(fd, 2)
        os.close(fd)


class Ns3Radio(LinkBackend):
    """ns-3 nodes for a team of ``n``, stepped once per vgai step (see the module docstring):
    the ``LinkBackend`` contract, its fates an ``Ns3Fates``."""

    def __init__(self, cfg: Ns3Config, n: int, ts: float, seed: int, max_steps: int) -> None:
        ns, kernel = load_ns3()
        _end_current(ns)
        self.cfg, self.n, self.ts, self.seed, self.max_steps = cfg, n, ts, seed, max_steps
        ns.RngSeedManager.SetSeed(1 + (seed >> 31) % 2_147_483_646)
        ns.RngSeedManager.SetRun(seed & 0x7FFF_FFFF)
        self._k = kernel(n, ts, max_steps * ts)
        radio, ch = cfg.radio, cfg.radio.channel
        loss = cfg.reference_loss_db()
        if cfg.profile == "wifi":
            err = self._k.SetupWifi(radio.standard, radio.mode, radio.tx_power_dbm, ch.exponent,
                                    loss, 1.0, ch.fading, ch.nakagami_m, ch.shadowing_sigma_db, 0)
        else:
            err = self._k.SetupLrWpan(radio.tx_power_dbm, ch.exponent, loss, 1.0, ch.fading,
                                      ch.nakagami_m, ch.shadowing_sigma_db,
                                      radio.max_part_bytes, 0)
        if err:
            raise ConfigError(f"ns-3 refused the {cfg.profile} profile: {err}")
        _current["generation"] += 1
        self._generation = _current["generation"]
        self._ns = ns
        self.t = 0  # ns-3's clock stands at t T_s
        _current["radio"] = self  # kept until the next one ends it, for inspection
        log.debug("ns-3 radio: n=%d, profile %s, seed %d", n, cfg.profile, seed)

    def step(self, t: int, positions: np.ndarray, on_air: np.ndarray, sizes: np.ndarray,
             edges: EdgeList, extra_db: np.ndarray | None = None) -> Ns3Fates:
        """Fly the frames of t-1 (senders ``on_air``, payload ``sizes`` bytes) from
        ``positions`` (N, 2) at t, run ns-3 to t T_s and decide every link of ``edges``.
        ``extra_db`` (E,): terrain loss per link, set on ns-3's channel for the step (both
        directions of a pair; pairs off the graph keep 0 dB)."""
        self._check(t)
        s = t - 1
        xyz = np.empty((self.n, 3), dtype=np.float64)
        xyz[:, :2] = positions
        xyz[:, 2] = ALTITUDE + self.cfg.antenna_height_m
        self._k.SetPositions(xyz.ravel())
        if extra_db is not None:
            hit = np.flatnonzero(np.asarray(extra_db) > 0)
            # a one-element pad: cppyy turns no empty array into a pointer (m = 0 still resets)
            pad = np.concatenate
            self._k.SetExtraLoss(len(hit), pad([edges.recv[hit], [0]]).astype(np.int64),
                                 pad([edges.send[hit], [0]]).astype(np.int64),
                                 pad([np.asarray(extra_db)[hit], [0.0]]).astype(np.float64))
        js = np.flatnonzero(on_air).astype(np.int64) if s >= 0 else np.zeros(0, np.int64)
        if len(js):
            offset = link_uniform(self.seed ^ NS3_SEND, s, js.astype(np.uint64), 0)
            at = s * self.ts + offset * self.cfg.send_window_s
            nbytes = np.asarray(sizes, dtype=np.int64)[js] + self.cfg.header_bytes
            self._k.SendMany(len(js), js, s, nbytes, at)
        self._k.RunUntil(t * self.ts)
        self.t = t
        e = len(edges)
        code = np.zeros(e, np.uint8)
        reason = np.zeros(e, np.uint8)
        rx = np.full(e, np.nan, np.float32)
        snr = np.full(e, np.nan, np.float32)
        if e:
            self._k.Resolve(s, e, np.ascontiguousarray(edges.recv, np.int64),
                            np.ascontiguousarray(edges.send, np.int64), code, reason, rx, snr)
        self._k.Forget(s - self.max_steps - 1)
        return Ns3Fates(code, reason, rx, snr)

    def late(self, t: int) -> LateArrivals:
        """The IN_FLIGHT frames that arrived by t T_s (call after ``step(t)``)."""
        cap = max(self.pending(), 1)
        recv = np.zeros(cap, np.int64)
        send = np.zeros(cap, np.int64)
        sent = np.zeros(cap, np.int64)
        m = int(self._k.Late(t - self.max_steps, cap, recv, send, sent))
        return LateArrivals(recv[:m], send[:m], sent[:m], int(self._k.LateLost()))

    def pending(self) -> int:
        """Frames left IN_FLIGHT whose fate ns-3 has not decided yet (per link)."""
        return int(self._k.PendingCount())

    def _check(self, t: int) -> None:
        if self._generation != _current["generation"]:
            raise RuntimeError("this ns-3 radio was ended by another one in this process "
                               "(ns-3 runs one simulation per process): step one run at a time")
        if t != self.t + 1 and not (t == 0 and self.t == 0):
            raise RuntimeError(f"ns-3 radio stepped to t={t} after t={self.t}: steps go one at "
                               "a time, from 0")


def current_radio() -> Ns3Radio | None:
    """The process's running ns-3 radio (the last one built), if any."""
    return _current["radio"]


def _end_current(ns: Any) -> None:
    """End the process's running simulation, if any (ns-3 holds one at a time)."""
    if _current["generation"]:
        ns.Simulator.Destroy()
        _current["generation"] += 1  # the old radio refuses to step from now on
