"""Wire contract of the distributed runtime: Zenoh key layout and binary message schemas.

Stated here once; implemented in four modules whose public names this one re-exports (so
``from vgai_world.runtime import protocol as P`` reaches all of it): ``keys`` (the key layout,
``<run>`` and host names), ``envelope`` (the binary envelope, ``ProtocolError``, the array
checks), ``messages`` (each message type's encoder and decoder, ``COUNTERS``) and
``link_messages`` (the ``world/links`` messages, ns-3's reason names).

Key layout (everything under one versioned root and a run id, so two runs never meet)::

    vgai/@v1/<run>/world/alive        liveliness token of the world process (hosts the radio)
    vgai/@v1/<run>/world/config       JSON   world -> any   resolved configs, before step 0
                                      (also a queryable on the same key, for late joiners)
    vgai/@v1/<run>/world/ids          queryable: agent ids for ``vgai agent --id auto``
    vgai/@v1/<run>/world/state        "state"  world -> any   per step t: r(t), v(t), u(t), fallback
    vgai/@v1/<run>/world/links        "link_edges" radio -> any  per step t: every link's status
                                      (older worlds: "links", the dense status matrix)
    vgai/@v1/<run>/world/end          "end"    world -> any   final state and counters; run over
    vgai/@v1/<run>/agent/<i>/alive    liveliness token of agent i (declared by its host)
    vgai/@v1/<run>/agent/<i>/obs      "obs"    world -> i     own r(t), v(t) [, camera strip]
    vgai/@v1/<run>/agent/<i>/inbox    "inbox"  radio -> i     neighbours' outboxes of t-1
    vgai/@v1/<run>/agent/<i>/action   "action" i -> world     u_i(t)
    vgai/@v1/<run>/agent/<i>/outbox   "outbox" i -> radio     what i broadcasts at t
    vgai/@v1/<run>/recorder/alive     liveliness token of a recorder (``vgai record``)
    vgai/@v1/<run>/host/<h>/alive     liveliness token of agent host <h> (it takes batches)
    vgai/@v1/<run>/host/<h>/inbox     "batch"  world -> h: one step's inboxes of h's agents
    vgai/@v1/<run>/host/<h>/obs       "batch"  world -> h: their observations
    vgai/@v1/<run>/host/<h>/reply     "batch"  h -> world: their outboxes, then actions (a pair
                                      of batches: ``encode_pair``)

``<run>`` matches ``[A-Za-z0-9_-]{1,64}``; ``<i>`` is the decimal agent index. An agent host
subscribes to its agents' ``obs`` and ``inbox`` keys only and publishes only their ``action`` and
``outbox``: the radio is the only path between agents.

Host batches (``host/<h>/...``): ``<h>`` is the host's name, ``host_name(ids)``: ``agents-<a>-<b>``
for agents a..b-1, ``agents-<i>_<j>_...`` for a list, ``agents-<i>`` for one agent (the same as its
Zenoh user under access control). A batch on a host key (``BATCH_LEAVES``) carries,
unchanged, the per-agent messages that would otherwise each be a Zenoh sample on
``agent/<i>/<leaf>``, for agents of ``<h>`` only: ``host/<h>/inbox`` and ``host/<h>/obs`` one
``batch`` each, ``host/<h>/reply`` a pair (``PAIRS``: a batch of two batches, outboxes then
actions). The per-agent message stays the unit of the contract (the radio relays per agent,
the receivers check each message as if it had come on its agent's key, the recorder writes
each on its agent's key); batches only save Zenoh samples and Python callbacks: 4 per agent
and step on agent keys, 3 per host on host keys. A host declares ``host/<h>/alive`` when it
takes batches; the world then sends that host's agents' ``inbox`` and ``obs`` as batches and
keeps per-agent keys for every agent no live host token covers (hosts that claim their ids,
replay); hosts answer with one ``reply``, and both ends still accept every per-agent key.

``world/config`` is the one JSON payload: ``{"type": "config", "version": 1, "flock": {...},
"runtime": {...}, "controller": name, "checkpoint": path or null}``. Every other payload is one
self-describing little-endian message (never pickle)::

    header  "<4sBB"  magic b"VGAI", version (1), length L of the type name
            L bytes  type name, ASCII ("obs", "inbox", "action", "outbox", "state", "links",
                     "end", "link_edges", "batch")
            "<iIH"   t (int32 step), agent (uint32; 0xFFFFFFFF for world-wide messages),
                     number of arrays K
    K x     "<BB"    dtype code (1 uint8, 2 float32, 3 float64, 4 uint32, 5 int32, 6 uint64), ndim
            ndim x "<I" shape, then the raw C-order little-endian bytes of the array

Arrays per type (shapes checked on decode; N agents, M messages):

    obs     one array per field of ``OBS_FIELDS``, in its order (named ``AgentObs`` fields):
            position f64 (2,), velocity f64 (2,) [, image uint8 (H, 4W) or (H, 4W, C)]
    inbox   senders u32 (M,), sent_t i32 (M,), then M payloads f32|f64 (P_k,)
    action  action f64 (2,)                     (unsaturated is fine; the world saturates)
    outbox  payload f32|f64 (P,)               (P <= MAX_PAYLOAD)
    state   positions f64 (N, 2), velocities f64 (N, 2), applied f64 (N, 2), fallback u8 (N,),
            cost f64 (1,): eq. (2) so far, after u(t): the spread of v(1..t+1) summed
            [, lateness u32 (N,): real-time mode only, steps since agent i's last on-time action]
    link_edges  receivers u32 (E,), senders u32 (E,), codes u8 (E,), n u32 (1,): the links
            whose status is not NO_LINK, sorted by (receiver, sender), no duplicates, no
            i == j; codes[e] for the message senders[e] -> receivers[e], codes in
            ``LinkStatus``; every pair not listed is NO_LINK. O(E) bytes (the world publishes
            this one since format 2 of the links record; a 10,000-agent step is ~1.4 MB
            where the dense matrix is 100 MB)
            [, rx_dbm f32 (E,), snr_db f32 (E,), reason u8 (E,): the ns-3 backend's detail
            per link: received power and SNR (802.15.4: SINR) in dB, ``NO_VALUE`` where ns-3
            reported none, and ns-3's drop reason (``NS3_REASONS``; 0 none)]
    links   status u8 (N, N); status[i, j] for the message j -> i (the dense form worlds
            published before ``link_edges``; still decoded: ``decode_link_edges`` and
            ``decode_links`` read both)
    end     positions f64 (N, 2), velocities f64 (N, 2) at t = T, counters u64 (len COUNTERS,)
    batch   sizes u32 (K,), data u8 (sum of sizes,): K complete messages back to back, each
            its own envelope with its own t and agent (agent field 0xFFFFFFFF): on
            ``host/<h>/inbox`` and ``obs`` messages of that type; on ``host/<h>/reply`` a pair
            (``PAIRS``), two batches, of the outboxes, then of the actions. Items are decoded,
            checked and counted one by one, exactly as the same bytes on ``agent/<i>/<leaf>``
            would be

Decoding is strict: a wrong magic, version, type, dtype, shape, a float that is not finite or
exceeds ``MAX_MAGNITUDE`` in size, a truncated or trailing byte raises ``ProtocolError`` with
the reason; receivers log it, count it as malformed and carry on. docs/RUNTIME.md has the
step protocol and timing built on this.
"""

