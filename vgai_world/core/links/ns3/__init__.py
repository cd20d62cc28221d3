"""The ns-3 link backend (``link_model.ns3``): 802.11 and 802.15.4 radios simulated by ns-3,
one frame per agent and step (``backend.py``), configured by ``config.py``; ns-3 itself is
imported only when a radio is built."""

from vgai_world.core.links.ns3.config import Ns3Config

__all__ = ["Ns3Config"]
