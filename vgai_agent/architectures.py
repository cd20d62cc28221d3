"""The learned architectures, one entry each: the one place a new architecture is added.

An entry names the architecture (``vgai train --arch``, ``--controller``, a checkpoint's
``train.arch``), says whether it sees camera strips (a CNN front-end) or the exact
neighbour state, which graph network follows the front-end (``GNN_KINDS``, built by
``vgai_agent.models.policy.build_policy``) and its row label in the paper's tables. The
controller registry, the model builder, the training config and the experiment tables all read
it; ``register_architecture`` adds one (tests/agent/test_architectures.py registers a toy one
from a module of its own). Pure Python: importing it loads no engine.
"""

from __future__ import annotations

from dataclasses import dataclass

GNN_KINDS = ("dagnn", "grnn")
"""The graph networks an architecture may have: DAGNN (eqs. 7-9) or GRNN (eqs. 10-12)."""


@dataclass(frozen=True)
class Architecture:
    """One learned architecture."""

    name: str
    gnn: str
    """Its graph network, one of ``GNN_KINDS``."""
    vision: bool
    """True: a CNN front-end on camera strips (VGAI); False: the 6 exact relative-state
    features of the perfect-state controllers."""
    label: str
    """Its row's name in the paper's tables (``vgai experiment``)."""

    def __post_init__(self) -> None:
        if self.gnn not in GNN_KINDS:
            raise ValueError(f"architecture {self.name!r}: gnn={self.gnn!r}, use one of "
                             f"{GNN_KINDS}")


_ARCHITECTURES: dict[str, Architecture] = {}


def register_architecture(arch: Architecture) -> None:
    """Add (or replace) a learned architecture; its name is then a controller, a ``--arch``
    and a table row."""
    _ARCHITECTURES[arch.name] = arch


def unregister_architecture(name: str) -> None:
    """Remove an architecture (a test's toy one)."""
    _ARCHITECTURES.pop(name, None)


def learned_names() -> tuple[str, ...]:
    """The learned architectures' names, in the order they were registered."""
    return tuple(_ARCHITECTURES)


def architecture(name: str) -> Architecture | None:
    """The entry of ``name``, None when it is not a learned architecture."""
    return _ARCHITECTURES.get(name)


def is_vision(name: str) -> bool:
    """True for a vision architecture (CNN front-end on camera strips); False for the
    perfect-state ones and for any other controller name."""
    entry = _ARCHITECTURES.get(name)
    return entry is not None and entry.vision


for _entry in (Architecture("dagnn", "dagnn", False, "DAGNN"),
               Architecture("grnn", "grnn", False, "GRNN"),
               Architecture("vis-dagnn", "dagnn", True, "VGAI (CNN + DAGNN)"),
               Architecture("vis-grnn", "grnn", True, "VGAI (CNN + GRNN)")):
    register_architecture(_entry)

__all__ = ["GNN_KINDS", "Architecture", "architecture", "is_vision", "learned_names",
           "register_architecture", "unregister_architecture"]
