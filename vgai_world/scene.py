"""MJCF of the swarm: N drones on planar slide joints at fixed altitude, four cameras each.

Contract relied on by the physics, the renderer and the runtime:
- body ``drone{i}``; joints ``drone{i}_x``, ``drone{i}_y`` (slide, world axes), so
  ``qpos = qvel = [x0, y0, x1, y1, ...]`` are world positions/velocities in metres;
- actuators ``drone{i}_ux``, ``drone{i}_uy`` (motor, gear 1, unit mass), so ``ctrl`` = u;
- cameras ``drone{i}_cam{c}`` for c in CAMERA_ORDER, each 90 deg horizontal field of view,
  yaw fixed in the world frame (drones do not rotate: the paper's dynamics are translational);
- no contacts and no gravity: the dynamics are exactly the double integrator of eq. (1).
"""

from __future__ import annotations

import math

from vgai_world.constants import ALTITUDE, DRONE_MASS

CAMERA_ORDER = ("front_left", "front", "front_right", "rear")
"""Cameras in the order their views are concatenated left to right. Azimuth (counter-clockwise
from +x) of each optical axis: front_left +90, front 0, front_right -90, rear 180 degrees, so
the concatenated strip is one continuous panorama from +135 deg sweeping clockwise."""

CAMERA_YAW_DEG = {"front_left": 90.0, "front": 0.0, "front_right": -90.0, "rear": 180.0}


def camera_xyaxes(yaw_deg: float) -> str:
    """MJCF ``xyaxes`` of a level camera whose optical axis points at azimuth ``yaw_deg``."""
    th = math.radians(yaw_deg)
    return f"{math.sin(th):.9f} {-math.cos(th):.9f} 0 0 0 1"


def vertical_fov_deg(width: int, height: int, horizontal_fov_deg: float = 90.0) -> float:
    """MuJoCo's ``fovy`` that yields the given horizontal field of view at this aspect."""
    half = math.radians(horizontal_fov_deg) / 2
    return math.degrees(2 * math.atan(math.tan(half) * height / width))


def drone_body(i: int, width: int, height: int) -> str:
    fovy = vertical_fov_deg(width, height)
    cams = "\n".join(
        f'      <camera name="drone{i}_cam{c}" pos="0 0 0" xyaxes="{camera_xyaxes(CAMERA_YAW_DEG[c])}"'
        f' fovy="{fovy:.6f}"/>'
        for c in CAMERA_ORDER
    )
    return f"""    <body name="drone{i}" pos="0 0 {ALTITUDE}">
      <joint name="drone{i}_x" type="slide" axis="1 0 0"/>
      <joint name="drone{i}_y" type="slide" axis="0 1 0"/>
      <inertial pos="0 0 0" mass="{DRONE_MASS}" diaginertia="0.01 0.01 0.02"/>
      <geom type="box" size="0.06 0.06 0.03" material="body"/>
      <geom type="box" size="0.2 0.012 0.01" euler="0 0 45" material="arm"/>
      <geom type="box" size="0.2 0.012 0.01" euler="0 0 -45" material="arm"/>
{cams}
    </body>"""


def build_mjcf(n: int, width: int = 128, height: int = 72, env: str = "plain") -> str:
    """The MJCF XML string of an N-drone swarm scene."""
    bodies = "\n".join(drone_body(i, width, height) for i in range(n))
    actuators = "\n".join(
        f'    <motor name="drone{i}_u{a}" joint="drone{i}_{a}" gear="1"/>'
        for i in range(n)
        for a in ("x", "y")
    )
    return f"""<mujoco model="vgai_swarm_{n}">
  <option timestep="0.01" integrator="RK4" gravity="0 0 0">
    <flag contact="disable"/>
  </option>
  <visual>
    <global offwidth="{width}" offheight="{height}"/>
  </visual>
  <asset>
    <material name="body" rgba="0.15 0.15 0.18 1"/>
    <material name="arm" rgba="0.8 0.3 0.1 1"/>
    <material name="ground" rgba="0.35 0.5 0.3 1"/>
  </asset>
  <worldbody>
    <light directional="true" pos="0 0 100" dir="0 0 -1" castshadow="false"/>
    <geom name="ground" type="plane" size="500 500 1" material="ground" contype="0" conaffinity="0"/>
{bodies}
  </worldbody>
  <actuator>
{actuators}
  </actuator>
</mujoco>
"""
