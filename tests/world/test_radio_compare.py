"""``vgai radio compare`` and the shipped calibrations (issue 31, part 2): the fit recovers
parameters it is given, the sweeps count late arrivals, the shipped files fly."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from vgai_world.core.config import ConfigError, FlockConfig
from vgai_world.core.links import compare as C
from vgai_world.core.links.calibrated import calibration_path
from vgai_world.core.links.ns3 import backend
from vgai_world.core.links.pathloss import PathLoss

needs_ns3 = pytest.mark.skipif(not backend.available(), reason="ns-3 not installed (vgai[ns3])")


def test_the_fit_recovers_the_parameters_that_made_the_curves():
    impl, sigma, slots = 6.5, 2.0, 40
    lm = C.builtin_link_model("wifi", impl, sigma, slots)
    pl = PathLoss(lm.pathloss, lm.bitrate_bps, lm.overhead_bytes)
    d = np.asarray(C.DISTANCES_M)
    dist = C.Sweep("distance", list(d), list((1 - 1 / slots)
                                             * (1 - pl.mean_per(d, C.PAYLOAD_BYTES))))
    near = 1 - float(pl.mean_per(np.array([C.LOAD_RADIUS_M]), C.PAYLOAD_BYTES)[0])
    k = np.asarray(C.LOADS, float)
    load = C.Sweep("load", list(k), list(near * (1 - 1 / slots) ** (k - 1)))
    got = C.fit("wifi", dist, load)
    assert abs(got.implementation_loss_db - impl) <= 0.25
    assert abs(got.shadowing_db - sigma) <= 0.25
    assert abs(got.slots - slots) <= 1


def test_the_simulated_sweep_follows_the_closed_form_it_is_fitted_on():
    # the fitted built-in runs through the Radio; its delivery must match the formulas the fit
    # used, or the RMSE the command prints would not be about the fitted model
    lm = C.builtin_link_model("wifi", 8.0, 3.0, 60)
    pl = PathLoss(lm.pathloss, lm.bitrate_bps, lm.overhead_bytes)
    dist = (120.0, 300.0, 450.0)
    sim = C.distance_sweep(lm, seed=1, steps=400, distances=dist)
    want = (1 - 1 / 60) * (1 - pl.mean_per(np.asarray(dist), C.PAYLOAD_BYTES))
    np.testing.assert_allclose(sim.delivery, want, atol=0.05)


@needs_ns3
def test_the_load_sweep_counts_frames_that_arrive_late():
    # 802.15.4: five senders overflow a 10 ms step, so most frames that arrive are late
    sweep = C.load_sweep(C.ns3_link_model("lrwpan"), seed=0, steps=40, loads=(5,))
    assert sweep.delivery[0] > 0.2 and sweep.delay[0] > 2.0


@pytest.mark.parametrize("profile", ["wifi", "lrwpan"])
def test_the_shipped_calibration_is_a_built_in_model_that_flies(profile):
    doc = json.loads(calibration_path(profile).read_text())
    assert set(doc["rmse"]) == {"distance", "load", "flight"}
    cfg = FlockConfig(n=6, steps=20, link_model=f"calibrated:{profile},pathloss.shadowing_db=1")
    lm = cfg.link_model
    assert lm.pathloss.enabled and lm.medium.enabled and not lm.ns3.enabled
    assert lm.pathloss.shadowing_db == 1.0  # a later item overrides the calibration
    assert lm.medium.slots == doc["parameters"]["slots"]
    with pytest.raises(ConfigError, match="calibrated:zigbee: use one of wifi, lrwpan"):
        FlockConfig(link_model="calibrated:zigbee")


@needs_ns3
def test_vgai_radio_compare_writes_results_a_calibration_and_a_plot(tmp_path):
    out = tmp_path / "radio"
    r = subprocess.run([sys.executable, "-m", "vgai", "radio", "compare", "--profile", "wifi",
                        "--steps", "14", "--load-steps", "14", "--flight-steps", "14",
                        "--out", str(out)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "RMSE of the delivery ratio: distance" in r.stdout
    doc = json.loads((out / "results.json").read_text())
    assert len(doc["distance"]["ns3"]) == len(C.DISTANCES_M)
    assert doc["distance"]["ns3"][0] > 0.9 and doc["distance"]["ns3"][-1] < 0.05
    cal = json.loads((out / "calibration-wifi.json").read_text())
    FlockConfig(link_model=cal["link_model"])  # a valid link model section
    assert (out / "compare.png").stat().st_size > 1000
