"""The MJCF contract of the scene in both environments, and the drone's shape."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from vgai_world.core.constants import ALTITUDE, T_S
from vgai_world.core.physics import SwarmPhysics
from vgai_world.render.scene import (
    CAMERA_ORDER,
    ENVIRONMENTS,
    NEAR_CLIP,
    apply_procedural_textures,
    build_mjcf,
    quadrotor_mesh,
    terrain_heights,
)


@pytest.mark.parametrize("env", ENVIRONMENTS)
def test_contract_holds_in_every_environment(env):
    n = 3
    m = mujoco.MjModel.from_xml_string(build_mjcf(n, 128, 72, env))
    apply_procedural_textures(m, env)
    assert m.nq == m.nu == 2 * n
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert np.all(m.opt.gravity == 0)
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    for i in range(n):
        for name, kind in ((f"drone{i}", mujoco.mjtObj.mjOBJ_BODY),
                           (f"drone{i}_x", mujoco.mjtObj.mjOBJ_JOINT),
                           (f"drone{i}_uy", mujoco.mjtObj.mjOBJ_ACTUATOR),
                           (f"drone{i}_shape", mujoco.mjtObj.mjOBJ_GEOM)):
            assert mujoco.mj_name2id(m, kind, name) >= 0, name
        for c in CAMERA_ORDER:
            assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, f"drone{i}_cam{c}") >= 0
    d = mujoco.MjData(m)
    d.qpos[:] = [1, 2, 3, 4, 5, 6]
    mujoco.mj_forward(m, d)
    assert np.allclose(d.xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "drone1")],
                       [3, 4, ALTITUDE])
    assert m.vis.map.znear * m.stat.extent == pytest.approx(NEAR_CLIP)
    assert m.vis.quality.offsamples == 0 and m.vis.headlight.active == 0
    assert all(m.light_castshadow == 0)


def test_horizontal_field_of_view_is_90_degrees():
    for w, h in ((128, 72), (256, 144), (16, 12)):
        m = mujoco.MjModel.from_xml_string(build_mjcf(1, w, h))
        fovy = np.radians(m.cam_fovy[0])
        assert np.degrees(2 * np.arctan(np.tan(fovy / 2) * w / h)) == pytest.approx(90.0)


def test_quadrotor_is_small_drone_sized_and_clipped_from_its_own_cameras():
    v = quadrotor_mesh()["vertex"]
    diag = 2 * np.hypot(v[:, 0], v[:, 1]).max()
    assert 0.3 <= diag <= 0.5
    # every vertex is nearer than the near clip along any camera axis: a camera never
    # sees its own drone
    assert np.abs(v[:, :2]).max() < NEAR_CLIP


def test_terrain_has_a_valley_and_ridges():
    h = terrain_heights(65)
    c = h.shape[0] // 2
    assert h[c - 4:c + 5, c - 4:c + 5].max() < ALTITUDE - 15  # the swarm flies over a valley
    # ridges rise above the flight altitude on every side (inside the terrain's disc)
    ring = [h[8, c], h[-9, c], h[c, 8], h[c, -9]]
    assert min(ring) > ALTITUDE + 20, ring
    assert np.array_equal(h, terrain_heights(65))  # generated, deterministic


def test_unknown_environment_is_rejected():
    with pytest.raises(ValueError, match="plain"):
        build_mjcf(2, env="moon")


@pytest.mark.parametrize("env", ENVIRONMENTS)
def test_scene_and_physics_models_share_the_state_layout(env):
    """The physics compiles its own minimal model; the scene's drones must mean the same qpos,
    ctrl and dynamics, so the renderer can draw the physics' positions."""
    n = 4
    scene = mujoco.MjModel.from_xml_string(build_mjcf(n, 64, 36, env))
    phys = SwarmPhysics(n, T_S).model

    def names(m, obj, count):
        return [mujoco.mj_id2name(m, obj, k) for k in range(count)]

    for obj, count in ((mujoco.mjtObj.mjOBJ_JOINT, "njnt"), (mujoco.mjtObj.mjOBJ_ACTUATOR, "nu")):
        assert names(scene, obj, getattr(scene, count)) == names(phys, obj, getattr(phys, count))
    assert np.array_equal(scene.jnt_qposadr, phys.jnt_qposadr)
    drones = [mujoco.mj_name2id(scene, mujoco.mjtObj.mjOBJ_BODY, f"drone{i}") for i in range(n)]
    assert np.array_equal(scene.body_mass[drones], phys.body_mass[1:])
    assert np.array_equal(scene.actuator_gear, phys.actuator_gear)
    # the physics model carries no cameras, geoms, textures or lights
    assert phys.ncam == phys.ngeom == phys.ntex == phys.nlight == phys.nmesh == 0
