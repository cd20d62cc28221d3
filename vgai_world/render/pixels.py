"""From the GL read-back buffer to camera strips: the sky's lookup tables and the conversion
(gray or RGB, flipped top-down, undrawn pixels made sky).

The sky is one flat colour behind everything, so ``SwarmRenderer`` does not draw it:
mjr_render clears each view to black (0, 0, 0), and after read-back a lookup table turns
channel value 0 into the sky's. No lit surface of the scene has a channel at 0 (every material
is lit by >= 0.35 ambient), so only undrawn pixels change, and the result equals drawing the
sky (tested against mujoco.Renderer).
"""

from __future__ import annotations

import mujoco  # after vgai_world/render/glenv.py, which the package import runs first
import numpy as np


def sky_tables(model: mujoco.MjModel) -> tuple[int, np.ndarray | None, np.ndarray | None]:
    """(the sky geom's id, the RGB and the gray lookup table that paint value 0 as the sky);
    the tables are None when the scene has no sky (geom or texture)."""
    import cv2

    m = model
    sky = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "sky")
    tid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TEXTURE, "sky")
    if sky < 0 or tid < 0:
        return sky, None, None
    rgb = m.tex_data[m.tex_adr[tid]:m.tex_adr[tid] + 3].astype(np.uint8)  # as uploaded
    lut_rgb = np.repeat(np.arange(256, dtype=np.uint8)[:, None, None], 3, axis=2)
    lut_rgb[0, 0] = rgb
    lut_gray = np.arange(256, dtype=np.uint8)
    lut_gray[0] = cv2.cvtColor(rgb[None, None], cv2.COLOR_RGB2GRAY)[0, 0]
    return sky, lut_rgb, lut_gray


def to_strips(buf: np.ndarray, out: np.ndarray, gray: np.ndarray | None,
              lut_gray: np.ndarray | None, lut_rgb: np.ndarray | None) -> None:
    """The read-back buffer ``buf`` (RGB, bottom row first) into ``out`` (contiguous,
    top-down): gray if ``gray`` (a scratch array of buf's rows) is given, else RGB, with the
    sky's tables applied. Gray is converted before the flip, so the flip moves a third of the
    bytes; an RGB ``buf`` is changed in place."""
    import cv2

    if gray is not None:
        cv2.cvtColor(buf, cv2.COLOR_RGB2GRAY, dst=gray)
        if lut_gray is not None:  # undrawn pixels (0) become the sky
            cv2.LUT(gray, lut_gray, dst=gray)
        np.copyto(out, gray[::-1])
    else:
        if lut_rgb is not None:
            cv2.LUT(buf, lut_rgb, dst=buf)
        cv2.flip(buf, 0, dst=out)
