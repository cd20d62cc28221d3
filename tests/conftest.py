"""Fixtures shared by several test folders."""

# ruff: noqa: I001 -- the GL backend import must come before swarm_harness (it imports mujoco)

from __future__ import annotations

from pathlib import Path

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
