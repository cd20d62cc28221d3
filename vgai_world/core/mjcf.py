"""The swarm's dynamics in MJCF, without an engine: what the physics compiles and what the
renderer's scene (vgai_world/render/scene.py) builds its drones from, so both models share one
state layout.

Contract:
- body ``drone{i}``; joints ``drone{i}_x``, ``drone{i}_y`` (slide, world axes), so
  ``qpos = qvel = [x0, y0, x1, y1, ...]`` are world positions/velocities in metres;
- actuators ``drone{i}_ux``, ``drone{i}_uy`` (motor, gear 1, unit mass), so ``ctrl`` = u;
- no contacts and no gravity: the dynamics are exactly the double integrator of eq. (1).
"""

from __future__ import annotations

from vgai_world.core.constants import ALTITUDE, DRONE_MASS


def drone_dynamics(i: int) -> str:
    """MJCF lines inside body ``drone{i}`` that define its dynamics: two slide joints and the
    inertial (explicit, so geoms added by a scene do not change the mass)."""
    return f"""      <joint name="drone{i}_x" type="slide" axis="1 0 0"/>
      <joint name="drone{i}_y" type="slide" axis="0 1 0"/>
      <inertial pos="0 0 0" mass="{DRONE_MASS}" diaginertia="0.01 0.01 0.02"/>"""


def drone_actuators(n: int) -> str:
    """The ``<actuator>`` contents: one x and one y motor per drone, in qpos order."""
    return "\n".join(
        f'    <motor name="drone{i}_u{a}" joint="drone{i}_{a}" gear="1"/>'
        for i in range(n)
        for a in ("x", "y")
    )


OPTION = """  <option timestep="0.01" integrator="RK4" gravity="0 0 0">
    <flag contact="disable"/>
  </option>"""
"""The ``<option>`` element every swarm model uses (the timestep is set again from ``ts``)."""


def physics_mjcf(n: int) -> str:
    """The MJCF of the dynamics only: N bodies at flight altitude, their joints and motors."""
    bodies = "\n".join(
        f'    <body name="drone{i}" pos="0 0 {ALTITUDE}">\n{drone_dynamics(i)}\n    </body>'
        for i in range(n))
    return f"""<mujoco model="vgai_physics_{n}">
{OPTION}
  <worldbody>
{bodies}
  </worldbody>
  <actuator>
{drone_actuators(n)}
  </actuator>
</mujoco>
"""
