"""MJCF of the swarm: N drones on planar slide joints at fixed altitude, four cameras each.

Contract relied on by the renderer:
- bodies, joints and actuators exactly as the physics' own model (``drone_dynamics`` and
  ``drone_actuators`` of vgai_world/core/mjcf.py), so ``qpos = [x0, y0, x1, y1, ...]``
  means the same in both and the renderer sets the physics' positions directly;
- cameras ``drone{i}_cam{c}`` for c in CAMERA_ORDER, each 90 deg horizontal field of view,
  yaw fixed in the world frame (drones do not rotate: the paper's dynamics are translational);
- geoms ``drone{i}_shape`` (dark fuselage and arms) and ``drone{i}_guards`` (light rotor
  guards and sensor pod), untextured meshes: two cheap draw calls per drone (DRONE_PARTS).

Rendering choices (see docs/RENDERING.md): on llvmpipe the cost is geometry, draw calls and
textures, so the ground is a coarse plane, each drone is two untextured low-poly meshes, there
are no shadows and no headlight (world-fixed lights, so every camera sees the same lighting),
and multisampling is off. The near clipping plane sits at NEAR_CLIP so a camera never sees
its own drone.
"""

from __future__ import annotations

import math

import numpy as np

from vgai_world.core.constants import ALTITUDE
from vgai_world.core.mjcf import OPTION, drone_actuators, drone_dynamics
from vgai_world.render.terrain import (
    TERRAIN_TEX,
    terrain_heights,  # noqa: F401  (re-exported)
    terrain_meshes,
    terrain_texture,
)

CAMERA_ORDER = ("front_left", "front", "front_right", "rear")
"""Cameras in the order their views are concatenated left to right. Azimuth (counter-clockwise
from +x) of each optical axis: front_left +90, front 0, front_right -90, rear 180 degrees, so
the concatenated strip is one continuous panorama from +135 deg sweeping clockwise."""

CAMERA_YAW_DEG = {"front_left": 90.0, "front": 0.0, "front_right": -90.0, "rear": 180.0}

ENVIRONMENTS = ("plain", "mountain")
"""'plain': sky and a flat, coarsely textured ground. 'mountain': a valley of procedural
terrain (vgai_world/render/terrain.py) rising to ridges on every side, textured by height; its far
part is TERRAIN_WEDGES mesh geoms ``terrain{w}`` that the renderer culls per camera."""

ARM = 0.15
"""Centre-to-rotor distance of the quadrotor (m); rotor guards of radius ROTOR make it 0.42 m
across diagonally, 0.33 m along the axes."""
ROTOR = 0.06
NEAR_CLIP = 0.2
"""Near clipping distance of every camera (m). The own drone reaches at most ARM/sqrt(2) +
ROTOR = 0.166 m along any camera axis, so it is clipped away; a neighbour nearer than this
overlaps the drone physically anyway."""
EXTENT = 100.0
"""Model extent (m) fixed explicitly: MuJoCo scales znear/zfar by it."""
FAR_CLIP = 1000.0

SKY_COLOR = {"plain": (0.55, 0.72, 0.92), "mountain": (0.64, 0.75, 0.88)}
"""Colour the sky shows (0-1 RGB) in each environment, exactly and uniformly: a 1-texel texture
on a white material with emission 1, which saturates the lighting to white (texture x 1)."""


def camera_xyaxes(yaw_deg: float) -> str:
    """MJCF ``xyaxes`` of a level camera whose optical axis points at azimuth ``yaw_deg``."""
    th = math.radians(yaw_deg)
    return f"{math.sin(th):.9f} {-math.cos(th):.9f} 0 0 0 1"


def vertical_fov_deg(width: int, height: int, horizontal_fov_deg: float = 90.0) -> float:
    """MuJoCo's ``fovy`` that yields the given horizontal field of view at this aspect."""
    half = math.radians(horizontal_fov_deg) / 2
    return math.degrees(2 * math.atan(math.tan(half) * height / width))


# ---------------------------------------------------------------- drone mesh

