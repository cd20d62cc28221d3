"""What a drone's four cameras see, as geometry: where a point lands in a strip (``project``),
which drones a camera can show (``visible``, the renderer's frustum culling) and which terrain
wedges a camera direction can show (``wedges_seen``). Pure numpy; ``SwarmRenderer`` calls them
with its model's numbers."""

from __future__ import annotations

import math

import numpy as np

from vgai_world.render.scene import CAMERA_ORDER, CAMERA_YAW_DEG
from vgai_world.render.terrain import TERRAIN_INNER

DRONE_RADIUS = 0.23
"""Bounding radius of the drone mesh (m), with margin, for frustum culling."""


def project(rel: np.ndarray, width: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where points at world offsets ``rel`` (M, 2) from a drone land in its strip.

    Returns (camera index into CAMERA_ORDER, column in that view in pixels from its left edge
    as a continuous coordinate in [0, width], depth along that camera's axis in metres). The
    camera is the one whose axis is nearest the bearing. Column = width/2 * (1 + right/depth):
    a 90-degree view has its focal length equal to half its width.
    """
    rel = np.atleast_2d(np.asarray(rel, dtype=np.float64))
    yaws = np.radians([CAMERA_YAW_DEG[c] for c in CAMERA_ORDER])
    fwd = rel @ np.stack([np.cos(yaws), np.sin(yaws)])  # (M, 4)
    right = rel @ np.stack([np.sin(yaws), -np.cos(yaws)])
    k = np.argmax(fwd, axis=1)
    m = np.arange(len(rel))
    depth = fwd[m, k]
    return k, width / 2 * (1 + right[m, k] / depth), depth


def visible(positions: np.ndarray, fwd: np.ndarray, near: float) -> np.ndarray:
    """(N, 4, N) bool: drone j can appear in camera k of drone i (never i itself).

    ``fwd`` (4, 2): the cameras' unit axes; ``near``: the near plane's distance (m). A drone is
    kept when its bounding sphere reaches past the near plane and inside both 45-degree side
    planes of the camera; all drones fly at the cameras' height, so the vertical planes never
    cull.
    """
    p = np.asarray(positions, dtype=np.float64)
    rel = p[None, :, :] - p[:, None, :]  # (i, j, 2)
    f = np.einsum("ijd,kd->ikj", rel, fwd)
    side = np.einsum("ijd,kd->ikj", rel, fwd[:, ::-1] * (-1.0, 1.0))
    vis = (f > near - DRONE_RADIUS) & (np.abs(side) - f < DRONE_RADIUS * math.sqrt(2))
    vis[np.arange(len(p)), :, np.arange(len(p))] = False
    return vis


def wedges_seen(positions: np.ndarray, wedges: list[tuple[int, float, float]],
                yaws: list[float]) -> list[frozenset]:
    """Per camera direction (yaws, degrees), the terrain wedges some drone's camera of it may
    see; ``wedges``: (geom id, centre azimuth, half width) in degrees.

    A wedge point is at least TERRAIN_INNER (less the chords' sagitta) from the origin,
    so seen from a drone within c of the origin its azimuth moves by at most asin(c / r):
    widen each wedge by that and intersect with the camera's 90-degree azimuth range.
    """
    every = frozenset(g for g, _, _ in wedges)
    cmax = float(np.hypot(positions[:, 0], positions[:, 1]).max()) if len(positions) else 0
    r = 0.99 * TERRAIN_INNER
    if not wedges or cmax >= 0.9 * r:
        return [every] * 4
    margin = 45.0 + math.degrees(math.asin(cmax / r)) + 0.5
    return [frozenset(g for g, c, half in wedges
                      if abs((c - yaw + 180.0) % 360.0 - 180.0) < half + margin)
            for yaw in yaws]
