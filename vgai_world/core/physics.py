"""MuJoCo double-integrator physics of the swarm, stepping exactly eq. (1).

With a constant acceleration held over one interval T_s, RK4 integrates the double integrator
exactly (its solution is a quadratic in time), so one ``mj_step`` with ``timestep = T_s`` gives
r(t+1) = r + v T_s + u T_s^2 / 2 and v(t+1) = v + u T_s up to float64 rounding.

The model is the minimal MJCF of ``vgai_world.core.mjcf`` (bodies, slide joints, motors; no
meshes, cameras, sky or terrain); its state layout is stated there.
"""

from __future__ import annotations

import copy
import functools

import mujoco
import numpy as np

from vgai_world.core.constants import DRONE_MASS
from vgai_world.core.dynamics import closed_form_step, saturate
from vgai_world.core.mjcf import physics_mjcf

__all__ = ["SwarmPhysics", "closed_form_step", "saturate"]


@functools.lru_cache(maxsize=4)
def _compiled(xml: str) -> mujoco.MjModel:
    """The MjModel of an MJCF string, compiled once per process (callers copy it)."""
    return mujoco.MjModel.from_xml_string(xml)


class SwarmPhysics:
    """N planar drones in one MuJoCo model; state as (N, 2) position and velocity arrays."""

    def __init__(self, n: int, ts: float, xml: str | None = None) -> None:
        self.n = n
        # a copy of the compiled model: compiling N bodies is superlinear in N (~3 s at
        # N = 4000, ~30 s at 10,000), copying it is ~1/30 of that, and every episode of a
        # process (eval over seeds and controllers) uses the same few models
        self.model = copy.deepcopy(_compiled(xml if xml is not None else physics_mjcf(n)))
        if self.model.nq != 2 * n or self.model.nu != 2 * n:
            raise ValueError(
                f"scene has nq={self.model.nq}, nu={self.model.nu}; expected 2*n={2 * n} of each"
            )
        self.model.opt.timestep = ts
        self.model.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
        self.data = mujoco.MjData(self.model)

    def set_state(self, positions: np.ndarray, velocities: np.ndarray) -> None:
        self.data.qpos[:] = np.asarray(positions, dtype=np.float64).reshape(-1)
        self.data.qvel[:] = np.asarray(velocities, dtype=np.float64).reshape(-1)
        self.data.ctrl[:] = 0.0
        mujoco.mj_forward(self.model, self.data)

    @property
    def positions(self) -> np.ndarray:
        return self.data.qpos.reshape(self.n, 2).copy()

    @property
    def velocities(self) -> np.ndarray:
        return self.data.qvel.reshape(self.n, 2).copy()

    def step(self, u: np.ndarray) -> np.ndarray:
        """Apply saturated accelerations u (N, 2) for one T_s; returns the applied u."""
        applied = saturate(u)
        self.data.ctrl[:] = (applied * DRONE_MASS).reshape(-1)
        mujoco.mj_step(self.model, self.data)
        return applied
