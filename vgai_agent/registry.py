"""Controllers by name: what ``--controller`` accepts in ``vgai eval`` and ``vgai swarm``.

Each entry builds a ``Controller`` (vgai_world.core.controller) from the flock config and, for
learned controllers, a checkpoint directory. Learned entries are registered by vgai_agent.learned.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from vgai_world.core.config import ConfigError, FlockConfig
from vgai_world.core.controller import Controller
from vgai_world.core.expert import CentralizedController

log = logging.getLogger(__name__)

Factory = Callable[..., Controller]
"""factory(cfg, checkpoint=None, **options) -> Controller."""

_REGISTRY: dict[str, Factory] = {}
LEARNED = ("dagnn", "grnn", "vis-dagnn", "vis-grnn")
"""The learned architectures: the one list of their names (``vgai train --arch``, checkpoints,
``--controller``); ``vis-`` ones see camera strips (``is_vision``)."""

TRAIN_KEYS: set[str] = set()
"""Keys a checkpoint's ``train`` section may have: TrainConfig's fields, registered by
``vgai_train.config`` when it is imported (the agent layer does not import the trainer; empty,
i.e. not checked, where it is not installed)."""


def is_vision(arch: str) -> bool:
    """True for the vision architectures (CNN front-end on camera strips)."""
    return arch.startswith("vis-")


def register(name: str, factory: Factory) -> None:
    _REGISTRY[name] = factory


def _centralized(cfg: FlockConfig, checkpoint: Path | None = None, **_: Any) -> Controller:
    return CentralizedController.from_config(cfg)


def _local(cfg: FlockConfig, checkpoint: Path | None = None, **_: Any) -> Controller:
    from vgai_agent.local import LocalController

    return LocalController.from_config(cfg)


class ZeroController:
    """No action at all (u = 0): the reference a controller that does nothing useful scores."""

    name = "zero"
    needs_images = False
    decentralized = True

    def reset(self, n: int) -> None:
        pass

    def act(self, step) -> np.ndarray:
        return np.zeros((len(step.positions), 2))


def _zero(cfg: FlockConfig, checkpoint: Path | None = None, **_: Any) -> Controller:
    return ZeroController()


register("centralized", _centralized)
register("local", _local)
register("zero", _zero)


def known_controllers() -> list[str]:
    """Registered controller names, then the shipped checkpoints' names (vgai_agent.zoo)."""
    from vgai_agent import zoo

    _load_learned()
    return sorted(_REGISTRY) + [n for n in zoo.shipped() if n not in _REGISTRY]


def make_controller(
    name: str, cfg: FlockConfig, checkpoint: Path | str | None = None, **options: Any
) -> Controller:
    """Build controller ``name``; unknown names and missing checkpoints are clear errors.

    ``name`` is a registered controller or a shipped checkpoint's name (``vis-grnn-disk``: the
    architecture comes from its config). A learned controller takes ``checkpoint`` (a
    directory or a shipped name), and without one the shipped checkpoint for its architecture
    and ``cfg.comm`` (``zoo.default_checkpoint``)."""
    from vgai_agent import zoo

    if name in LEARNED:
        _load_learned()
    if name not in _REGISTRY and name in zoo.shipped():
        if checkpoint is not None:
            raise ConfigError(f"controller {name!r} is a shipped checkpoint already; drop its "
                              f"--checkpoint {checkpoint}")
        ckpt = zoo.resolve(name)
        ctrl = make_controller(zoo.arch_of(ckpt), cfg, checkpoint=ckpt, **options)
        ctrl.name = name
        return ctrl
    if name not in _REGISTRY:
        raise ConfigError(
            f"unknown controller {name!r}; known: {', '.join(known_controllers())}"
        )
    if name in LEARNED:
        if checkpoint is None:
            checkpoint = zoo.default_checkpoint(name, cfg.comm)
            log.info("%s: using the shipped checkpoint %s", name, checkpoint)
        checkpoint = zoo.resolve(checkpoint)
    return _REGISTRY[name](cfg, checkpoint=checkpoint, **options)


def _load_learned() -> None:
    try:
        import vgai_agent.learned  # noqa: F401  (registers the learned controllers)
    except ModuleNotFoundError as e:
        if e.name != "vgai_agent.learned":
            raise
