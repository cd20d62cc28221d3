"""Fixtures of the recording tests (helpers in recording_harness.py).

``topology``: a router session and the processes a test starts, all stopped at teardown.
``recorded`` (module scope) records one small run once -- N = 4 agents, 15 steps, local
controller, small chunks so the file has many -- for the round-trip, replay, viz and truncation
tests to share.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from recording_harness import Topology, record_run


@pytest.fixture
def topology(tmp_path: Path):
    t = Topology(tmp_path)
    try:
        yield t
    finally:
        t.close()
        assert all(p.poll() is not None for p in t.procs), "processes left after teardown"


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory):
    d = tmp_path_factory.mktemp("recorded")
    t = Topology(d)
    try:
        yield record_run(t, d)
    finally:
        t.close()


