"""Procedural terrain of the 'mountain' environment: a valley with ridges on every side.

Generated in code (seeded sinusoid noise on a smoothstep bowl), nothing downloaded. The
surface is a polar mesh: a core disc under the swarm plus TERRAIN_WEDGES far wedges, so the
renderer can skip the wedges behind a camera (on llvmpipe the terrain's triangles are most of
a view's cost). Wedge w spans azimuths [w, w + 1] * 360 / TERRAIN_WEDGES degrees.
"""

from __future__ import annotations

import math

import numpy as np

TERRAIN_SIZE = 400.0
"""Outer radius of the terrain (m)."""
TERRAIN_HEIGHT = 140.0
"""Highest ridge above the lowest valley point (m); drones fly at 40 m."""
TERRAIN_BASE = -5.0
"""Height of the lowest valley point (m)."""
TERRAIN_INNER = 100.0
"""Radius of the core disc (m), always drawn; wedges lie beyond it."""
TERRAIN_WEDGES = 12
WEDGE_STEPS = 6
"""Angular subdivisions of one wedge (5 degrees each): the ridges' resolution."""
RINGS = (100.0, 135.0, 170.0, 205.0, 240.0, 275.0, 310.0, 345.0, 375.0, 400.0)
"""Radii of the wedges' vertex rings (m); the relief is out there."""
CORE_RINGS = (0.0, 50.0, 100.0)
TERRAIN_TEX = 256
"""Side of the terrain texture (px), mapped once over the terrain's bounding square."""


def _noise_terms(seed: int) -> list[tuple[float, float, float]]:
    rng = np.random.Generator(np.random.PCG64(seed))
    return [(1.5 + 1.2 * k, rng.uniform(0, 2 * np.pi), rng.uniform(0, 2 * np.pi))
            for k in range(12)]


def terrain_height(x: np.ndarray, y: np.ndarray, seed: int = 0) -> np.ndarray:
    """Terrain height (m) at world (x, y): TERRAIN_BASE in the valley up to the ridges."""
    u, v = np.asarray(x) / TERRAIN_SIZE, np.asarray(y) / TERRAIN_SIZE
    r = np.hypot(u, v)
    bowl = np.clip((r - 0.18) / 0.55, 0.0, 1.0)
    h = 0.75 * bowl**2 * (3 - 2 * bowl)  # smoothstep walls
    terms = _noise_terms(seed)
    bound = sum(1 / f for f, _, _ in terms)
    noise = sum(np.sin(f * (math.cos(th) * u + math.sin(th) * v) * np.pi + ph) / f
                for f, th, ph in terms)
    h = h + (0.12 + 0.5 * bowl) * (noise / bound + 1) / 2  # noise term in [0, 0.62]
    return TERRAIN_BASE + TERRAIN_HEIGHT * h / 1.37


def terrain_heights(res: int = 65, seed: int = 0) -> np.ndarray:
    """Heights (m) on a res x res grid over the bounding square; row 0 = +y, column 0 = -x."""
    lin = np.linspace(-TERRAIN_SIZE, TERRAIN_SIZE, res)
    x, y = np.meshgrid(lin, -lin)
    return terrain_height(x, y, seed)


def terrain_texture(size: int = TERRAIN_TEX, seed: int = 0) -> np.ndarray:
    """(size, size, 3) uint8 texture coloured by height: grass, rock, snow, plus speckle.
    Row 0 = +y, column 0 = -x (see texcoords())."""
    import cv2

    h = (terrain_heights(size, seed) - TERRAIN_BASE) / TERRAIN_HEIGHT
    rng = np.random.Generator(np.random.PCG64([seed, 1]))
    speckle = cv2.GaussianBlur(rng.normal(0, 1, (size, size)).astype(np.float32), (0, 0), 1.5)
    hn = np.clip(h + 0.04 * speckle, 0, 1)[..., None]
    grass = np.array([70, 110, 55], np.float32)
    rock = np.array([120, 105, 90], np.float32)
    snow = np.array([235, 238, 242], np.float32)
    t1 = np.clip((hn - 0.25) / 0.2, 0, 1)
    t2 = np.clip((hn - 0.62) / 0.08, 0, 1)
    col = grass * (1 - t1) + rock * t1
    col = col * (1 - t2) + snow * t2
    col *= 1 + 0.12 * speckle[..., None]
    return np.clip(col, 0, 255).astype(np.uint8)


def texcoords(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(u, v) of world points in the terrain texture (v = 0 is texture row 0, at +y)."""
    return np.column_stack([(x + TERRAIN_SIZE) / (2 * TERRAIN_SIZE),
                            (TERRAIN_SIZE - y) / (2 * TERRAIN_SIZE)])


def _normals(x: np.ndarray, y: np.ndarray, seed: int) -> np.ndarray:
    e = 1.0
    dx = (terrain_height(x + e, y, seed) - terrain_height(x - e, y, seed)) / (2 * e)
    dy = (terrain_height(x, y + e, seed) - terrain_height(x, y - e, seed)) / (2 * e)
    n = np.column_stack([-dx, -dy, np.ones_like(dx)])
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def _polar_mesh(radii: tuple[float, ...], a0: float, a1: float, steps: int, seed: int
                ) -> dict[str, np.ndarray]:
    """Grid over rings x angles (radians); a ring of radius 0 collapses to one vertex."""
    angles = np.linspace(a0, a1, steps + 1)
    closed = math.isclose(a1 - a0, 2 * math.pi)
    if closed:
        angles = angles[:-1]
    idx, pts = [], []
    for r in radii:
        row = []
        for a in angles if r > 0 else angles[:1]:
            row.append(len(pts))
            pts.append((r * math.cos(a), r * math.sin(a)))
        idx.append(row if r > 0 else row * len(angles))
    faces = []
    na = len(angles)
    for i in range(len(radii) - 1):
        for j in range(na if closed else na - 1):
            k = (j + 1) % na
            a, b, c, d = idx[i][j], idx[i][k], idx[i + 1][j], idx[i + 1][k]
            if a != b:  # counter-clockwise seen from above (angles grow counter-clockwise)
                faces.append([a, d, b])
            faces.append([a, c, d])
    xy = np.array(pts)
    z = terrain_height(xy[:, 0], xy[:, 1], seed)
    return {"vertex": np.column_stack([xy, z]), "normal": _normals(xy[:, 0], xy[:, 1], seed),
            "face": np.array(faces, dtype=int), "texcoord": texcoords(xy[:, 0], xy[:, 1])}


def wedge_azimuths(w: int) -> tuple[float, float]:
    """Azimuth range (degrees, counter-clockwise from +x) of far wedge w."""
    span = 360.0 / TERRAIN_WEDGES
    return w * span, (w + 1) * span


def terrain_meshes(seed: int = 0) -> dict[str, dict[str, np.ndarray]]:
    """name -> mesh: 'terrain_core' and 'terrain{w}' for w < TERRAIN_WEDGES. The core's outer
    ring has the wedges' vertices, so the surface has no cracks."""
    meshes = {"terrain_core": _polar_mesh(CORE_RINGS, 0.0, 2 * math.pi,
                                          TERRAIN_WEDGES * WEDGE_STEPS, seed)}
    for w in range(TERRAIN_WEDGES):
        a0, a1 = (math.radians(a) for a in wedge_azimuths(w))
        meshes[f"terrain{w}"] = _polar_mesh(RINGS, a0, a1, WEDGE_STEPS, seed)
    return meshes
