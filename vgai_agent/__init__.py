"""vgai_agent: the decentralized controllers an agent runs, and the agent process.

Learned controllers (``dagnn``, ``grnn``, ``vis-dagnn``, ``vis-grnn``) load through
``make_controller(name, cfg, checkpoint=DIR)``; importing them pulls in torch, so they are not
imported here.
"""

from vgai_agent.local import LocalAgent, LocalController
from vgai_agent.registry import known_controllers, make_controller, register

__all__ = ["LocalAgent", "LocalController", "known_controllers", "make_controller", "register"]