from __future__ import annotations

from vgai_world.core.controller import AgentObs, Message
from vgai_world.core.links.codes import LinkStatus  # one enum: radio, link models, wire
from vgai_world.runtime.envelope import (
    MAGIC,
    MAX_MAGNITUDE,
    TYPES,
    VERSION,
    WORLD,
    Envelope,
    ProtocolError,
    bounded,
    decode,
    encode,
    message_head,
)
from vgai_world.runtime.keys import (
    AGENT_LEAVES,
    BATCH_LEAVES,
    HOST_LEAVES,
    HOST_PREFIX,
    PAIRS,
    RECORDER_LEAVES,
    ROOT,
    WORLD_LEAVES,
    agent_key,
    agents_wildcard,
    check_run,
    host_ids,
    host_key,
    host_name,
    hosts_wildcard,
    parse_agent_key,
    parse_host_key,
    recorder_key,
    run_root,
    world_key,
)
from vgai_world.runtime.link_messages import (
    NO_VALUE,
    NS3_MORE_REASONS,
    NS3_REASONS,
    decode_link_detail,
    decode_link_edges,
    decode_links,
    encode_link_edges,
    encode_links,
    ns3_reason,
)
from vgai_world.runtime.messages import (
    COUNTERS,
    COUNTERS_V1,
    LINK_TYPES,
    MAX_PAYLOAD,
    OBS_FIELDS,
    ObsField,
    decode_action,
    decode_batch,
    decode_end,
    decode_inbox,
    decode_inbox_arrays,
    decode_obs,
    decode_outbox,
    decode_pair,
    decode_state,
    encode_action,
    encode_batch,
    encode_end,
    encode_inbox,
    encode_inboxes,
    encode_obs,
    encode_outbox,
    encode_pair,
    encode_policy_error,
    encode_state,
    inbox_layout,
    state_lateness,
)

__all__ = [
    "AGENT_LEAVES", "AgentObs", "BATCH_LEAVES", "COUNTERS", "COUNTERS_V1", "Envelope",
    "HOST_LEAVES", "HOST_PREFIX", "LINK_TYPES", "LinkStatus", "MAGIC", "MAX_MAGNITUDE",
    "MAX_PAYLOAD", "Message", "NO_VALUE", "NS3_MORE_REASONS", "NS3_REASONS", "OBS_FIELDS",
    "ObsField", "PAIRS", "ProtocolError", "RECORDER_LEAVES", "ROOT", "TYPES", "VERSION", "WORLD",
    "WORLD_LEAVES", "agent_key", "agents_wildcard", "bounded", "check_run", "decode",
    "decode_action", "decode_batch", "decode_end", "decode_inbox", "decode_inbox_arrays",
    "decode_link_detail", "decode_link_edges", "decode_links", "decode_obs", "decode_outbox",
    "decode_pair", "decode_state", "encode", "encode_action", "encode_batch", "encode_end",
    "encode_inbox", "encode_inboxes", "encode_link_edges", "encode_links", "encode_obs",
    "encode_outbox", "encode_pair", "encode_policy_error", "encode_state", "host_ids", "host_key",
    "host_name", "hosts_wildcard", "inbox_layout", "message_head", "ns3_reason", "parse_agent_key",
    "parse_host_key", "recorder_key", "run_root", "state_lateness", "world_key",
]
