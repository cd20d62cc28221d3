"""Fast offscreen rendering of every drone's four camera views with MuJoCo's own renderer.

One GL context and one offscreen framebuffer hold all N x 4 views of a step as viewports
(agent i's strip is row i, cameras left to right in CAMERA_ORDER); each viewport is one
``mjr_render`` and the whole step is one ``mjr_readPixels``, so nothing waits for the
rasteriser until the end. Each viewport draws only what its camera can see:

- drones: the scene's drone geoms are slots, filled per viewport with the drones whose
  bounding sphere reaches into the camera's 90-degree wedge, and ``scn.ngeom`` is cut to the
  static geoms plus those slots (all drones look alike and never rotate, so a slot differs
  from another only in its position);
- terrain: each camera direction has its own scene, holding only the terrain wedges its
  cameras can see;
- sky: not drawn at all; it is one flat colour, put into the undrawn (black) pixels after
  read-back.

All of it is conservative, so the pixels are those of one ``mujoco.Renderer`` per camera up to
sub-pixel edge shifts from the viewport offsets (tests/world/test_render.py checks this).

Several drawing threads (``threads``, default ``glenv.render_threads()``): the agents of a pass
are cut into contiguous chunks, one per thread; this thread draws the first, and each other
chunk goes to a drawing process with a renderer of its own (``draw_process.DrawWorker``: MuJoCo, GL
context, model, scenes; the pixels come back through shared memory), which draws it into the
same viewports, at the same framebuffer rows, as a single thread would, so the pixels are the
same bits whatever the thread count (tested). Processes, not threads: two threads' concurrent
``mjr_render`` calls on two GL contexts of one process crashed (llvmpipe) every few thousand
steps.
The GL backend follows MUJOCO_GL, defaulted by ``vgai_world/render/glenv.py`` (docs/RENDERING.md).
"""

from __future__ import annotations

import ctypes
import logging
import math
import os
import time
from collections.abc import Sequence

import mujoco  # after vgai_world/render/glenv.py, which the package import runs first
import numpy as np

from vgai_world.core.config import FlockConfig
from vgai_world.core.timing import PhaseTimes
from vgai_world.render import camera_geometry, pixels
from vgai_world.render.camera_geometry import DRONE_RADIUS, project
from vgai_world.render.draw_process import DrawWorker
from vgai_world.render.glenv import gl_context_class, render_threads
from vgai_world.render.render_config import PRESETS, RenderConfig
from vgai_world.render.scene import (
    CAMERA_ORDER,
    CAMERA_YAW_DEG,
    DRONE_PARTS,
    apply_procedural_textures,
    build_mjcf,
)
from vgai_world.render.terrain import TERRAIN_WEDGES, wedge_azimuths

log = logging.getLogger(__name__)

MAX_FRAMEBUFFER = 16384
"""Cap on the offscreen framebuffer's height (px); more agents than fit take several passes."""

MIN_AGENTS_PER_THREAD = 8
"""Fewest agents a drawing thread is given: below it a chunk's set-up costs more than it saves."""


