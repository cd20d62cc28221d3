"""The ns-3 link backend (``link_model.ns3``): config checks before ns-3 loads, what ns-3 decides
for a pair and for a crowded channel, frames that arrive steps late, seeding, and one simulation
per process. The distributed run is compared in tests/runtime/test_link_models_runtime.py."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from vgai_agent.local import LocalController
from vgai_world.core.bus import run_agents
from vgai_world.core.config import ConfigError, FlockConfig
from vgai_world.core.edges import EdgeList
from vgai_world.core.links.codes import LinkCode
from vgai_world.core.links.ns3 import backend
from vgai_world.core.links.ns3.config import Ns3Config

needs_ns3 = pytest.mark.skipif(not backend.available(), reason="ns-3 not installed (vgai[ns3])")


@pytest.mark.parametrize("spec, words", [
    ("ns3:zigbee", "ns3.profile='zigbee': use one of ['wifi', 'lrwpan']"),
    ("ns3:wifi,ns3.wifi.mode=OfdmRate7Mbps", "is not a rate of 80211a"),
    ("ns3:wifi,ns3.wifi.standard=80211n", "ns3.wifi.standard='80211n'"),
    ("ns3:wifi,ns3.wifi.tx_power_dbm=90", "use a power in [-40, 36] dBm"),
    ("ns3:lrwpan,ns3.lrwpan.max_part_bytes=200", "a PSDU is at most 127 bytes"),
    ("ns3:wifi,ns3.wifi.channel.fading=rician", "fading='rician'"),
    ("ns3:wifi,ns3.enabled=yes", "enabled='yes': use true or false"),
    ("ns3:wifi,pathloss.enabled=true", "ns3 is on with pathloss"),
    ("ns3:wifi,ns3.wifi.rate=6", "unknown link model ns3.wifi keys ['rate']"),
])
def test_a_config_ns3_would_reject_is_one_clear_error_before_ns3_loads(spec, words):
    code = ("import sys\nfrom vgai_world.core.config import FlockConfig, ConfigError\n"
            f"try:\n    FlockConfig(link_model={spec!r})\n"
            "except ConfigError as e:\n    print(e)\n"
            "print('ns3.ns' in sys.modules, 'cppyy' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.splitlines()
    assert words in out[0], out
    assert out[1] == "False False"  # refused without loading ns-3


def test_without_the_package_the_backend_says_how_to_install_it(monkeypatch):
    monkeypatch.setattr(backend, "available", lambda: False)
    cfg = FlockConfig(n=4, steps=3, link_model="ns3:wifi")
    ctrl = LocalController(cfg.rho, cfg.potential, cfg.ts)
    with pytest.raises(ConfigError, match=r"pip install 'vgai\[ns3\]'"):
        run_agents(cfg, [ctrl.agent_policy(i) for i in range(4)], seed=0)


def _pair(profile: str, distance: float, steps: int = 30) -> tuple[np.ndarray, np.ndarray]:
    radio = backend.Ns3Radio(Ns3Config(enabled=True, profile=profile), 2, 0.01, 3, 10)
    edges = EdgeList.from_dense(~np.eye(2, dtype=bool))
    pos = np.array([[0.0, 0.0], [distance, 0.0]])
    codes, rx = [], []
    for t in range(steps):
        f = radio.step(t, pos, np.ones(2, bool), np.full(2, 48), edges)
        if t:
            codes.append(f.code.copy())
            rx.append(f.rx_dbm.copy())
    return np.array(codes), np.array(rx)


@needs_ns3
@pytest.mark.parametrize("profile", ["wifi", "lrwpan"])
def test_a_close_pair_hears_every_frame_and_a_far_one_none(profile):
    near, rx = _pair(profile, 5.0)
    if profile == "wifi":  # 100 us frames: each is on the air and heard within its step
        assert (near == LinkCode.DELIVERED).all()
        # Friis at 5.18 GHz: 16 dBm - 46.7 dB - 20 log10(5) = -44.7 dBm, Nakagami around it
        assert -50 < np.nanmean(rx) < -40
    else:  # 2.8 ms frames sent up to 5 ms into the step, after up to 2.2 ms of backoff: some
        # finish in the next step; a frame is lost only when both picked the same backoff
        through = (near == LinkCode.DELIVERED) | (near == LinkCode.IN_FLIGHT)
        assert (near == LinkCode.DELIVERED).any() and (near == LinkCode.IN_FLIGHT).any()
        assert through.mean() > 0.9
    far, _ = _pair(profile, 5000.0)  # decided LOST once on the air (IN_FLIGHT while queued)
    assert (far != LinkCode.DELIVERED).all() and (far == LinkCode.LOST).mean() > 0.9


@needs_ns3
def test_802154_frames_wait_in_the_mac_queue_and_every_one_is_accounted_for():
    n = 6
    cfg = FlockConfig(n=n, steps=40, link_model="ns3:lrwpan")
    ctrl = LocalController(cfg.rho, cfg.potential, cfg.ts)
    bus = run_agents(cfg, [ctrl.agent_policy(i) for i in range(n)], seed=4, fallback="hold")
    c = bus.counters
    assert c["in_flight"] > 0 and c["delivered_late"] > 0
    # an IN_FLIGHT frame arrives late (given, or dropped as stale by the 'newest' policy), ends
    # lost, or is still in ns-3 when the episode ends
    pending = backend.current_radio().pending()
    assert c["in_flight"] == c["delivered_late"] + c["dropped_stale"] + c["lost_in_flight"] \
        + pending
    assert (bus.status == LinkCode.IN_FLIGHT).sum() == c["in_flight"]


@needs_ns3
def test_the_same_seed_gives_the_same_fates_and_another_seed_others():
    n = 6
    cfg = FlockConfig(n=n, steps=25, link_model="ns3:wifi,ns3.wifi.tx_power_dbm=-35")
    ctrl = LocalController(cfg.rho, cfg.potential, cfg.ts)

    def fly(seed: int):
        return run_agents(cfg, [ctrl.agent_policy(i) for i in range(n)], seed=seed)

    a, b, other = fly(4), fly(4), fly(5)
    assert (a.status == b.status).all() and a.counters == b.counters
    np.testing.assert_array_equal(a.trajectory.positions, b.trajectory.positions)
    assert {LinkCode.DELIVERED, LinkCode.LOST} <= set(np.unique(a.status).tolist())
    assert (a.status != other.status).any()


@needs_ns3
def test_one_simulation_per_process_a_second_radio_ends_the_first():
    edges = EdgeList.from_dense(~np.eye(2, dtype=bool))
    first = backend.Ns3Radio(Ns3Config(enabled=True), 2, 0.01, 0, 10)
    first.step(0, np.zeros((2, 2)), np.ones(2, bool), np.full(2, 8), edges)
    backend.Ns3Radio(Ns3Config(enabled=True), 2, 0.01, 0, 10)
    with pytest.raises(RuntimeError, match="one simulation per process"):
        first.step(1, np.zeros((2, 2)), np.ones(2, bool), np.full(2, 8), edges)
