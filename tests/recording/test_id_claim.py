"""Agent ids for compose replicas: one allocator hands out 0..N-1 once each over Zenoh."""

from __future__ import annotations

import json
import threading

import pytest
import zenoh
from recording_harness import vgai

from vgai_world.core.config import ConfigError, FlockConfig
from vgai_world.runtime import protocol as P
from vgai_world.runtime.id_claim import IdAllocator, claim_id
from vgai_world.runtime.transport import Endpoints, open_session


def test_claimants_get_distinct_ids_then_a_clear_error(topology):
    clients = [open_session(Endpoints(mode="client", connect=[topology.endpoint]))
               for _ in range(4)]
    try:
        with IdAllocator(topology.session, "ids", 3):
            got: dict[int, int] = {}
            errors: list[Exception] = []

            def claim(k: int) -> None:
                try:
                    got[k] = claim_id(clients[k], "ids", timeout=10)
                except Exception as e:  # noqa: BLE001 - collected and asserted below
                    errors.append(e)

            threads = [threading.Thread(target=claim, args=(k,)) for k in range(3)]
            for th in threads:
                th.start()
            for th in threads:
                th.join(timeout=20)
            assert not errors and sorted(got.values()) == [0, 1, 2]
            assert claim_id(clients[1], "ids", timeout=5) == got[1]  # asking again: same id
            with pytest.raises(ConfigError, match="all 3 agent ids.*--scale agent=N"):
                claim_id(clients[3], "ids", timeout=5)
    finally:
        for c in clients:
            c.close()


def test_no_allocator_times_out_with_a_fix_it_message(topology):
    with pytest.raises(TimeoutError, match="is the world of run 'none' up"):
        claim_id(topology.session, "none", timeout=1.0)


def test_an_agent_process_finding_every_id_taken_exits_with_one_line(topology):
    """`vgai agent --id auto` against a world whose 2 ids are claimed: exit 2, one line that
    says how to fix it (was a traceback)."""
    run = "full"
    doc = json.dumps({"type": "config", "version": P.VERSION,
                      "flock": FlockConfig(n=2, min_degree=1).to_dict()})
    key = P.world_key(run, "config")
    q = topology.session.declare_queryable(key, zenoh.handlers.Callback(
        lambda query: query.reply(key, doc), indirect=False))
    client = open_session(Endpoints(mode="client", connect=[topology.endpoint]))
    try:
        with IdAllocator(topology.session, run, 2):
            assert claim_id(client, run, timeout=10) == 0
            other = open_session(Endpoints(mode="client", connect=[topology.endpoint]))
            try:
                assert claim_id(other, run, timeout=10) == 1
                r = vgai("agent", "--run", run, "--id", "auto", "--config", "world",
                         "--controller", "local", "--connect", topology.endpoint, timeout=120)
            finally:
                other.close()
    finally:
        client.close()
        q.undeclare()
    assert r.returncode == 2, r.stderr[-3000:]
    assert "Traceback" not in r.stderr and "all 2 agent ids" in r.stderr, r.stderr[-3000:]
    assert "--scale agent=N" in r.stderr
