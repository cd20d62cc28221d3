"""Controllers by name: what ``--controller`` accepts in ``vgai eval`` and ``vgai swarm``.

Each entry builds a ``Controller`` (vgai_world.core.controller) from the flock config and, for
learned controllers, a checkpoint directory. The learned controllers are the architectures of
``vgai_agent.architectures``: their factory imports ``vgai_agent.learned`` (torch) only when
one is built, and that module registers nothing.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from vgai_agent.architectures import is_vision, learned_names
from vgai_world.core.config import ConfigError, FlockConfig
from vgai_world.core.controller import Controller
from vgai_world.core.expert import CentralizedController

log = logging.getLogger(__name__)

Factory = Callable[..., Controller]
"""factory(cfg, checkpoint=None, **options) -> Controller."""

_REGISTRY: dict[str, Factory] = {}
"""The controllers that are not learned architectures (``register``)."""
LEARNED = learned_names()
"""The built-in learned architectures' names (``vgai_agent.architectures``; one registered
later is in ``learned_names()``)."""


def register(name: str, factory: Factory) -> None:
    _REGISTRY[name] = factory


def _learned(arch: str) -> Factory:
    def make(cfg: FlockConfig, checkpoint: Path | None = None, **options: Any) -> Controller:
        from vgai_agent.learned import learned_controller  # torch: only when one is built

        return learned_controller(arch, cfg, checkpoint, **options)

    return make


def _factory(name: str) -> Factory | None:
    if name in _REGISTRY:
        return _REGISTRY[name]
    return _learned(name) if name in learned_names() else None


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

    names = set(_REGISTRY) | set(learned_names())
    return sorted(names) + [n for n in zoo.shipped() if n not in names]


def is_learned(name: str) -> bool:
    """Whether controller ``name`` is a learned (GNN) one: a learned architecture or a shipped
    checkpoint's name (what takes ``trim`` and ``clip_registers``)."""
    from vgai_agent import zoo

    return name in learned_names() or name in zoo.shipped()


def make_controller(
    name: str, cfg: FlockConfig, checkpoint: Path | str | None = None, **options: Any
) -> Controller:
    """Build controller ``name``; unknown names and missing checkpoints are clear errors.

    ``name`` is a registered controller or a shipped checkpoint's name (``vis-grnn-disk``: the
    architecture comes from its config). A learned controller takes ``checkpoint`` (a
    directory or a shipped name), and without one the shipped checkpoint for its architecture
    and ``cfg.comm`` (``zoo.default_checkpoint``)."""
    from vgai_agent import zoo

    factory = _factory(name)
    if factory is None and name in zoo.shipped():
        if checkpoint is not None:
            raise ConfigError(f"controller {name!r} is a shipped checkpoint already; drop its "
                              f"--checkpoint {checkpoint}")
        ckpt = zoo.resolve(name)
        ctrl = make_controller(zoo.arch_of(ckpt), cfg, checkpoint=ckpt, **options)
        ctrl.name = name
        return ctrl
    if factory is None:
        raise ConfigError(
            f"unknown controller {name!r}; known: {', '.join(known_controllers())}"
        )
    if name in learned_names():
        if checkpoint is None:
            checkpoint = zoo.default_checkpoint(name, cfg.comm)
            log.info("%s: using the shipped checkpoint %s", name, checkpoint)
        checkpoint = zoo.resolve(checkpoint)
    return factory(cfg, checkpoint=checkpoint, **options)


__all__ = ["LEARNED", "Factory", "ZeroController", "is_learned", "is_vision",
           "known_controllers", "learned_names", "make_controller", "register"]
