"""The toy-part tests' helpers (issue 33: each extension is one file, shown by a toy part in a
temporary module): the module written and imported from a temporary folder, and the least a
controller needs to fly it."""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest

from vgai_world.core.edges import EdgeList


def toy_fixture(name: str, source: str, undo: Callable[[], None]) -> Callable[..., Any]:
    """A pytest fixture: module ``name`` written with ``source`` (which registers the toy part)
    in a temporary folder and imported; after the test, ``undo`` (its unregistration) and the
    module forgotten."""

    @pytest.fixture
    def toy(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[ModuleType]:
        (tmp_path / f"{name}.py").write_text(source)
        monkeypatch.syspath_prepend(str(tmp_path))
        yield importlib.import_module(name)
        undo()
        sys.modules.pop(name, None)

    return toy


class StandStill:
    """A batched controller that stands still and keeps the graph it was given each step."""

    name, needs_images, decentralized = "stand-still", False, True

    def __init__(self) -> None:
        self.heard: list[EdgeList] = []

    def reset(self, n: int) -> None:
        self.heard.clear()

    def act(self, step) -> np.ndarray:  # noqa: ANN001 (a StepInput)
        self.heard.append(step.edges)
        return np.zeros((len(step.positions), 2))


class Listener:
    """A per-agent policy that stands still, sends its id and keeps whom it heard each step."""

    def __init__(self, i: int) -> None:
        self.i, self.heard = i, []

    def reset(self) -> None:
        self.heard = []

    def step(self, obs, inbox):  # noqa: ANN001, ANN201 (the AgentPolicy contract)
        self.heard.append(sorted(m.sender for m in inbox))
        return np.zeros(2), np.array([self.i], dtype=np.float32)
