"""Terrain blocks the radio (``link_model.terrain``, issue 31 part 3): a wall between two drones
costs its link the ITU-R P.526 knife-edge loss, in the built-in model and in ns-3."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vgai_world.core.config import ConfigError, FlockConfig
from vgai_world.core.constants import ALTITUDE
from vgai_world.core.edges import EdgeList
from vgai_world.core.links.codes import LinkCode
from vgai_world.core.links.model import LinkModel
from vgai_world.core.links.ns3 import backend
from vgai_world.core.links.terrain import SceneBlockage, TerrainConfig, knife_edge_db


def wall(top: float) -> SceneBlockage:
    """A 1 m thick wall across y, from the ground to ``top`` metres, at x = 0."""
    return SceneBlockage(f'<mujoco><worldbody><geom type="box" pos="0 0 {top / 2}" '
                         f'size="0.5 50 {top / 2}"/></worldbody></mujoco>')


def test_knife_edge_matches_itu_r_p526():
    # J(0) = 6.0 dB at grazing incidence; J(v) -> 0 below v = -0.78; ~20.5 dB at v = 2.4
    np.testing.assert_allclose(knife_edge_db([0.0, -1.0, 2.4]), [6.03, 0.0, 20.5], atol=0.05)


def test_a_wall_blocks_the_links_that_cross_it_and_costs_the_knife_edge_loss():
    pos = np.array([[-10.0, 0.0, ALTITUDE], [10.0, 0.0, ALTITUDE], [-5.0, 3.0, ALTITUDE]])
    recv, send = np.array([1, 0, 2, 2]), np.array([0, 1, 0, 1])
    cfg = TerrainConfig(enabled=True, frequency_hz=2.4e9)
    loss = wall(60.0).extra_loss_db(pos, recv, send, cfg)
    lam = 299_792_458.0 / 2.4e9
    # 20 m above the line of sight, ~10 m from each end (the nearest probe point to the wall)
    v = 20.0 * math.sqrt(2 * 20.0 / (lam * 9.6875 * 10.3125))
    assert loss[0] == loss[1] == pytest.approx(float(knife_edge_db(v)), abs=0.05)
    assert loss[0] > 40  # deep shadow at 2.4 GHz
    assert loss[2] == 0.0  # 0 -> 2 stays on the wall's side
    assert loss[3] > 40  # 1 -> 2 crosses it
    low = wall(30.0).extra_loss_db(pos, recv, send, cfg)  # below the flight altitude
    assert not low.any()
    flat = wall(60.0).extra_loss_db(pos, recv, send, TerrainConfig(enabled=True,
                                                                   model="constant"))
    np.testing.assert_array_equal(flat, [20.0, 20.0, 0.0, 20.0])


def _pair_codes(link_model: str, scene: SceneBlockage | None, steps: int = 20) -> np.ndarray:
    cfg = FlockConfig(n=2, min_degree=1, link_model=link_model)
    lm = LinkModel(cfg.link_model, 2, cfg.ts)
    lm.scene = scene
    edges = EdgeList.from_dense(~np.eye(2, dtype=bool))
    pos = np.array([[-10.0, 0.0], [10.0, 0.0]])
    codes = [lm.fates_edges(pos, t, 3, np.full(2, 48), edges).status for t in range(1, steps)]
    return np.array(codes)


@pytest.mark.parametrize("radio", [
    "calibrated:wifi",
    pytest.param("ns3:wifi", marks=pytest.mark.skipif(not backend.available(),
                                                      reason="ns-3 not installed")),
])
def test_behind_the_wall_the_pair_hears_nothing_in_the_built_in_model_and_in_ns3(radio):
    spec = f"{radio},terrain.enabled=true"
    clear = _pair_codes(spec, wall(30.0))
    assert (clear == LinkCode.DELIVERED).all()
    blocked = _pair_codes(spec, wall(60.0))
    assert (blocked == LinkCode.LOST).all()


def test_terrain_without_a_scene_or_a_link_budget_is_a_clear_error():
    with pytest.raises(ConfigError, match="needs the scene"):
        _pair_codes("calibrated:wifi,terrain.enabled=true", None, steps=2)
    with pytest.raises(ConfigError, match="without a link budget"):
        FlockConfig(link_model="terrain.enabled=true")
