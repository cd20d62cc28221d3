"""vgai: the command-line application (``vgai <command>``, ``python -m vgai``).

The top of the stack: it imports vgai_world, vgai_agent and vgai_train, and nothing imports it
(docs/ARCHITECTURE.md). Each subcommand lives in ``vgai.commands`` and is imported on use.
"""

# First, before any command imports mujoco (the physics does too): mujoco fixes its GL backend
# when it is imported, so every vgai process picks MUJOCO_GL here (vgai_world/render/glenv.py).
import vgai_world.render.glenv  # noqa: F401
