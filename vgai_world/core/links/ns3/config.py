"""``Ns3Config``: the ns-3 link backend's section of ``LinkModelConfig`` (``link_model.ns3``).

Two radio profiles, each with its own transmitter, rate and channel:

- ``wifi``: IEEE 802.11a/g/p ad hoc (OFDM broadcast at one constant rate, DCF CSMA/CA with
  backoff, no ACK for broadcast), on ns-3's Yans channel;
- ``lrwpan``: IEEE 802.15.4 (O-QPSK at 250 kbit/s, 2.4 GHz, unslotted CSMA/CA, broadcast
  without ACK) for small drones; a message longer than one 127-byte PSDU leaves as several
  frames and arrives only if every one does.

Checked here, in Python, before ns-3 is loaded, so a bad profile, standard or rate is one clear
error, not a C++ abort. Importing this module does not import ns-3.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from vgai_world.core.fields import ConfigError, check_field_types, known_fields

PROFILES = ("wifi", "lrwpan")
FADINGS = ("none", "nakagami", "shadowing")
WIFI_MODES = {
    "80211a": [f"OfdmRate{r}Mbps" for r in (6, 9, 12, 18, 24, 36, 48, 54)],
    "80211g": [f"ErpOfdmRate{r}Mbps" for r in (6, 9, 12, 18, 24, 36, 48, 54)],
    "80211p": [f"OfdmRate{r}MbpsBW10MHz" for r in ("3", "4_5", "6", "9", "12", "18", "24", "27")],
}
"""The OFDM rates ns-3's ConstantRateWifiManager accepts, per standard (WifiModes of ns-3 3.44)."""
WIFI_FREQUENCY_HZ = {"80211a": 5.18e9, "80211g": 2.412e9, "80211p": 5.89e9}
"""Each standard's default channel in ns-3 (36, 1 and 178), for the Friis reference loss."""
LRWPAN_FREQUENCY_HZ = 2.405e9
"""802.15.4 channel 11, the one ns-3's LR-WPAN PHY starts on."""
LRWPAN_MAX_PSDU = 127
"""aMaxPHYPacketSize: no 802.15.4 frame is longer."""
LRWPAN_MAC_OVERHEAD = 11
"""A data frame's MAC header with short addresses and PAN id compression (9 bytes) plus FCS (2)."""


def friis_loss_db(freq_hz: float, distance_m: float = 1.0) -> float:
    """Free-space loss 20 log10(4 pi d / lambda) in dB."""
    return 20 * math.log10(4 * math.pi * distance_m * freq_hz / 299_792_458.0)


@dataclass
class ChannelConfig:
    """Log-distance path loss with optional fading, as ns-3 chains them."""

    exponent: float = 2.0
    """Path-loss exponent: 2, free space, because drones at 40 m see each other with nothing in
    between (air-to-air line of sight); terrain blocking adds its own loss."""
    reference_loss_db: float | None = None
    """Loss at 1 m in dB; None: Friis at the profile's frequency (46.7 dB at 5.18 GHz, 40.1 dB
    at 2.405 GHz)."""
    fading: str = "nakagami"
    """'nakagami' (m below), 'shadowing' (log-normal per frame, sigma below) or 'none'."""
    nakagami_m: float = 2.0
    """Nakagami m: 1 is Rayleigh (no line of sight); 2 because an air-to-air link has a strong
    direct path plus ground and body reflections (a Rician K of ~1.4, i.e. ~1.5 dB)."""
    shadowing_sigma_db: float = 4.0
    """Std of the log-normal loss with fading='shadowing' (per frame; bounded at 4 sigma)."""

    def validate(self, where: str) -> None:
        check_field_types(self, where)
        if not (math.isfinite(self.exponent) and 1.0 <= self.exponent <= 6.0):
            raise ConfigError(f"{where}exponent={self.exponent!r}: use a path-loss exponent in "
                              "[1, 6] (2 is free space)")
        if self.reference_loss_db is not None and not (
                isinstance(self.reference_loss_db, int | float)
                and math.isfinite(self.reference_loss_db) and self.reference_loss_db >= 0):
            raise ConfigError(f"{where}reference_loss_db={self.reference_loss_db!r}: use a "
                              "loss in dB >= 0, or null for Friis at the profile's frequency")
        if self.fading not in FADINGS:
            raise ConfigError(f"{where}fading={self.fading!r}: use one of {list(FADINGS)}")
        if not (math.isfinite(self.nakagami_m) and self.nakagami_m >= 0.5):
            raise ConfigError(f"{where}nakagami_m={self.nakagami_m!r}: use m >= 0.5")
        if not (math.isfinite(self.shadowing_sigma_db) and self.shadowing_sigma_db >= 0):
            raise ConfigError(f"{where}shadowing_sigma_db={self.shadowing_sigma_db!r}: use a "
                              "std in dB >= 0")


