"""Log-distance path loss with seeded log-normal shadowing, and the packet error rate it gives.

The chain, per link j -> i at distance d and per packet of L bytes (payload + framing):

    PL(d)  = PL(d0) + 10 n log10(max(d, d0) / d0) + X,   X ~ N(0, sigma^2) dB
             (Rappaport, *Wireless Communications*, 2nd ed., sec. 4.9-4.9.2, eqs. 4.68-4.69a)
    P_r    = P_t - PL(d)                                   dBm (antenna gains folded into P_t)
    N      = -174 dBm/Hz + 10 log10(B) + NF                (kTB at T0 = 290 K, plus noise figure)
    SNR    = P_r - N - L_impl                              dB (L_impl: receiver implementation loss)
    Eb/N0  = SNR * B / R_b                                 (linear)
    BER    = 0.5 erfc(sqrt(Eb/N0))                         coherent BPSK (= Gray QPSK per bit) in
                                                           AWGN (Proakis, *Digital Communications*)
           | 0.5 exp(-Eb/N0 / 2)                           non-coherent binary FSK ('ncfsk')
    PER    = 1 - (1 - BER)^(8 L)                           independent bit errors, no FEC

and the packet is lost when the seeded uniform u(seed, PER, t, j, i) < PER. Beyond
``max_range_m`` there is no link at all (a hard cut-off: a real receiver's preamble detection
fails long before shadowing could rescue a packet). This is gz-sim's RFComms model
(log-distance + log-normal shadowing + BPSK BER), with its ``std::random_device`` replaced by
the run's counter-based hash, so runs repeat.

Shadowing is **symmetric**: X is drawn once per unordered pair {i, j} (keyed by (min, max)), by
channel reciprocity: the obstruction between two drones is the same in both directions, and the
asymmetry real links do show comes from different noise and interference at each end, which the
independent per-direction PER draws already model. X is redrawn every ``shadowing_steps`` steps
(held constant over aligned blocks of steps), so a bad link can stay bad for a while.

The disk model is the limit case: sigma = 0 and a large link margin (huge ``tx_power_dbm``)
make PER = 0 for every d <= ``max_range_m`` = R and no link beyond (tested).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vgai_world.core.edges import EdgeList
from vgai_world.core.fields import ConfigError, check_field_types
from vgai_world.core.links import draws

SPEED_OF_LIGHT = 299_792_458.0
"""m/s."""
THERMAL_NOISE_DBM_HZ = -174.0
"""kT at T0 = 290 K in dBm/Hz (10 log10(1.380649e-23 * 290 / 1e-3) = -173.98)."""
MODULATIONS = ("bpsk", "ncfsk")


def free_space_loss_db(distance_m: float, frequency_hz: float) -> float:
    """Friis free-space path loss 20 log10(4 pi d f / c) in dB (isotropic antennas)."""
    return 20.0 * math.log10(4.0 * math.pi * distance_m * frequency_hz / SPEED_OF_LIGHT)


@dataclass
class PathLossConfig:
    """Log-distance path loss + log-normal shadowing -> SNR -> BER -> PER. The defaults model a
    small 2.4 GHz drone radio of the nRF24L01+ / nRF51 class at 2 Mbit/s, line of sight."""

    enabled: bool = False
    """Off by default: the graph (``FlockConfig.comm``) and ``--loss`` alone decide, as before."""
    tx_power_dbm: float = 0.0
    """Transmit power P_t in dBm, antenna gains included. 0 dBm: the nRF24L01+'s maximum output.
    The flock's spacing is ~1 m, where 0 dBm gives ~50 dB of margin (no loss); about -40 dBm puts
    the PER knee near the paper's R = 1.5 m, for studying loss at flock scale."""
    ref_distance_m: float = 1.0
    """Reference distance d0 in metres; the model holds for d >= d0 (closer links use d0)."""
    ref_loss_db: float = 40.05
    """PL(d0) in dB: free-space loss at d0 = 1 m and 2.4 GHz (``free_space_loss_db(1, 2.4e9)``)."""
    exponent: float = 2.0
    """Path-loss exponent n. 2: free space (Rappaport Table 4.2), right for drones at 40 m seeing
    each other well above the ground; 2.7-3.5 for urban clutter, up to ~4 for two-ray ground."""
    shadowing_db: float = 3.0
    """Shadowing standard deviation sigma in dB. A few dB is typical of line-of-sight links
    (clutter-heavy links measure 6-10 dB); 0 turns shadowing off."""
    shadowing_steps: int = 1
    """Steps for which one shadowing draw holds (aligned blocks t // shadowing_steps). 1: redrawn
    every step (memoryless, like ``--loss``); raise it to model slow fading (long outages)."""
    bandwidth_hz: float = 2e6
    """Receiver noise bandwidth B in Hz: one 2 Mbit/s GFSK channel occupies ~2 MHz."""
    noise_figure_db: float = 10.0
    """Receiver noise figure NF in dB, typical of a low-cost 2.4 GHz front end."""
    implementation_loss_db: float = 12.0
    """SNR a real receiver needs beyond the ideal modulation's curve, in dB. 12 with the BPSK
    curve and the defaults above puts the modelled sensitivity (BER 1e-3) at -82 dBm, the
    nRF24L01+ datasheet's figure at 2 Mbit/s (its GFSK demodulator is far from ideal BPSK)."""
    modulation: str = "bpsk"
    """BER curve: 'bpsk' (coherent BPSK/QPSK, 0.5 erfc(sqrt(Eb/N0))) or 'ncfsk' (non-coherent
    BFSK, 0.5 exp(-Eb/2N0), closer to GFSK radios; lower ``implementation_loss_db`` with it)."""
    max_range_m: float = 300.0
    """Hard range cut-off in metres: no link beyond it. 300 m: with the defaults the mean
    effective SNR there is below 0 dB and a 57-byte frame (48 B payload + framing) is lost 98.8 %
    of the time even averaged over shadowing; a hard edge keeps rare shadowing luck from
    delivering where preamble detection would fail, and is the disk model's R in its limit."""

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Raise ConfigError, naming the fix, for the first bad value."""
        check_field_types(self, "pathloss.")
        finite = ("tx_power_dbm", "ref_loss_db", "noise_figure_db", "implementation_loss_db")
        for name in finite:
            if not math.isfinite(getattr(self, name)):
                raise ConfigError(f"pathloss.{name}={getattr(self, name)!r}: must be a finite dB "
                                  "value")
        if not (self.ref_distance_m > 0 and math.isfinite(self.ref_distance_m)):
            raise ConfigError(f"pathloss.ref_distance_m={self.ref_distance_m!r}: must be a "
                              "positive distance in metres (1.0 is usual)")
        if not (0 < self.exponent <= 10):
            raise ConfigError(f"pathloss.exponent={self.exponent!r}: use a value in (0, 10]; "
                              "2 is free space, 2.7-4 cluttered")
        if not (0 <= self.shadowing_db < 30):
            raise ConfigError(f"pathloss.shadowing_db={self.shadowing_db!r}: use a standard "
                              "deviation in [0, 30) dB; 0 disables shadowing")
        if not isinstance(self.shadowing_steps, int) or self.shadowing_steps < 1:
            raise ConfigError(f"pathloss.shadowing_steps={self.shadowing_steps!r}: use an "
                              "integer >= 1 (1 redraws shadowing every step)")
        if not (self.bandwidth_hz > 0 and math.isfinite(self.bandwidth_hz)):
            raise ConfigError(f"pathloss.bandwidth_hz={self.bandwidth_hz!r}: must be positive "
                              "(2e6 for a 2 Mbit/s channel)")
        if self.modulation not in MODULATIONS:
            raise ConfigError(f"pathloss.modulation={self.modulation!r}: use one of "
                              f"{MODULATIONS}")
        if not self.max_range_m > 0:
            raise ConfigError(f"pathloss.max_range_m={self.max_range_m!r}: must be a positive "
                              "distance in metres (math.inf for no cut-off)")


class PathLoss:
    """PER of every link from distances and message sizes; seeded loss and shadowing draws.

    ``bitrate_bps`` and ``overhead_bytes`` are the radio's (``LinkModelConfig``), shared with
    the medium model.
    """

    def __init__(self, cfg: PathLossConfig, bitrate_bps: float, overhead_bytes: int) -> None:
        self.cfg, self.bitrate, self.overhead = cfg, bitrate_bps, overhead_bytes

    @property
    def noise_dbm(self) -> float:
        """Noise floor kTB + NF in dBm."""
        return THERMAL_NOISE_DBM_HZ + 10.0 * math.log10(self.cfg.bandwidth_hz) \
            + self.cfg.noise_figure_db

    def mean_loss_db(self, distance: np.ndarray) -> np.ndarray:
        """PL(d) without shadowing, in dB (d clamped to d0 from below)."""
        c = self.cfg
        d = np.maximum(np.asarray(distance, dtype=np.float64), c.ref_distance_m)
        return c.ref_loss_db + 10.0 * c.exponent * np.log10(d / c.ref_distance_m)

    def snr_db(self, distance: np.ndarray, shadow_db: np.ndarray | float = 0.0) -> np.ndarray:
        """Effective SNR in dB (implementation loss subtracted) at ``distance``."""
        c = self.cfg
        rx = c.tx_power_dbm - self.mean_loss_db(distance) - shadow_db
        return rx - self.noise_dbm - c.implementation_loss_db

    def ber(self, snr_db: np.ndarray) -> np.ndarray:
        """Bit error rate of the configured modulation at this SNR (dB)."""
        ebn0 = 10.0 ** (np.asarray(snr_db, dtype=np.float64) / 10.0) \
            * self.cfg.bandwidth_hz / self.bitrate
        if self.cfg.modulation == "ncfsk":
            return 0.5 * np.exp(-0.5 * ebn0)
        from scipy.special import erfc  # lazy: agent hosts import the core, not scipy
        return 0.5 * erfc(np.sqrt(ebn0))

    def per(self, distance: np.ndarray, nbytes: np.ndarray | int,
            shadow_db: np.ndarray | float = 0.0) -> np.ndarray:
        """Packet error rate of a frame of ``nbytes`` payload bytes (+ overhead) at ``distance``:
        1 - (1 - BER)^(8 L), computed as -expm1(8 L log1p(-BER)) to keep tiny PERs exact."""
        bits = 8.0 * (np.asarray(nbytes, dtype=np.float64) + self.overhead)
        return -np.expm1(bits * np.log1p(-self.ber(self.snr_db(distance, shadow_db))))

    def mean_per(self, distance: np.ndarray, nbytes: np.ndarray | int,
                 nodes: int = 64) -> np.ndarray:
        """PER averaged over the shadowing distribution, E_X[PER(d, L, X)], by Gauss-Hermite
        quadrature: the delivered fraction a link at ``distance`` shows over many draws."""
        if self.cfg.shadowing_db == 0:
            return self.per(distance, nbytes)
        x, w = np.polynomial.hermite_e.hermegauss(nodes)  # weight exp(-x^2 / 2)
        d = np.asarray(distance, dtype=np.float64)[..., None]
        b = np.asarray(nbytes)[..., None]
        vals = self.per(d, b, self.cfg.shadowing_db * x)
        return (vals * w).sum(axis=-1) / math.sqrt(2.0 * math.pi)

    def sensitivity_dbm(self, ber: float = 1e-3) -> float:
        """Received power in dBm at which the BER equals ``ber`` (datasheets quote 1e-3)."""
        from scipy.special import erfcinv
        if self.cfg.modulation == "ncfsk":
            ebn0 = -2.0 * math.log(2.0 * ber)
        else:
            ebn0 = float(erfcinv(2.0 * ber)) ** 2
        snr = 10.0 * math.log10(ebn0 * self.bitrate / self.cfg.bandwidth_hz)
        return snr + self.noise_dbm + self.cfg.implementation_loss_db

    def shadowing(self, seed: int, t: int, n: int) -> np.ndarray:
        """(n, n) shadowing X in dB at step t, symmetric (one draw per unordered pair)."""
        recv, send = draws.pair_ids(n)
        return self.shadowing_of(seed, t, recv, send)

    def shadowing_of(self, seed: int, t: int, recv: np.ndarray, send: np.ndarray
                     ) -> np.ndarray:
        """Shadowing X in dB of the links ``send -> recv`` (arrays of any one shape), keyed by
        the unordered pair, so X[i, j] == X[j, i]; the same numbers as ``shadowing``."""
        recv = np.asarray(recv, dtype=np.uint64)
        send = np.asarray(send, dtype=np.uint64)
        if self.cfg.shadowing_db == 0:
            return np.zeros(recv.shape)
        lo, hi = np.minimum(recv, send), np.maximum(recv, send)
        block = t // self.cfg.shadowing_steps
        z = draws.normal(seed, draws.SHADOW_A, draws.SHADOW_B, block, lo, hi)
        return self.cfg.shadowing_db * z

    def passes_edges(self, positions: np.ndarray, t: int, seed: int, nbytes: np.ndarray,
                     edges: EdgeList, extra_db: np.ndarray | None = None
                     ) -> tuple[np.ndarray, np.ndarray]:
        """(in_range, passed), both (E,) bool over ``edges`` (links send -> recv): in_range =
        within ``max_range_m``; passed = in range and the PER draw of the sender's frame of
        ``nbytes[send]`` bytes towards the receiver at relay step t succeeded. Only the links
        of the graph are ever drawn (the path-loss model can cut a link, never add one), so
        this is O(E). ``extra_db`` (E,): further loss per link (terrain), added to the
        shadowing."""
        pos = np.asarray(positions, dtype=np.float64)
        recv, send = edges.recv, edges.send
        dist = np.linalg.norm(pos[recv] - pos[send], axis=-1)
        in_range = dist <= self.cfg.max_range_m
        shadow = self.shadowing_of(seed, t, recv, send)
        if extra_db is not None:
            shadow = shadow + extra_db
        per = self.per(dist, np.asarray(nbytes)[send], shadow)
        u = draws.uniform(seed, draws.PER, t, send.astype(np.uint64), recv.astype(np.uint64))
        return in_range, in_range & (u >= per)

    def passes(self, positions: np.ndarray, t: int, seed: int, nbytes: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
        """Dense form of ``passes_edges`` over every pair i != j: (in_range, passed), both
        (N, N) bool indexed [receiver, sender] (small N)."""
        n = len(positions)
        every = EdgeList.from_dense(~np.eye(n, dtype=bool))
        in_range, passed = self.passes_edges(positions, t, seed, nbytes, every)
        return every.scatter(in_range, False, bool), every.scatter(passed, False, bool)
