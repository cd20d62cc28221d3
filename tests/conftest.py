"""Fixtures shared by several test folders."""

from __future__ import annotations

from pathlib import Path

import pytest
from swarm_harness import acl_swarm, open_swarm, swarm, world_acl_swarm  # noqa: F401 (fixtures)

import vgai_world.render.glenv  # noqa: F401, I001 (MuJoCo's GL backend, before anything imports mujoco)
from vgai.cli import main


@pytest.fixture(scope="session")
def ci_run(tmp_path_factory) -> Path:
    """One real `vgai train --arch dagnn --preset ci`, shared by every test that needs a trained
    checkpoint (training pipeline, distributed-runtime equivalence)."""
    out = tmp_path_factory.mktemp("ci") / "dagnn"
    assert main(["train", "--arch", "dagnn", "--preset", "ci", "--out", str(out)]) == 0
    return out
