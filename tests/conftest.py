"""Fixtures shared by several test folders."""

# ruff: noqa: I001 -- the GL backend import must come before swarm_harness (it imports mujoco)

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from types import ModuleType

import pytest

import vgai_world.render.glenv  # noqa: F401 (MuJoCo's GL backend, before anything imports mujoco)
from swarm_harness import (  # noqa: F401 (fixtures)
    acl_swarm,
    open_swarm,
    swarm,
    tls_swarm,
    world_acl_swarm,
)
from vgai.cli import main


@pytest.fixture(scope="session")
def ci_run(tmp_path_factory) -> Path:
    """One real `vgai train --arch dagnn --preset ci`, shared by every test that needs a trained
    checkpoint (training pipeline, distributed-runtime equivalence)."""
    out = tmp_path_factory.mktemp("ci") / "dagnn"
    assert main(["train", "--arch", "dagnn", "--preset", "ci", "--out", str(out)]) == 0
    return out


@pytest.fixture
def quiet_one_thread() -> Iterator[None]:
    """Torch on one thread, as every agent process runs it (a learned controller's float32
    bits depend on it), and the learned controllers' trained-elsewhere warnings silenced."""
    import logging

    import torch

    logging.getLogger("vgai_agent.learned").setLevel(logging.ERROR)
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture
def toy_module(tmp_path: Path, monkeypatch: pytest.MonkeyPatch
               ) -> Iterator[Callable[[str, str], ModuleType]]:
    """``load(name, source)``: write ``source`` to ``tmp_path/<name>.py`` and import it, as a
    user's own module registering a toy part would be; forgotten after the test (undoing what
    it registered is the test's)."""
    names: list[str] = []

    def load(name: str, source: str) -> ModuleType:
        (tmp_path / f"{name}.py").write_text(source)
        monkeypatch.syspath_prepend(str(tmp_path))
        names.append(name)
        return importlib.import_module(name)

    yield load
    for name in names:
        sys.modules.pop(name, None)
