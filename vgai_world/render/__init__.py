"""The cameras: MJCF scenes (plain, mountain), MuJoCo's offscreen renderer of every drone's four
views, and test-time degradations (docs/RENDERING.md).

Importing this package first picks MuJoCo's GL backend (``glenv``; mujoco reads MUJOCO_GL
when it is imported) and nothing else; the renderer, and MuJoCo with it, loads on first use.
"""

# first: MUJOCO_GL must be set before ``renderer`` imports mujoco (see glenv.py)
from vgai_world.core.exports import lazy_exports
from vgai_world.render import glenv  # noqa: F401

_EXPORTS = {
    "DEGRADATIONS": "degrade",
    "PRESETS": "render_config", "RenderConfig": "render_config",
    "SwarmRenderer": "renderer", "make_image_source": "renderer", "project": "renderer",
    "CAMERA_ORDER": "scene", "ENVIRONMENTS": "scene", "build_mjcf": "scene",
    "strip_boxes": "boxes", "view_boxes": "boxes",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
