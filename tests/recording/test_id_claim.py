"""Agent ids claimed over Zenoh (``vgai agent --id auto``, runs without access control): one
allocator hands out 0..N-1 once each, and an id whose claimant never comes is freed by its
lease."""

from __future__ import annotations

import json
import threading
import time

import numpy as np
import pytest
import zenoh
from recording_harness import vgai

from vgai_agent.registry import make_controller
from vgai_world.core.config import ConfigError, FlockConfig
from vgai_world.core.rollout import rollout
from vgai_world.runtime import protocol as P
from vgai_world.runtime.id_claim import IdAllocator, claim_id, ids_key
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
            # every id claimed, none of their agents up yet: pending, asked until the timeout
            with pytest.raises(TimeoutError, match="pending: .*ids \\[0, 1, 2\\] wait"):
                claim_id(clients[3], "ids", timeout=1)
            tokens = [clients[k].liveliness().declare_token(P.agent_key("ids", got[k], "alive"))
                      for k in range(3)]
            time.sleep(0.5)  # the allocator hears the tokens: every id held now
            with pytest.raises(ConfigError, match="all 3 agent ids.*no more agent processes"):
                claim_id(clients[3], "ids", timeout=5)
            for tok in tokens:
                tok.undeclare()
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
                tokens = [s.liveliness().declare_token(P.agent_key(run, i, "alive"))
                          for i, s in enumerate((client, other))]  # both agents up
                time.sleep(0.5)  # heard by the allocator
                r = vgai("agent", "--run", run, "--id", "auto", "--config", "world",
                         "--controller", "local", "--connect", topology.endpoint, timeout=120)
                for tok in tokens:
                    tok.undeclare()
            finally:
                other.close()
    finally:
        client.close()
        q.undeclare()
    assert r.returncode == 2, r.stderr[-3000:]
    assert "Traceback" not in r.stderr and "all 2 agent ids" in r.stderr, r.stderr[-3000:]
    assert "start no more agent processes" in r.stderr


def test_a_claim_whose_agent_never_comes_is_freed_by_its_lease(topology):
    """Claims under made-up names (issue 32: they took every id and every replica died) hold
    their ids only for the lease: then a real claimant gets one. A fake clock, no sleeping."""
    now = [0.0]
    client = open_session(Endpoints(mode="client", connect=[topology.endpoint]))
    try:
        with IdAllocator(topology.session, "lease", 2, lease=30.0, clock=lambda: now[0]):
            for k in range(2):
                r = list(client.get(f"{ids_key('lease')}?claimant=made-up-{k}", timeout=5))
                assert r[0].ok is not None
            with pytest.raises(TimeoutError, match="pending"):
                claim_id(client, "lease", timeout=0.5)
            now[0] = 29.0
            with pytest.raises(TimeoutError, match="pending"):
                claim_id(client, "lease", timeout=0.5)
            now[0] = 30.0  # both leases over: the ids are free again
            assert claim_id(client, "lease", timeout=5) == 0
    finally:
        client.close()
    with pytest.raises(ConfigError, match="id lease"):
        IdAllocator(topology.session, "lease", 2, lease=0.0)


def test_every_id_claimed_under_made_up_names_still_runs(swarm):
    """Real processes: a world with a 2 s id lease, all 3 of its ids claimed under made-up
    claimant names that never come, then three ``vgai agent --id auto`` processes: they wait
    (pending), get the ids once the leases end, and the run is the in-process rollout's (was:
    every replica died with a traceback and no run happened)."""
    h = swarm.start(run="squat", n=3, steps=10, seed=2, agents=False, id_lease=2.0,
                    wait_timeout=60.0)
    key, taken = ids_key("squat"), []
    t_end = time.monotonic() + 60
    while len(taken) < 3 and time.monotonic() < t_end:  # once the world's allocator answers
        for reply in swarm.session.get(f"{key}?claimant=made-up-{len(taken)}", timeout=2):
            if reply.ok is not None:
                taken.append(int(reply.ok.payload.to_bytes()))
    assert sorted(taken) == [0, 1, 2]
    t0 = time.monotonic()
    swarm.start_hosts(h, ["auto", "auto", "auto"])
    res = h.wait(timeout=120)
    assert time.monotonic() - t0 >= 1.0  # they had to wait for the leases
    ref = rollout(h.cfg, make_controller("local", h.cfg), seed=2)
    np.testing.assert_allclose(res.traj.positions, ref.positions, rtol=0, atol=1e-9)
    log = (h.out / "world.log").read_text()
    assert log.count("its agent never came within 2 s (the id lease); free again") == 3, log
    assert res.counters["late"] == res.counters["absent"] == 0