@dataclass
class WifiConfig:
    """802.11 ad hoc broadcast (profile 'wifi')."""

    standard: str = "80211a"
    """'80211a' (5 GHz), '80211g' (2.4 GHz) or '80211p' (5.9 GHz, 10 MHz channels)."""
    mode: str = "OfdmRate12Mbps"
    """The one rate every frame uses (broadcast has no rate adaptation): 12 Mbit/s carries 50
    drones' ~150-byte frames every 10 ms step in ~9 ms of air with backoff, and keeps a ~5 dB
    lower SNR threshold than 24 Mbit/s for range."""
    tx_power_dbm: float = 16.0
    """Transmit power (16 dBm = 40 mW, a typical 5 GHz module)."""
    channel: ChannelConfig = field(default_factory=ChannelConfig)
    """Path loss and fading."""

    def validate(self) -> None:
        check_field_types(self, "ns3.wifi.")
        if self.standard not in WIFI_MODES:
            raise ConfigError(f"ns3.wifi.standard={self.standard!r}: use one of "
                              f"{list(WIFI_MODES)}")
        if self.mode not in WIFI_MODES[self.standard]:
            raise ConfigError(f"ns3.wifi.mode={self.mode!r} is not a rate of {self.standard}: "
                              f"use one of {WIFI_MODES[self.standard]}")
        _check_power(self.tx_power_dbm, "ns3.wifi.")
        self.channel.validate("ns3.wifi.channel.")

    @property
    def frequency_hz(self) -> float:
        return WIFI_FREQUENCY_HZ[self.standard]


@dataclass
class LrWpanConfig:
    """IEEE 802.15.4 broadcast (profile 'lrwpan')."""

    tx_power_dbm: float = 0.0
    """Transmit power (0 dBm = 1 mW, a CC2420-class radio's maximum)."""
    max_part_bytes: int = LRWPAN_MAX_PSDU - LRWPAN_MAC_OVERHEAD
    """Largest vgai payload per frame (116: a 127-byte PSDU minus the MAC header and FCS);
    a longer message is split into several frames."""
    channel: ChannelConfig = field(default_factory=ChannelConfig)
    """Path loss and fading."""

    def validate(self) -> None:
        check_field_types(self, "ns3.lrwpan.")
        _check_power(self.tx_power_dbm, "ns3.lrwpan.")
        top = LRWPAN_MAX_PSDU - LRWPAN_MAC_OVERHEAD
        if not 1 <= self.max_part_bytes <= top:
            raise ConfigError(f"ns3.lrwpan.max_part_bytes={self.max_part_bytes!r}: use 1..{top} "
                              f"(a PSDU is at most {LRWPAN_MAX_PSDU} bytes with "
                              f"{LRWPAN_MAC_OVERHEAD} of MAC header and FCS)")
        self.channel.validate("ns3.lrwpan.channel.")

    @property
    def frequency_hz(self) -> float:
        return LRWPAN_FREQUENCY_HZ


