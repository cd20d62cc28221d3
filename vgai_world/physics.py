"""MuJoCo double-integrator physics of the swarm, stepping exactly eq. (1).

With a constant acceleration held over one interval T_s, RK4 integrates the double integrator
exactly (its solution is a quadratic in time), so one ``mj_step`` with ``timestep = T_s`` gives
r(t+1) = r + v T_s + u T_s^2 / 2 and v(t+1) = v + u T_s up to float64 rounding.
"""

from __future__ import annotations

import mujoco
import numpy as np

from vgai_world.constants import DRONE_MASS, T_S, U_MAX
from vgai_world.scene import build_mjcf


def saturate(u: np.ndarray, limit: float = U_MAX) -> np.ndarray:
    """Clip accelerations per axis to [-limit, limit] (paper VI-A); NaN becomes 0."""
    return np.clip(np.nan_to_num(np.asarray(u, dtype=np.float64), nan=0.0), -limit, limit)


class SwarmPhysics:
    """N planar drones in one MuJoCo model; state as (N, 2) position and velocity arrays."""

    def __init__(self, n: int, ts: float = T_S, xml: str | None = None) -> None:
        self.n = n
        self.model = mujoco.MjModel.from_xml_string(xml if xml is not None else build_mjcf(n))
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


def closed_form_step(
    r: np.ndarray, v: np.ndarray, u: np.ndarray, ts: float = T_S
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (1) written out, the reference the physics is tested against."""
    return r + v * ts + u * ts**2 / 2, v + u * ts