class SwarmRenderer:
    """Renders all drones' camera strips of an N-drone swarm; use as a context manager.

    ``render(positions)`` -> (N, H, 4W) uint8 if gray else (N, H, 4W, 3), views in
    CAMERA_ORDER; ``render_agent(positions, i)`` -> one strip (H, 4W[, 3]).
    """

    def __init__(self, n: int, rc: RenderConfig | None = None, threads: int | None = None
                 ) -> None:
        self.n, self.rc = n, rc or RenderConfig()
        h, w = self.rc.height, self.rc.width
        self.model = mujoco.MjModel.from_xml_string(build_mjcf(n, w, h, self.rc.env))
        apply_procedural_textures(self.model, self.rc.env)
        self._gl = gl_context_class()(4 * w, h)
        self._gl.make_current()
        from OpenGL import GL

        max_fb = min(int(GL.glGetIntegerv(GL.GL_MAX_RENDERBUFFER_SIZE)), MAX_FRAMEBUFFER)
        # Agents per pass: all of them if the framebuffer allows (one readback per step).
        self.rows = max(1, min(n, max_fb // h))
        self.model.vis.global_.offwidth = 4 * w
        self.model.vis.global_.offheight = self.rows * h
        self._con = mujoco.MjrContext(self.model, mujoco.mjtFontScale.mjFONTSCALE_100)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        self._data = mujoco.MjData(self.model)
        self._init_ids()
        # One scene per camera direction, each with the static geoms that direction can see
        # (terrain wedges behind it are left out), then the drone slots.
        self._scenes = [mujoco.MjvScene(self.model, maxgeom=self.model.ngeom + 8)
                        for _ in CAMERA_ORDER]
        self._layouts: list[tuple[int, np.ndarray]] = [(0, np.zeros((0, 3), np.float32))] * 4
        self._seen: list[frozenset | None] = [None] * 4
        self._slot_segids: list[np.ndarray] = [np.zeros(0, np.int64)] * 4
        self._rgb = np.empty((self.rows * h, 4 * w, 3), np.uint8)
        self._gray = np.empty((self.rows * h, 4 * w), np.uint8)
        self._init_sky()
        self._degrade_calls = 0
        self.threads = max(1, min(threads or render_threads(), self.rows))
        """Drawing threads: this one and ``threads - 1`` drawing processes (``DrawWorker``,
        started on the first pass that has ``MIN_AGENTS_PER_THREAD`` agents for two)."""
        self._workers: list[DrawWorker] = []
        self._broken = False
        """A worker failed: draw with the ones left (none: this thread alone)."""
        self.phases = PhaseTimes()
        """This thread's wall time in ``draw`` (scene set-up and ``mjr_render`` calls),
        ``read-back``, ``convert`` (gray, sky, flip), ``degrade`` and ``threads`` (waiting for
        the other drawing threads' chunks)."""
        log.info("SwarmRenderer: n=%d, %dx%d per camera, env=%s, gray=%s, backend=%s, "
                 "%s, %d agents per pass, %d drawing threads", n, h, w, self.rc.env,
                 self.rc.gray, os.environ.get("MUJOCO_GL", "egl"),
                 GL.glGetString(GL.GL_RENDERER).decode(), self.rows, self.threads)

    def _init_ids(self) -> None:
        m = self.model
        self._gid = np.array([[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"drone{i}_{part}")
                               for part in DRONE_PARTS] for i in range(self.n)])  # (N, parts)
        self._camid = np.array([[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA,
                                                   f"drone{i}_cam{c}") for c in CAMERA_ORDER]
                                for i in range(self.n)])
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._cam.fixedcamid = 0
        self._yaw = [CAMERA_YAW_DEG[c] for c in CAMERA_ORDER]
        self._fwd = np.array([[math.cos(math.radians(a)), math.sin(math.radians(a))]
                              for a in self._yaw])  # (4, 2)
        self._wedges = []  # (geom id, centre azimuth, half width), degrees
        for w in range(TERRAIN_WEDGES):
            g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"terrain{w}")
            if g >= 0:
                a0, a1 = wedge_azimuths(w)
                self._wedges.append((g, (a0 + a1) / 2, (a1 - a0) / 2))

    def _init_sky(self) -> None:
        """The sky is not drawn; undrawn pixels become its colour after read-back
        (``pixels.sky_tables``)."""
        self._sky, self._lut_rgb, self._lut_gray = pixels.sky_tables(self.model)

    def wedges_seen(self, positions: np.ndarray) -> list[frozenset]:
        """Per camera direction, the terrain wedges some drone's camera of it may see
        (``camera_geometry.wedges_seen``)."""
        return camera_geometry.wedges_seen(positions, self._wedges, self._yaw)

    def _scene(self, k: int, seen: frozenset) -> tuple[mujoco.MjvScene, int, list]:
        """Scene of camera direction k with these wedges (rebuilt only when they change)."""
        scn = self._scenes[k]
        if self._seen[k] != seen:
            m = self.model
            hidden = [g for g, _, _ in self._wedges if g not in seen]
            hidden += [self._sky] if self._lut_rgb is not None else []
            old = m.geom_group[hidden].copy()
            m.geom_group[hidden] = 3  # a group MjvOption hides by default
            try:
                mujoco.mjv_updateScene(m, self._data, mujoco.MjvOption(), None, self._cam,
                                       mujoco.mjtCatBit.mjCAT_ALL, scn)
            finally:
                m.geom_group[hidden] = old
            self._layouts[k] = self._layout(scn)
            # segids of the drone slots (what a segmentation pass colours them by), read now
            # while scn.ngeom still covers every slot
            self._slot_segids[k] = np.array([g.segid for g in
                                             scn.geoms[self._layouts[k][0]:scn.ngeom]])
            self._seen[k] = seen
        return scn, *self._layouts[k]

    def _layout(self, scn: mujoco.MjvScene) -> tuple[int, np.ndarray]:
        """(number of static geoms, a live (slots x parts, 3) view of the drone slots'
        positions): after the static geoms come the drones' part geoms, drone by drone, parts in
        DRONE_PARTS order."""
        drones = set(self._gid.ravel().tolist())
        geoms = scn.geoms[:scn.ngeom]
        kinds = [g.objtype == mujoco.mjtObj.mjOBJ_GEOM and g.objid in drones for g in geoms]
        nstatic = kinds.index(True)
        if [g.objid for g in geoms[nstatic:]] != self._gid.ravel().tolist():
            raise RuntimeError("scene layout changed: expected static geoms, then the drones")
        return nstatic, _geom_positions(scn)[nstatic:scn.ngeom]

    def visible(self, positions: np.ndarray) -> np.ndarray:
        """(N, 4, N) bool: drone j can appear in camera k of drone i, never i itself
        (``camera_geometry.visible``)."""
        near = self.model.vis.map.znear * self.model.stat.extent
        return camera_geometry.visible(positions, self._fwd, near)

    def _draw(self, positions: np.ndarray, agents: list[int],
              shown: list[list[np.ndarray]] | None = None, base: int = 0) -> np.ndarray:
        """Render the strips of ``agents`` (at most self.rows - base) in one pass: the
        (k*H, 4W, 3) RGB buffer as GL reads it, bottom row first (agent order and images
        upside down). The agents take the framebuffer's row blocks ``base`` .. ``base + k - 1``
        (from the bottom; a drawing thread's chunk sits where one thread would draw it).
        ``shown``, if given, receives per camera direction k and agent row r the drones put
        into the slots of that viewport (``labels`` decodes slot ids with it)."""
        h, w = self.rc.height, self.rc.width
        p = np.asarray(positions, dtype=np.float64)
        vis = self.visible(p)
        m, d = self.model, self._data
        # MuJoCo's own kinematics place cameras and geoms, so every number matches what one
        # mujoco.Renderer per camera would use, to the last bit.
        d.qpos[:] = p.reshape(-1)
        mujoco.mj_kinematics(m, d)
        mujoco.mj_camlight(m, d)
        world = d.geom_xpos[self._gid].astype(np.float32)  # (N, parts, 3), as mjvGeom holds it
        npart = self._gid.shape[1]
        con, cam = self._con, self._cam
        rows = len(agents)
        t0 = time.perf_counter()
        seen = self.wedges_seen(p)
        self._gl.make_current()
        for k in range(4):
            scn, nstatic, slot_pos = self._scene(k, seen[k])
            for r, i in enumerate(agents):
                cam.fixedcamid = self._camid[i, k]
                mujoco.mjv_updateCamera(m, d, cam, scn)
                js = np.flatnonzero(vis[i, k])
                if shown is not None:
                    shown[k].append(js)
                # slot s (npart geoms) shows drone j = js[s]
                slot_pos[:npart * len(js)] = world[js].reshape(-1, 3)
                scn.ngeom = nstatic + npart * len(js)
                # GL rows count from the bottom: agent r goes to row block base+rows-1-r
                mujoco.mjr_render(mujoco.MjrRect(k * w, (base + rows - 1 - r) * h, w, h), scn,
                                  con)
        buf = self._rgb[: rows * h]
        t1 = time.perf_counter()
        mujoco.mjr_readPixels(buf, None, mujoco.MjrRect(0, base * h, 4 * w, rows * h), con)
        self.phases.add("draw", t1 - t0)
        self.phases.add("read-back", time.perf_counter() - t1)
        return buf

    def _convert(self, buf: np.ndarray, out: np.ndarray) -> None:
        """The read-back buffer into ``out`` (contiguous, top-down): flipped, gray or RGB
        (``pixels.to_strips``)."""
        t0 = time.perf_counter()
        pixels.to_strips(buf, out, self._gray[: len(buf)] if self.rc.gray else None,
                         self._lut_gray, self._lut_rgb)
        self.phases.add("convert", time.perf_counter() - t0)

    def _degrade(self, out: np.ndarray) -> None:
        """Degrade the pass's strips in ``out`` (one noise frame per pass)."""
        if self.rc.degrade == "none":
            return
        from vgai_world.render.degrade import degrade

        # per strip: (k*H, 4W[, 3]) rows of k agents -> (k, H, 4W[, 3]), so that the blur
        # never mixes two agents' images
        with self.phases.time("degrade"):
            strips = out.reshape(-1, self.rc.height, *out.shape[1:])
            strips[...] = degrade(strips, self.rc.degrade, self.rc.degrade_seed,
                                  self._degrade_calls)
        self._degrade_calls += 1

    def _shape(self, k: int) -> tuple[int, ...]:
        h, w = self.rc.height, self.rc.width
        return (k, h, 4 * w) if self.rc.gray else (k, h, 4 * w, 3)

    def render(self, positions: np.ndarray) -> np.ndarray:
        """Camera strips of all drones at ``positions`` (N, 2): a new uint8 array."""
        p = np.asarray(positions, dtype=np.float64)
        if p.shape != (self.n, 2):
            raise ValueError(f"positions shape {p.shape}; this renderer has n={self.n}")
        h = self.rc.height
        out = np.empty(self._shape(self.n), np.uint8)
        flat = out.reshape(self.n * h, *out.shape[2:])
        for a in range(0, self.n, self.rows):
            agents = list(range(a, min(self.n, a + self.rows)))
            block = flat[a * h:(a + len(agents)) * h]
            self._draw_pass(p, agents, block)
            self._degrade(block)
        return out

    def _draw_pass(self, p: np.ndarray, agents: list[int], out: np.ndarray) -> None:
        """One pass's strips into ``out``: chunk 0 drawn here, the others by the workers (at
        least ``MIN_AGENTS_PER_THREAD`` agents each). A worker that fails is dropped, its chunk
        drawn here, and the renderer goes on with the others (logged once)."""
        k = len(agents)
        parts = min(1 + len(self._workers) if self._broken else self.threads,
                    max(1, k // MIN_AGENTS_PER_THREAD))
        cuts = np.linspace(0, k, parts + 1).round().astype(int)
        chunks = [(int(c0), int(c1)) for c0, c1 in zip(cuts[:-1], cuts[1:], strict=True)]
        h = self.rc.height
        if len(chunks) > 1 and not self._workers and not self._broken:
            shape = (self.rows * h, *out.shape[1:])
            self._workers = [DrawWorker(self.n, self.rc, shape)
                             for _ in range(self.threads - 1)]
        sent = list(zip(self._workers, chunks[1:], strict=False))
        for worker, (c0, c1) in sent:
            worker.submit(p, agents[c0:c1], k - c1, (c0 * h, c1 * h))
        c0, c1 = chunks[0]
        try:
            self.draw_chunk(p, agents[c0:c1], k - c1, out[c0 * h:c1 * h])
        finally:
            with self.phases.time("threads"):
                failed = [(w, c, e) for w, c in sent if (e := w.wait(out)) is not None]
        for worker, (c0, c1), error in failed:
            log.error("drawing in parallel failed (%s); drawing on this thread from now on",
                      error)
            self.draw_chunk(p, agents[c0:c1], k - c1, out[c0 * h:c1 * h])
            worker.close()
            self._workers.remove(worker)
            self._broken = True

    def draw_chunk(self, p: np.ndarray, agents: list[int], base: int, out: np.ndarray
                   ) -> None:
        """The strips of ``agents`` drawn at row blocks from ``base`` (``_draw``) into ``out``
        (top-down, gray or RGB): a chunk of a pass, on this thread or in a drawing process."""
        self._convert(self._draw(p, agents, base=base), out)

    def warm_up(self, positions: np.ndarray) -> None:
        """Start the drawing threads and draw one pass at ``positions``, outside any run: the
        first draw of a GL context costs ~10 passes (shader compilation, uploads). Changes no
        later image (no degradation frame is used) and leaves ``phases`` empty."""
        p = np.asarray(positions, dtype=np.float64)
        if p.shape != (self.n, 2):
            raise ValueError(f"positions shape {p.shape}; this renderer has n={self.n}")
        agents = list(range(min(self.n, self.rows)))
        scratch = np.empty(self._shape(len(agents)), np.uint8)
        self._draw_pass(p, agents, scratch.reshape(-1, *scratch.shape[2:]))
        self.phases.reset()

    def render_agent(self, positions: np.ndarray, i: int) -> np.ndarray:
        """Camera strip (H, 4W[, 3]) of drone ``i`` only."""
        p = np.asarray(positions, dtype=np.float64)
        if p.shape != (self.n, 2) or not 0 <= i < self.n:
            raise ValueError(f"positions {p.shape}, agent {i}: need ({self.n}, 2) and 0 <= i < n")
        out = np.empty(self._shape(1), np.uint8)
        self._convert(self._draw(p, [i]), out[0])
        self._degrade(out[0])
        return out[0]

    def labels(self, positions: np.ndarray, agents: Sequence[int] | None = None) -> np.ndarray:
        """Which drone each pixel shows: (len(agents), H, 4W) int16, the drone's index or -1
        (sky, ground, terrain), for the strips of ``agents`` (default all) at ``positions``.

        The same viewports, cameras and culling as ``render``, drawn with MuJoCo's
        segmentation flags (``mjRND_SEGMENT | mjRND_IDCOLOR``: every geom flat in the colour
        segid + 1, no lighting, as ``mujoco.Renderer.enable_segmentation_rendering`` does), so
        a drone hidden behind a nearer one or outside the view has no pixel, exactly as in
        the image. The slots' segids are decoded through the drones each viewport was given.
        """
        p = np.asarray(positions, dtype=np.float64)
        if p.shape != (self.n, 2):
            raise ValueError(f"positions shape {p.shape}; this renderer has n={self.n}")
        agents = list(range(self.n)) if agents is None else [int(a) for a in agents]
        if any(not 0 <= a < self.n for a in agents):
            raise ValueError(f"agents {agents}: indices must be in [0, {self.n})")
        h, w = self.rc.height, self.rc.width
        out = np.full((len(agents), h, 4 * w), -1, np.int16)
        seg, idc = mujoco.mjtRndFlag.mjRND_SEGMENT, mujoco.mjtRndFlag.mjRND_IDCOLOR
        npart = self._gid.shape[1]
        for a in range(0, len(agents), self.rows):
            block = agents[a:a + self.rows]
            for scn in self._scenes:
                scn.flags[seg] = scn.flags[idc] = 1
            shown: list[list[np.ndarray]] = [[] for _ in CAMERA_ORDER]
            try:
                rgb = self._draw(p, block, shown)[::-1].astype(np.int32)
            finally:
                for scn in self._scenes:
                    scn.flags[seg] = scn.flags[idc] = 0
            ids = rgb[..., 0] + (rgb[..., 1] << 8) + (rgb[..., 2] << 16) - 1  # segid, -1: none
            for k in range(4):
                segids = self._slot_segids[k]
                slot_of = np.full(max(int(ids.max()), int(segids.max())) + 1, -1, np.int64)
                slot_of[segids] = np.arange(len(segids)) // npart
                for r in range(len(block)):
                    view = ids[r * h:(r + 1) * h, k * w:(k + 1) * w]
                    slot = np.where(view >= 0, slot_of[np.maximum(view, 0)], -1)
                    js = shown[k][r]
                    ok = (slot >= 0) & (slot < len(js))
                    dest = out[a + r, :, k * w:(k + 1) * w]
                    dest[ok] = js[slot[ok]]
        return out

    def reset_degradation(self, seed: int | None = None) -> None:
        """Restart the noise stream (frame 0), optionally with a new seed: call it at the
        start of each episode so that an episode's noise does not depend on earlier ones."""
        if seed is not None:
            self.rc = self.rc.replace(degrade_seed=seed)
        self._degrade_calls = 0

    def close(self) -> None:
        """Free the GL resources and stop the drawing threads (idempotent)."""
        for worker in getattr(self, "_workers", ()):
            worker.close()
        self._workers = []
        if getattr(self, "_con", None) is not None:
            self._gl.make_current()
            self._con.free()
            self._con = None
        if getattr(self, "_gl", None) is not None:
            self._gl.free()
            self._gl = None

    def __enter__(self) -> SwarmRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # interpreter shutdown: GL libraries may already be gone
            pass


def _geom_positions(scn: mujoco.MjvScene) -> np.ndarray:
    """(maxgeom, 3) float32 view of every ``mjvGeom.pos`` of ``scn`` (one strided array over
    the scene's C geom buffer, valid while ``scn`` lives), so that a view's drone slots are
    filled in one numpy assignment instead of one per part."""
    if scn.maxgeom < 2:
        raise RuntimeError("a scene with drone slots has at least two geoms")
    first = scn.geoms[0].pos.__array_interface__["data"][0]
    stride = scn.geoms[1].pos.__array_interface__["data"][0] - first
    raw = (ctypes.c_char * (stride * (scn.maxgeom - 1) + 12)).from_address(first)
    view = np.ndarray((scn.maxgeom, 3), np.float32, buffer=raw, strides=(stride, 4))
    view.flags.writeable = True
    return view


class SwarmImageSource:
    """A rollout ImageSource: ``source(positions) -> images``; ``close()`` frees the renderer.

    The renderer starts on first use, so building one is free when no image is ever asked for.
    """

    def __init__(self, n: int, rc: RenderConfig) -> None:
        self.n, self.rc = n, rc
        self._renderer: SwarmRenderer | None = None

    def __call__(self, positions: np.ndarray) -> np.ndarray:
        if self._renderer is None:
            self._renderer = SwarmRenderer(self.n, self.rc)
        return self._renderer.render(positions)

    @property
    def phases(self) -> PhaseTimes:
        """The renderer's ``SwarmRenderer.phases`` (empty before the first image)."""
        return self._renderer.phases if self._renderer is not None else PhaseTimes()

    def warm_up(self, positions: np.ndarray) -> None:
        """Start the renderer and draw once (``SwarmRenderer.warm_up``)."""
        if self._renderer is None:
            self._renderer = SwarmRenderer(self.n, self.rc)
        self._renderer.warm_up(positions)

    def reset_degradation(self, seed: int | None = None) -> None:
        """See SwarmRenderer.reset_degradation."""
        if seed is not None:
            self.rc = self.rc.replace(degrade_seed=seed)
        if self._renderer is not None:
            self._renderer.reset_degradation(seed)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self) -> SwarmImageSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def make_image_source(cfg: FlockConfig, rc: RenderConfig | None = None) -> SwarmImageSource:
    """An ImageSource for rollout(..., images=...) of episodes of ``cfg`` (uses cfg.n)."""
    return SwarmImageSource(cfg.n, rc or RenderConfig())


__all__ = ["DRONE_RADIUS", "PRESETS", "RenderConfig", "SwarmImageSource", "SwarmRenderer",
           "gl_context_class", "make_image_source", "project"]
