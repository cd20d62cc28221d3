"""Choose mujoco's GL backend before mujoco is imported (``import vgai_world.render`` runs it).

mujoco reads MUJOCO_GL once, when it is imported, and its default (GLFW) needs a display. So,
unless the user set it: EGL if libEGL loads (Mesa llvmpipe on a CPU machine, the GPU's driver
where there is one), else OSMesa if libOSMesa loads, else EGL (whose error then says what to
install). PyOpenGL is bound to one platform per process, hence no fallback later on.
llvmpipe reads LP_NUM_THREADS when its first context starts; 2 raster threads render fastest on
our 2-core machines (docs/RENDERING.md). A ``SwarmRenderer`` draws its views from
``render_threads()`` threads (``VGAI_RENDER_THREADS``, default 1), each with a GL context of
``gl_context_class()``, the backend MUJOCO_GL names.
"""

from __future__ import annotations

import ctypes
import importlib
import os

from vgai_world.core.cpus import worker_threads

LIBS = (("egl", "libEGL.so.1"), ("osmesa", "libOSMesa.so.8"))


def render_threads() -> int:
    """Threads a ``SwarmRenderer`` draws with: ``VGAI_RENDER_THREADS`` if set (an integer >= 1;
    each one past the first is a drawing process), else 1. One by default: on our 2-vCPU
    machines two drawing processes were no faster than one (each drew at half speed beside
    the other), and two drawing threads in one process, 1.5x faster, crashed llvmpipe inside
    ``mjr_render`` twice in ~100 evaluation episodes (BENCHMARKS.md, "The vision loop")."""
    return worker_threads("VGAI_RENDER_THREADS", default=1)


def default_backend() -> str:
    """The first backend whose library loads, 'egl' if none does."""
    for backend, lib in LIBS:
        try:
            ctypes.CDLL(lib)
            return backend
        except OSError:
            continue
    return "egl"


def gl_context_class() -> type:
    """The GLContext class of the backend MUJOCO_GL names now ('egl' when unset).

    Imported here rather than taken from ``mujoco.GLContext``, which mujoco fixes at its own
    import time: whoever imported mujoco first, with MUJOCO_GL unset, would otherwise get GLFW,
    which needs a display.
    """
    backend = os.environ.get("MUJOCO_GL", "egl").lower() or "egl"
    if backend not in ("egl", "osmesa", "glfw"):
        raise RuntimeError(f"MUJOCO_GL={backend!r}: vgai renders with egl, osmesa or glfw")
    try:
        return importlib.import_module(f"mujoco.{backend}").GLContext
    except ImportError as e:
        raise RuntimeError(
            f"cannot load the {backend!r} GL backend ({e}); install the system packages listed "
            f"in docs/RENDERING.md or set MUJOCO_GL=osmesa / egl before starting Python") from e


if not os.environ.get("MUJOCO_GL"):
    os.environ["MUJOCO_GL"] = default_backend()
os.environ.setdefault("LP_NUM_THREADS", "2")