def _box(cx: float, cy: float, cz: float, hx: float, hy: float, hz: float, yaw: float
         ) -> tuple[list, list, list]:
    """A box as 6 separate quads (own vertices per face, so shading stays flat)."""
    c, s = math.cos(yaw), math.sin(yaw)

    def w(x: float, y: float, z: float) -> list[float]:
        return [cx + c * x - s * y, cy + s * x + c * y, cz + z]

    verts, norms, faces = [], [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            n = [0.0, 0.0, 0.0]
            n[axis] = sign
            u_ax, v_ax = [(1, 2), (2, 0), (0, 1)][axis]
            half = (hx, hy, hz)
            base = len(verts)
            for du, dv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                p = [0.0, 0.0, 0.0]
                p[axis] = sign * half[axis]
                p[u_ax] = du * half[u_ax]
                p[v_ax] = dv * half[v_ax]
                verts.append(w(*p))
                norms.append([c * n[0] - s * n[1], s * n[0] + c * n[1], n[2]])
            quad = [base, base + 1, base + 2, base, base + 2, base + 3]
            if sign < 0:  # keep counter-clockwise winding seen from outside
                quad = [base, base + 2, base + 1, base, base + 3, base + 2]
            faces += [quad[:3], quad[3:]]
    return verts, norms, faces


def _disc(cx: float, cy: float, cz: float, r: float, hz: float, sides: int
          ) -> tuple[list, list, list]:
    """A low-poly rotor disc: a ``sides``-gon prism."""
    verts, norms, faces = [], [], []
    ang = [2 * math.pi * k / sides for k in range(sides)]
    for sign in (-1.0, 1.0):  # caps
        base = len(verts)
        verts.append([cx, cy, cz + sign * hz])
        norms.append([0.0, 0.0, sign])
        for a in ang:
            verts.append([cx + r * math.cos(a), cy + r * math.sin(a), cz + sign * hz])
            norms.append([0.0, 0.0, sign])
        for k in range(sides):
            a, b = base + 1 + k, base + 1 + (k + 1) % sides
            faces.append([base, a, b] if sign > 0 else [base, b, a])
    for k in range(sides):  # rim
        a0, a1 = ang[k], ang[(k + 1) % sides]
        mid = (a0 + a1) / 2 if k + 1 < sides else (a0 + a1 + 2 * math.pi) / 2
        n = [math.cos(mid), math.sin(mid), 0.0]
        base = len(verts)
        for a, z in ((a0, -hz), (a1, -hz), (a1, hz), (a0, hz)):
            verts.append([cx + r * math.cos(a), cy + r * math.sin(a), cz + z])
            norms.append(n)
        faces += [[base, base + 1, base + 2], [base, base + 2, base + 3]]
    return verts, norms, faces


DRONE_PARTS = {"shape": (0.12, 0.12, 0.14), "guards": (0.85, 0.85, 0.80)}
"""The mesh geoms ``drone{i}_{part}`` of each drone and their colours: dark fuselage and arms,
light rotor guards and sensor pod. Untextured: on llvmpipe one two-tone textured mesh per drone
cost ~25 ms more per N = 50 step (a quarter of it) than these two plain meshes."""


def quadrotor_meshes() -> dict[str, dict[str, np.ndarray]]:
    """part -> vertices, normals, faces of one quadrotor, 0.42 m across diagonally."""
    d = ARM / math.sqrt(2)
    # Chunky on purpose: the cameras fly at the drones' height and see them edge-on, so a
    # part thinner than ~4 cm falls between pixel rows at 72 x 128 beyond a metre or so.
    parts = {"shape": [_box(0, 0, 0, 0.06, 0.05, 0.035, 0.0),            # fuselage
                       # two crossing arms rotor to rotor: 2 boxes instead of 4
                       _box(0, 0, 0.0, ARM, 0.012, 0.015, math.pi / 4),
                       _box(0, 0, 0.0, ARM, 0.012, 0.015, -math.pi / 4)],
             "guards": [_box(0.05, 0, 0.04, 0.02, 0.02, 0.01, 0.0)]}      # pod: the front
    for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1)):
        parts["guards"].append(_disc(sx * d, sy * d, 0.01, ROTOR, 0.02, 6))  # rotor guard
    out = {}
    for name, pieces in parts.items():
        verts, norms, faces = [], [], []
        for v, n, f in pieces:
            off = len(verts)
            verts += v
            norms += n
            faces += [[off + a for a in tri] for tri in f]
        out[name] = {"vertex": np.array(verts), "normal": np.array(norms),
                     "face": np.array(faces, dtype=int)}
    return out


def quadrotor_mesh() -> dict[str, np.ndarray]:
    """All parts of the quadrotor as one vertex/face set (body frame)."""
    parts = list(quadrotor_meshes().values())
    offsets = np.cumsum([0] + [len(p["vertex"]) for p in parts[:-1]])
    return {"vertex": np.concatenate([p["vertex"] for p in parts]),
            "normal": np.concatenate([p["normal"] for p in parts]),
            "face": np.concatenate([p["face"] + o for p, o in zip(parts, offsets, strict=True)])}


