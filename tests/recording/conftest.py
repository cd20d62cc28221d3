"""Fixtures of the recording tests (helpers in recording_harness.py).

``topology``: a router session and the processes a test starts, all stopped at teardown.
``recorded`` (module scope) records one small run once -- N = 4 agents, 15 steps, local
controller, small chunks so the file has many -- for the round-trip, replay, viz and truncation
tests to share. ``recorded_lossy`` (module scope) is the same run (run id, seed, N, steps) under
a radio that loses half its packets: the second run of the side-by-side viz tests.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from recording_harness import Topology, record_run

from vgai_world.core.config import FlockConfig


@pytest.fixture
def topology(tmp_path: Path):
    t = Topology(tmp_path)
    try:
        yield t
    finally:
        t.close()
        assert all(p.poll() is not None for p in t.procs), "processes left after teardown"


def _record(factory: pytest.TempPathFactory, name: str, cfg: FlockConfig | None = None):
    d = factory.mktemp(name)
    t = Topology(d)
    try:
        yield record_run(t, d, cfg=cfg)
    finally:
        t.close()


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory):
    yield from _record(tmp_path_factory, "recorded")


@pytest.fixture(scope="module")
def recorded_lossy(tmp_path_factory: pytest.TempPathFactory):
    yield from _record(tmp_path_factory, "recorded_lossy",
                       FlockConfig(n=4, steps=15, seed=1, loss=0.5))