def _check_power(dbm: float, where: str) -> None:
    if not (math.isfinite(dbm) and -40.0 <= dbm <= 36.0):
        raise ConfigError(f"{where}tx_power_dbm={dbm!r}: use a power in [-40, 36] dBm")


@dataclass
class Ns3Config:
    """The radio run by ns-3 (``links/ns3``): off by default. When on, ns-3 decides each
    frame's fate and delay (path loss, fading, CSMA/CA, collisions, queueing), in place of
    the built-in path-loss, medium and delay models."""

    enabled: bool = False
    """On: every step's frames go through ns-3 (needs the ``ns3`` package: pip install
    'vgai[ns3]')."""
    profile: str = "wifi"
    """'wifi' (802.11 ad hoc) or 'lrwpan' (802.15.4)."""
    wifi: WifiConfig = field(default_factory=WifiConfig)
    """The 'wifi' profile."""
    lrwpan: LrWpanConfig = field(default_factory=LrWpanConfig)
    """The 'lrwpan' profile."""
    send_window_s: float = 0.005
    """Each agent's frame of step t leaves at t T_s plus a seeded offset uniform in
    [0, send_window_s): agents finish their step at different times. Half of the 10 ms step,
    so a frame has the other half to win the channel before the next step's frames."""
    antenna_height_m: float = 0.1
    """Antenna above the drone's centre (all drones share the altitude, so it only matters
    against terrain)."""
    header_bytes: int = 22
    """vgai's envelope around each payload on the air: the outbox message's 6-byte head,
    10-byte body and 6-byte array descriptor (``runtime/protocol.py``)."""

    def validate(self) -> None:
        check_field_types(self, "ns3.")
        if self.profile not in PROFILES:
            raise ConfigError(f"ns3.profile={self.profile!r}: use one of {list(PROFILES)}")
        for name, cls in (("wifi", WifiConfig), ("lrwpan", LrWpanConfig)):
            if not isinstance(getattr(self, name), cls):
                raise ConfigError(f"ns3.{name}: expected a {cls.__name__}; build it with "
                                  "Ns3Config.from_dict")
        self.wifi.validate()
        self.lrwpan.validate()
        if not (math.isfinite(self.send_window_s) and self.send_window_s >= 0):
            raise ConfigError(f"ns3.send_window_s={self.send_window_s!r}: use seconds >= 0")
        if not (math.isfinite(self.antenna_height_m) and self.antenna_height_m >= 0):
            raise ConfigError(f"ns3.antenna_height_m={self.antenna_height_m!r}: use metres "
                              ">= 0")
        if self.header_bytes < 0:
            raise ConfigError(f"ns3.header_bytes={self.header_bytes!r}: use bytes >= 0")

    def __post_init__(self) -> None:
        self.validate()

    @property
    def radio(self) -> WifiConfig | LrWpanConfig:
        """The chosen profile's section."""
        return self.wifi if self.profile == "wifi" else self.lrwpan

    def reference_loss_db(self) -> float:
        """The chosen profile's loss at 1 m (Friis at its frequency unless set)."""
        ch = self.radio.channel
        if ch.reference_loss_db is not None:
            return float(ch.reference_loss_db)
        return friis_loss_db(self.radio.frequency_hz)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Ns3Config:
        """Build from a (JSON) dict, rejecting unknown keys at every level."""
        data = dict(known_fields(cls, data, "link model ns3"))
        for name, sec in (("wifi", WifiConfig), ("lrwpan", LrWpanConfig)):
            if isinstance(data.get(name), dict):
                sub = dict(known_fields(sec, data[name], f"link model ns3.{name}"))
                if isinstance(sub.get("channel"), dict):
                    sub["channel"] = ChannelConfig(**known_fields(
                        ChannelConfig, sub["channel"], f"link model ns3.{name}.channel"))
                data[name] = sec(**sub)
        return cls(**data)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)