SKY_RADIUS = 800.0
"""Half-width of the sky box (m): inside FAR_CLIP, beyond the terrain; the swarm moves metres."""
SKY_BOTTOM, SKY_TOP = -300.0, 700.0


def sky_mesh() -> dict[str, np.ndarray]:
    """A box of four walls and a ceiling seen from inside (faces wound inwards), 10 triangles,
    one flat colour (SKY_COLOR).

    It replaces MuJoCo's skybox, which on llvmpipe costs more per view than all the drones
    and the ground together (a finely tessellated cylinder with a cube-map lookup per pixel);
    a dome costs its triangles again in every view.
    """
    r = SKY_RADIUS
    corners = [(r, r), (-r, r), (-r, -r), (r, -r)]
    verts, faces = [], []
    for k in range(4):  # walls
        (x0, y0), (x1, y1) = corners[k], corners[(k + 1) % 4]
        b = len(verts)
        verts += [[x0, y0, SKY_BOTTOM], [x1, y1, SKY_BOTTOM], [x1, y1, SKY_TOP], [x0, y0, SKY_TOP]]
        faces += [[b, b + 2, b + 1], [b, b + 3, b + 2]]
    b = len(verts)
    verts += [[x, y, SKY_TOP] for x, y in corners]
    faces += [[b, b + 2, b + 1], [b, b + 3, b + 2]]
    v = np.array(verts)
    return {"vertex": v, "normal": np.tile([0.0, 0.0, 1.0], (len(v), 1)),
            "face": np.array(faces, dtype=int)}


def _fmt(a: np.ndarray, prec: int = 4) -> str:
    if a.dtype.kind == "i":
        return " ".join(str(int(x)) for x in a.ravel())
    return " ".join(f"{x:.{prec}f}" for x in a.ravel())


def apply_procedural_textures(model, env: str, seed: int = 0) -> None:
    """Write code-generated texture pixels into a compiled model (before any MjrContext).

    MJCF cannot carry pixel data inline, so the XML declares the terrain texture with the
    right size and this fills it; the physics never needs it.
    """
    import mujoco

    def put(name: str, pixels: np.ndarray) -> None:
        tid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TEXTURE, name)
        adr, w, h = model.tex_adr[tid], model.tex_width[tid], model.tex_height[tid]
        if pixels.shape != (h, w, 3) or model.tex_nchannel[tid] != 3:
            raise RuntimeError(f"texture {name!r}: model has {h}x{w}, code made {pixels.shape}")
        model.tex_data[adr:adr + w * h * 3] = pixels.reshape(-1)

    if env == "mountain":
        put("terrain", terrain_texture(TERRAIN_TEX, seed))


# ---------------------------------------------------------------- MJCF

def drone_body(i: int, width: int, height: int) -> str:
    fovy = vertical_fov_deg(width, height)
    cams = "\n".join(
        f'      <camera name="drone{i}_cam{c}" pos="0 0 0"'
        f' xyaxes="{camera_xyaxes(CAMERA_YAW_DEG[c])}" fovy="{fovy:.6f}"/>'
        for c in CAMERA_ORDER
    )
    geoms = "\n".join(
        f'      <geom name="drone{i}_{part}" type="mesh" mesh="quadrotor_{part}" '
        f'material="drone_{part}" contype="0" conaffinity="0"/>' for part in DRONE_PARTS)
    return f"""    <body name="drone{i}" pos="0 0 {ALTITUDE}">
{drone_dynamics(i)}
{geoms}
{cams}
    </body>"""


def _environment(env: str) -> tuple[str, str]:
    """(assets, worldbody geoms) of an environment."""
    if env == "plain":
        assets = """    <texture name="ground" type="2d" builtin="checker" rgb1="0.36 0.52 0.30"
             rgb2="0.42 0.58 0.34" width="64" height="64"/>
    <material name="ground" texture="ground" texrepeat="80 80"/>"""
        # size[2] is MuJoCo's grid spacing: a fine grid costs more than all the pixels; the
        # lighting is directional, so 2 x 2 quads shade the same as any finer grid.
        world = (f'    <geom name="ground" type="plane" size="{SKY_RADIUS} {SKY_RADIUS} '
                 f'{SKY_RADIUS}" material="ground" contype="0" conaffinity="0"/>')
        return assets, world
    if env == "mountain":
        meshes = terrain_meshes()
        assets = "\n".join(
            f'    <mesh name="{name}" inertia="shell" vertex="{_fmt(m["vertex"], 2)}"\n'
            f'          normal="{_fmt(m["normal"], 3)}" texcoord="{_fmt(m["texcoord"])}"\n'
            f'          face="{_fmt(m["face"])}"/>' for name, m in meshes.items())
        assets += f"""
    <texture name="terrain" type="2d" builtin="flat" rgb1="0.4 0.5 0.3"
             width="{TERRAIN_TEX}" height="{TERRAIN_TEX}"/>
    <material name="terrain" texture="terrain" specular="0"/>"""
        # the core disc is "ground"; the far wedges terrain{w} may be culled per camera
        world = "\n".join(
            f'    <geom name="{"ground" if name == "terrain_core" else name}" type="mesh" '
            f'mesh="{name}" material="terrain" contype="0" conaffinity="0"/>' for name in meshes)
        return assets, world
    raise ValueError(f"env={env!r}: unknown environment; use one of {ENVIRONMENTS}")


