"""Message sizes bounded at the router's edge (issue 32, ``runtime.edge_limits``): a host that
puts an oversized payload on its own key (which access control allows) reaches nobody, and
the router's memory stays bounded by ``max_message_size``, not by what the host sends.

A real ``vgai router --acl`` process with the run's files from ``write_run_secrets`` (what
``vgai secure init`` writes), a real world and hosts (``acl_swarm``).
"""

from __future__ import annotations

import threading

import zenoh

from vgai_world.runtime import protocol as P
from vgai_world.runtime.edge_limits import ACTION_MAX, MAX_MESSAGE_BYTES
from vgai_world.runtime.security import host_user
from vgai_world.runtime.transport import publisher_options


def peak_rss(pid: int) -> int:
    """Peak resident memory of ``pid`` in bytes (VmHWM)."""
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    raise AssertionError("no VmHWM")


def test_oversized_payload_on_a_hosts_own_key_never_reaches_the_world(acl_swarm):
    run, hosts = "big", [[0, 1], [2, 3]]
    acl_swarm.prepare(run, hosts)
    rogue = acl_swarm.client(host_user([0, 1]))  # the host's own principal: may put here
    seen: list[int] = []
    marker = threading.Event()

    def on_action(sample: zenoh.Sample) -> None:
        seen.append(len(sample.payload.to_bytes()))
        if seen[-1] == 50:
            marker.set()
    sub = acl_swarm.session.declare_subscriber(  # the recorder's principal hears everything
        P.agent_key(run, 0, "action"), zenoh.handlers.Callback(on_action, indirect=False))
    world_up = threading.Event()
    token = acl_swarm.session.liveliness().declare_subscriber(  # as the recorder does
        P.world_key(run, "alive"), zenoh.handlers.Callback(
            lambda s: world_up.set() if s.kind == zenoh.SampleKind.PUT else None,
            indirect=False), history=True)
    h = acl_swarm.start(run=run, n=4, steps=20, hosts=hosts, agents=False, deadline=30.0)
    assert world_up.wait(60) and h.world.poll() is None, "no world"  # its subscribers are up
    router_before = peak_rss(acl_swarm.router.pid)
    pub = rogue.declare_publisher(P.agent_key(run, 0, "action"), **publisher_options())
    big = 8 << 20  # above the action bound, below max_message_size: the filter drops it
    huge = 3 * MAX_MESSAGE_BYTES  # above max_message_size: reassembled only up to it
    for size in (big, big, big, huge, huge, ACTION_MAX + 1):
        pub.put(b"\x07" * size)
    pub.put(b"\x07" * 50)  # within the bound: it passes (and the world counts it malformed)
    # one publisher's samples arrive in order: once the marker is here, the others were dropped
    assert marker.wait(60), f"marker not received; seen {seen}"
    assert seen == [50], seen
    # bounded by the limit (a reassembly buffer and one copy of it, beside the three 8 MiB
    # messages the filter drops after they arrived: once 147 MiB here), not by the 3 x 64 MiB
    # of each huge message, which a router without the limit would hold whole
    growth = peak_rss(acl_swarm.router.pid) - router_before
    bound = 2 * MAX_MESSAGE_BYTES + 3 * big + (16 << 20)
    assert bound < huge, "the bound must stay below one huge message held whole"
    assert growth < bound, f"router peak grew {growth >> 20} MiB"
    acl_swarm.start_hosts(h, hosts)
    res = h.wait(timeout=120)
    assert res.counters["malformed"] == 1 and res.counters["late"] == 0, res.counters
    sub.undeclare()
    token.undeclare()
