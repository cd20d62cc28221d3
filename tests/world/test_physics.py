"""The MuJoCo physics integrates eq. (1) exactly and saturates actions."""

import numpy as np

from vgai_world.core.constants import T_S
from vgai_world.core.physics import SwarmPhysics, closed_form_step, saturate


def test_mujoco_matches_closed_form_over_many_steps():
    rng = np.random.default_rng(1)
    n = 7
    phys = SwarmPhysics(n, T_S)
    r = rng.uniform(-3, 3, (n, 2))
    v = rng.uniform(-3, 3, (n, 2))
    phys.set_state(r, v)
    for _ in range(200):
        u = rng.uniform(-30, 30, (n, 2))
        phys.step(u)
        r, v = closed_form_step(r, v, u, T_S)
        np.testing.assert_allclose(phys.positions, r, rtol=0, atol=1e-12)
        np.testing.assert_allclose(phys.velocities, v, rtol=0, atol=1e-12)


def test_constant_acceleration_is_exact_quadratic():
    phys = SwarmPhysics(2, T_S)
    phys.set_state(np.zeros((2, 2)), np.array([[1.0, 0.0], [0.0, -2.0]]))
    u = np.array([[3.0, -1.0], [0.5, 2.0]])
    for _ in range(50):
        phys.step(u)
    t = 50 * 0.01
    expect = np.array([[1.0, 0.0], [0.0, -2.0]]) * t + u * t**2 / 2
    np.testing.assert_allclose(phys.positions, expect, atol=1e-12)


def test_saturation_clips_per_axis_and_applies_clipped_action():
    u = np.array([[100.0, -100.0], [29.0, np.nan]])
    np.testing.assert_array_equal(saturate(u), [[30.0, -30.0], [29.0, 0.0]])
    phys = SwarmPhysics(2, T_S)
    phys.set_state(np.zeros((2, 2)), np.zeros((2, 2)))
    applied = phys.step(u)
    np.testing.assert_allclose(phys.velocities, applied * 0.01, atol=1e-14)
