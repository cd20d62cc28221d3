"""The radio's link model (issue 15, "Radios like real radios"): its impairments, pure and
seeded: path loss with shadowing and PER (``pathloss``), slotted-ALOHA or carrier-sense medium
(``medium``), per-link delays and the ``DelayLine`` (``delay``), dropouts and radio silence
(``failures``), terrain blocking (``terrain``); the ns-3 link backend (``ns3``); and
``LinkModel.fates``, which runs them into one ``LinkCode`` matrix per step (``model``). All off
by default. Each impairment and backend is a registry entry (``impairments``), written to the
stage contract (``contract``).

Every random decision is a pure function of (run seed, stream, t, sender, receiver)
(``draws``). Names load on first use, like the core's. Contract and formulas: docs/RUNTIME.md,
"Link models".
"""

from vgai_world.core.exports import lazy_exports

_EXPORTS = {
    "GOT_THROUGH": "codes", "LinkCode": "codes", "LinkStatus": "codes",
    "FateStep": "contract", "LateArrivals": "contract", "LinkBackend": "contract",
    "STAGES": "contract",
    "BACKENDS": "impairments", "Backend": "impairments", "IMPAIRMENTS": "impairments",
    "Impairment": "impairments", "register_backend": "impairments",
    "register_impairment": "impairments",
    "Arrival": "delay", "DelayConfig": "delay", "DelayLine": "delay", "link_delays": "delay",
    "Dropout": "failures", "FailureConfig": "failures", "FailureSchedule": "failures",
    "Silence": "failures",
    "Medium": "medium", "MediumConfig": "medium",
    "LinkFates": "model", "LinkModel": "model", "LinkModelConfig": "model",
    "link_fates": "model",
    "PathLoss": "pathloss", "PathLossConfig": "pathloss", "free_space_loss_db": "pathloss",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
