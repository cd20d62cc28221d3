"""Message sizes bounded at the router's edge: what a peer may put is dropped there if larger
than any message of the protocol on that key could be.

Access control decides *who* may put on a key; a host may still put a gigabyte on its own
``agent/<i>/action``, which the router would reassemble and every subscriber (the world, the
recorder) would copy and decode. Two Zenoh settings in the router's config stop that before
any of our code runs:

- ``low_pass_filter`` (ingress, put and reply): per key expression an inclusive bound on the
  serialized payload plus attachment. The bounds are the protocol's own maxima
  (``protocol.MAX_PAYLOAD`` values of float64 for an outbox; an action is two float64; a host's
  reply pair is that for each of its agents), so no legitimate message is ever dropped.
- ``transport/link/rx/max_message_size``: the largest message a link reassembles at all, any
  key, so a fragmented flood cannot make the router buffer more than that per link.

``vgai secure init`` writes both into the router's ``zenoh.json5`` (per host, from its ids);
a router or world session without an access-control file gets the per-agent bounds
(``zenoh_config``), so ``--no-secure`` runs are bounded too.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from vgai_world.runtime import protocol as P

ENVELOPE = 64
"""Bytes of an envelope and one array header, rounded up (magic, version, type, t, agent, K,
dtype, ndim, shape)."""
ACTION_MAX = ENVELOPE + 2 * 8
"""An action: u_i(t), two float64 (a policy error: no array)."""
OUTBOX_MAX = ENVELOPE + P.MAX_PAYLOAD * 8
"""An outbox: at most ``MAX_PAYLOAD`` float64 values."""
BATCH_ITEM = 8
"""A batch's per-item overhead: its size entry, and alignment slack."""
MAX_MESSAGE_BYTES = 64 << 20
"""Default ``max_message_size``: above the largest legitimate message of a run here (the
world's observation batch to one host: ~2.7 MiB for 25 vision agents at 72 x 512 RGB; ~4 MiB
of a whole N = 1000 step), far below Zenoh's 1 GiB default."""


def reply_max(agents: int) -> int:
    """The largest ``host/<h>/reply`` pair of a host of ``agents`` agents."""
    return 3 * ENVELOPE + agents * (OUTBOX_MAX + ACTION_MAX + 2 * BATCH_ITEM)


def low_pass_filter(run: str, hosts: Iterable[Sequence[int]] | None = None) -> list[dict]:
    """The filter rules of ``run`` (``run`` '*': every run), ``hosts``: the ids of each host
    that takes batches (their reply keys get a bound each)."""
    root = P.run_root(run) if run != "*" else f"vgai/@v{P.VERSION}/*"

    def rule(rid: str, keys: list[str], limit: int) -> dict:
        return {"id": rid, "flows": ["ingress"], "messages": ["put", "reply"],
                "key_exprs": keys, "size_limit": int(limit)}

    rules = [rule("vgai-action-size", [f"{root}/agent/*/action"], ACTION_MAX),
             rule("vgai-outbox-size", [f"{root}/agent/*/outbox"], OUTBOX_MAX)]
    for ids in hosts or ():
        name = P.host_name(list(ids))
        rules.append(rule(f"vgai-reply-size-{name}", [f"{root}/host/{name}/reply"],
                          reply_max(len(ids))))
    return rules


def router_limits(run: str, hosts: Iterable[Sequence[int]] | None = None,
                  max_message_size: int = MAX_MESSAGE_BYTES) -> dict:
    """The config sections of a router of ``run``: filters and the reassembly bound."""
    return {"low_pass_filter": low_pass_filter(run, hosts),
            "transport": {"link": {"rx": {"max_message_size": int(max_message_size)}}}}


__all__ = ["ACTION_MAX", "MAX_MESSAGE_BYTES", "OUTBOX_MAX", "low_pass_filter", "reply_max",
           "router_limits"]