def blocking_mjcf(env: str) -> str:
    """The MJCF of an environment's static geometry alone (no drones, no sky): what can block
    a radio link's line of sight (``core/links/terrain.py``)."""
    assets, world = _environment(env)
    return (f'<mujoco model="vgai_{env}_radio">\n  <asset>\n{assets}\n  </asset>\n'
            f'  <worldbody>\n{world}\n  </worldbody>\n</mujoco>\n')


def use_radio_scene(terrain_enabled: bool, env: str | None) -> None:
    """With ``link_model.terrain`` on, make ``env``'s geometry the scene that blocks this
    process's radio (``links.terrain.set_scene``); a no-op otherwise."""
    if terrain_enabled:
        from vgai_world.core.links.terrain import SceneBlockage, set_scene

        set_scene(SceneBlockage(blocking_mjcf(env or "plain")))


def build_mjcf(n: int, width: int = 128, height: int = 72, env: str = "plain") -> str:
    """The MJCF XML string of an N-drone swarm scene in environment ``env``.

    ``width``/``height`` are one camera's image size (they set the cameras' vertical FOV so
    the horizontal FOV is 90 deg, and the default offscreen buffer). For 'mountain', call
    ``apply_procedural_textures(model, env)`` on the compiled model before rendering.
    """
    env_assets, env_world = _environment(env)
    sky = sky_mesh()
    drone_assets = "\n".join(
        f'    <mesh name="quadrotor_{part}" vertex="{_fmt(m["vertex"])}"\n'
        f'          normal="{_fmt(m["normal"])}" face="{_fmt(m["face"])}"/>\n'
        f'    <material name="drone_{part}" rgba="{" ".join(map(str, DRONE_PARTS[part]))} 1" '
        f'specular="0.3" shininess="0.3"/>' for part, m in quadrotor_meshes().items())
    bodies = "\n".join(drone_body(i, width, height) for i in range(n))
    return f"""<mujoco model="vgai_swarm_{n}_{env}">
{OPTION}
  <statistic extent="{EXTENT}" center="0 0 {ALTITUDE}"/>
  <visual>
    <global offwidth="{width}" offheight="{height}"/>
    <quality offsamples="0" shadowsize="0"/>
    <map znear="{NEAR_CLIP / EXTENT}" zfar="{FAR_CLIP / EXTENT}"/>
    <headlight active="0"/>
  </visual>
  <asset>
{drone_assets}
    <mesh name="sky" inertia="shell" vertex="{_fmt(sky['vertex'], 2)}"
          normal="{_fmt(sky['normal'])}" face="{_fmt(sky['face'])}"/>
    <texture name="sky" type="2d" builtin="flat" width="1" height="1"
             rgb1="{" ".join(str(c) for c in SKY_COLOR[env])}"/>
    <material name="sky" texture="sky" emission="1" specular="0" rgba="1 1 1 1"/>
{env_assets}
  </asset>
  <worldbody>
    <light name="sun" directional="true" pos="0 0 200" dir="0.3 0.2 -1" castshadow="false"
           diffuse="0.7 0.7 0.7" ambient="0.35 0.35 0.35" specular="0.2 0.2 0.2"/>
    <light name="fill" directional="true" pos="0 0 200" dir="-0.3 -0.2 0.4" castshadow="false"
           diffuse="0.25 0.25 0.25" specular="0 0 0"/>
    <geom name="sky" type="mesh" mesh="sky" material="sky" contype="0" conaffinity="0"/>
{env_world}
{bodies}
  </worldbody>
  <actuator>
{drone_actuators(n)}
  </actuator>
</mujoco>
"""
