"""vgai_agent: the decentralized controllers an agent runs, and the agent process.

Learned controllers (``dagnn``, ``grnn``, ``vis-dagnn``, ``vis-grnn``) load through
``make_controller(name, cfg, checkpoint=DIR)``; importing them pulls in torch, so they are not
imported here. A new learned architecture is one ``register_architecture`` entry
(``vgai_agent.architectures``).
"""

from vgai_agent.architectures import Architecture, register_architecture
from vgai_agent.local import LocalAgent, LocalController
from vgai_agent.registry import known_controllers, make_controller, register

__all__ = ["Architecture", "LocalAgent", "LocalController", "known_controllers",
           "make_controller", "register", "register_architecture"]
