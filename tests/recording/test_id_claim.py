"""Agent ids for compose replicas: one allocator hands out 0..N-1 once each over Zenoh."""

from __future__ import annotations

import threading

import pytest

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
            with pytest.raises(RuntimeError, match="all 3 agent ids"):
                claim_id(clients[3], "ids", timeout=5)
    finally:
        for c in clients:
            c.close()


def test_no_allocator_times_out_with_a_fix_it_message(topology):
    with pytest.raises(TimeoutError, match="is the world of run 'none' up"):
        claim_id(topology.session, "none", timeout=1.0)
