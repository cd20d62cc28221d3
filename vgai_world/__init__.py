"""vgai_world: the flocking problem, in four layers (docs/ARCHITECTURE.md).

- ``vgai_world.core``: config, constants, eq. (1) physics (MuJoCo), initial states, link models,
  the expert, the cost, the controller contract and the in-process rollout;
- ``vgai_world.render``: the cameras (MuJoCo's offscreen renderer), scenes and degradations;
- ``vgai_world.runtime``: the Zenoh wire contract, transport, radio and world process;
- ``vgai_world.recording``: MCAP recording, replay and Rerun viz of distributed runs.

Importing this package imports no engine (MuJoCo, scipy, torch) and sets no environment
variable: an agent process that needs only the contracts stays light.
"""

__all__ = ["core", "recording", "render", "runtime"]
