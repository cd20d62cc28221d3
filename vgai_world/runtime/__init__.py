"""The distributed runtime: the Zenoh wire contract (``protocol``), sessions and endpoints
(``transport``), agent id claims, the world process (which hosts the core's radio) and its config
(docs/RUNTIME.md).

Names load on first use: an agent host imports ``protocol`` and ``transport`` (zenoh, numpy)
without the world's physics (MuJoCo) or link models (scipy).
"""

from vgai_world.core.exports import lazy_exports

_EXPORTS = {
    "IdAllocator": "id_claim", "claim_id": "id_claim",
    "stop_all": "processes",
    "ProtocolError": "protocol", "check_run": "protocol",
    "RuntimeConfig": "runtime_config",
    "Endpoints": "transport", "free_port": "transport", "open_session": "transport",
    "publisher_options": "transport",
    "AgentsMissing": "world_node", "WorldNode": "world_node",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
