"""Wire contract of the distributed runtime: Zenoh key layout and binary message schemas.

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

import math
import re
import struct
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from vgai_world.core.controller import AgentObs, Message
from vgai_world.core.links.codes import LinkStatus  # one enum: radio, link models, wire

VERSION = 1
ROOT = f"vgai/@v{VERSION}"
MAGIC = b"VGAI"
WORLD = 0xFFFFFFFF
"""Agent field of world-wide messages (state, links, end)."""
MAX_PAYLOAD = 1 << 16
"""Largest outbox payload, in elements."""
MAX_MAGNITUDE = 1e6
"""Largest |value| of any float on the wire. Nothing vgai sends comes near it (positions and
velocities are metres and m/s, actions are saturated at 30, the learned messages are
LayerNorm'd features or tanh-bounded hidden states), while a liar's 1e30 or 1e300 would still
be a finite number that a GNN sums into its neighbours' features: such a message is malformed,
so it costs no more than losing it."""
AGENT_LEAVES = ("alive", "obs", "inbox", "action", "outbox")
WORLD_LEAVES = ("alive", "config", "ids", "state", "links", "end")
TYPES = ("obs", "inbox", "action", "outbox", "state", "links", "end", "link_edges", "batch")
HOST_LEAVES = ("alive", "inbox", "obs", "reply")
"""Leaves of ``host/<h>/``: the host's liveliness token and its batch keys."""
PAIRS = {"reply": ("outbox", "action")}
"""Batch key -> the agent leaves of its two halves, in order (``encode_pair``). A host answers
a step with one ``reply`` (its agents' outboxes, then their actions: one sample and one world
callback per host and step, not two). The world's side stays two batches, ``inbox`` then
``obs``, so that a host decodes its inboxes while the world still renders; one pair there
measured slower (BENCHMARKS.md, "Agents stepped together")."""
BATCH_LEAVES = {"inbox": ("inbox",), "obs": ("obs",), **PAIRS}
"""Batch key -> the agent leaves it carries: one for a plain batch, two for a pair."""
LINK_TYPES = ("link_edges", "links")
"""Message types of the ``world/links`` key: the sparse one worlds publish, the older dense one."""
COUNTERS = ("steps", "sent", "delivered", "dropped_loss", "dropped_budget", "late", "absent",
            "malformed", "stale", "published_obs", "published_inbox", "published_state",
            "published_links", "received_action", "received_outbox",
            "dropped_collided", "sender_down", "receiver_down", "in_flight", "delivered_late",
            "dropped_stale", "overruns", "duplicate", "policy_error", "stray", "rejected",
            "lost_in_flight", "dropped_implausible")
"""Runtime counters, in the order the ``end`` message carries them (see docs/RUNTIME.md). New
counters are only ever appended: an ``end`` message with only a prefix of them (an older world
or recording) decodes, the missing ones read 0."""
COUNTERS_V1 = 15
"""Number of counters the first ``end`` messages carried (the shortest prefix accepted)."""

_RUN_RE = re.compile(r"^[A-Za-z0-9_-]{1,64}$")
_HEAD = struct.Struct("<4sBB")
_BODY = struct.Struct("<iIH")
_ARR = struct.Struct("<BB")
_ARR1 = struct.Struct("<BBI")
"""A one-dimensional array's header: dtype code, ndim (1), length."""
_SHAPES = [struct.Struct(f"<{k}I") for k in range(5)]
_DTYPES = {1: np.dtype("<u1"), 2: np.dtype("<f4"), 3: np.dtype("<f8"), 4: np.dtype("<u4"),
           5: np.dtype("<i4"), 6: np.dtype("<u8")}
_CODES = {v: k for k, v in _DTYPES.items()}
_FLOATS = (np.dtype("<f4"), np.dtype("<f8"))


class ProtocolError(ValueError):
    """A payload or key does not follow the wire contract; the message says what is wrong."""


# ---------------------------------------------------------------------------------------- keys


def check_run(run: str) -> str:
    if not isinstance(run, str) or not _RUN_RE.match(run):
        raise ProtocolError(f"run id {run!r}: use 1-64 characters from [A-Za-z0-9_-]")
    return run


def agent_key(run: str, i: int, leaf: str) -> str:
    """``vgai/@v1/<run>/agent/<i>/<leaf>``."""
    if leaf not in AGENT_LEAVES:
        raise ProtocolError(f"agent key leaf {leaf!r}: use one of {AGENT_LEAVES}")
    return f"{ROOT}/{check_run(run)}/agent/{int(i)}/{leaf}"


def agents_wildcard(run: str, leaf: str) -> str:
    """``vgai/@v1/<run>/agent/*/<leaf>``: every agent's ``leaf`` key."""
    if leaf not in AGENT_LEAVES:
        raise ProtocolError(f"agent key leaf {leaf!r}: use one of {AGENT_LEAVES}")
    return f"{ROOT}/{check_run(run)}/agent/*/{leaf}"


def world_key(run: str, leaf: str) -> str:
    """``vgai/@v1/<run>/world/<leaf>``."""
    if leaf not in WORLD_LEAVES:
        raise ProtocolError(f"world key leaf {leaf!r}: use one of {WORLD_LEAVES}")
    return f"{ROOT}/{check_run(run)}/world/{leaf}"


def run_root(run: str) -> str:
    """``vgai/@v1/<run>``: the key space of one run (``run_root(run) + "/**"`` is all of it)."""
    return f"{ROOT}/{check_run(run)}"


RECORDER_LEAVES = ("alive", "summary", "malformed")


def recorder_key(run: str, leaf: str = "alive") -> str:
    """``vgai/@v1/<run>/recorder/<leaf>``: a recorder's liveliness token (``alive``) or the
    topic of its summary document (``summary``) or of payloads it could not decode
    (``malformed``) in the recording."""
    if leaf not in RECORDER_LEAVES:
        raise ProtocolError(f"recorder key leaf {leaf!r}: use one of {RECORDER_LEAVES}")
    return f"{run_root(run)}/recorder/{leaf}"


def parse_agent_key(key: str, run: str, leaf: str) -> int:
    """The agent index of ``vgai/@v1/<run>/agent/<i>/<leaf>``; ProtocolError otherwise."""
    prefix, suffix = f"{ROOT}/{run}/agent/", f"/{leaf}"
    if not (key.startswith(prefix) and key.endswith(suffix)):
        raise ProtocolError(f"key {key!r} is not {prefix}<i>{suffix}")
    mid = key[len(prefix):-len(suffix)]
    if not mid.isdigit() or (len(mid) > 1 and mid[0] == "0"):
        raise ProtocolError(f"key {key!r}: agent index {mid!r} is not a decimal integer")
    return int(mid)


HOST_PREFIX = "agents"
"""Host names are ``agents-...`` (``host_name``): the same as the host's Zenoh user."""


def host_name(ids: Sequence[int] | None) -> str:
    """The name of the host of ``ids``: ``agents-0-4`` for 0..3, ``agents-1_5_7``, ``agents-3``
    for one agent, or ``agents`` (None: a host that claims its ids, which takes no batches)."""
    if ids is None:
        return HOST_PREFIX
    ids = sorted(int(i) for i in ids)
    if not ids:
        raise ProtocolError("a host needs at least one agent id")
    if len(ids) > 1 and ids == list(range(ids[0], ids[-1] + 1)):
        return f"{HOST_PREFIX}-{ids[0]}-{ids[-1] + 1}"
    return f"{HOST_PREFIX}-" + "_".join(map(str, ids))


_HOST_RANGE = re.compile(r"^agents-(0|[1-9][0-9]*)-([1-9][0-9]*)$")
_HOST_LIST = re.compile(r"^agents-(0|[1-9][0-9]*)(_(0|[1-9][0-9]*))*$")


def host_ids(name: str) -> tuple[int, ...]:
    """The agent ids of host ``name`` (``host_name``'s inverse); ProtocolError for anything
    else, ``agents`` (a claiming host) included."""
    m = _HOST_RANGE.match(name)
    if m:
        a, b = int(m.group(1)), int(m.group(2))
        if b - a < 2:
            raise ProtocolError(f"host name {name!r}: a range needs two or more agents")
        return tuple(range(a, b))
    if _HOST_LIST.match(name):
        ids = tuple(int(x) for x in name[len(HOST_PREFIX) + 1:].split("_"))
        if list(ids) != sorted(set(ids)) or (len(ids) > 1 and host_name(ids) != name):
            raise ProtocolError(f"host name {name!r}: ids must be distinct and ascending, and a "
                                f"contiguous block is written agents-<a>-<b>")
        return ids
    raise ProtocolError(f"host name {name!r} is not agents-<a>-<b> or agents-<i>[_<j>...]")


def host_key(run: str, host: str, leaf: str) -> str:
    """``vgai/@v1/<run>/host/<host>/<leaf>``: a host's liveliness token or batch key."""
    if leaf not in HOST_LEAVES:
        raise ProtocolError(f"host key leaf {leaf!r}: use one of {HOST_LEAVES}")
    host_ids(host)
    return f"{ROOT}/{check_run(run)}/host/{host}/{leaf}"


def hosts_wildcard(run: str, leaf: str) -> str:
    """``vgai/@v1/<run>/host/*/<leaf>``: every host's ``leaf`` key."""
    if leaf not in HOST_LEAVES:
        raise ProtocolError(f"host key leaf {leaf!r}: use one of {HOST_LEAVES}")
    return f"{ROOT}/{check_run(run)}/host/*/{leaf}"


def parse_host_key(key: str, run: str, leaf: str | None = None) -> tuple[str, str]:
    """(host name, leaf) of ``vgai/@v1/<run>/host/<h>/<leaf>``; ProtocolError otherwise."""
    prefix = f"{ROOT}/{run}/host/"
    parts = key[len(prefix):].split("/") if key.startswith(prefix) else []
    if len(parts) != 2 or parts[1] not in HOST_LEAVES or (leaf is not None and parts[1] != leaf):
        raise ProtocolError(f"key {key!r} is not {prefix}<host>/{leaf or '<leaf>'}")
    host_ids(parts[0])
    return parts[0], parts[1]


# ------------------------------------------------------------------------------------ envelope


@dataclass(frozen=True)
class Envelope:
    """A decoded message before its type-specific checks."""

    type: str
    t: int
    agent: int
    arrays: tuple[np.ndarray, ...]


def encode(type_: str, t: int, agent: int, arrays: list[np.ndarray] | tuple[np.ndarray, ...]
           ) -> bytes:
    """Serialize one message; arrays must already have a wire dtype."""
    if type_ not in TYPES:
        raise ProtocolError(f"message type {type_!r}: use one of {TYPES}")
    name = type_.encode()
    parts = [_HEAD.pack(MAGIC, VERSION, len(name)), name, _BODY.pack(t, agent, len(arrays))]
    for a in arrays:
        a = np.ascontiguousarray(a)
        code = _CODES.get(a.dtype.newbyteorder("<") if a.dtype.byteorder == ">" else a.dtype)
        if code is None:
            raise ProtocolError(f"dtype {a.dtype} cannot go on the wire; use {list(_CODES)}")
        parts.append(_ARR.pack(code, a.ndim))
        parts.append(struct.pack(f"<{a.ndim}I", *a.shape))
        parts.append(a.astype(_DTYPES[code], copy=False).tobytes())
    return b"".join(parts)


def decode(buf: bytes | bytearray | memoryview, expect: str | None = None) -> Envelope:
    """Parse the envelope strictly; ``expect`` checks the type name."""
    mv = memoryview(buf).cast("B")
    n = len(mv)
    if n < _HEAD.size:
        raise ProtocolError(f"{n} bytes is shorter than the {_HEAD.size}-byte header")
    magic, version, name_len = _HEAD.unpack_from(mv, 0)
    if magic != MAGIC:
        raise ProtocolError(f"bad magic {bytes(magic)!r}, expected {MAGIC!r}")
    if version != VERSION:
        raise ProtocolError(f"message version {version}; this build speaks version {VERSION}")
    off = _HEAD.size
    if off + name_len + _BODY.size > n:
        raise ProtocolError("truncated header")
    try:
        type_ = bytes(mv[off:off + name_len]).decode("ascii")
    except UnicodeDecodeError:
        raise ProtocolError("type name is not ASCII") from None
    if type_ not in TYPES:
        raise ProtocolError(f"unknown message type {type_!r}")
    if expect is not None and type_ != expect:
        raise ProtocolError(f"got a {type_!r} message where {expect!r} was expected")
    off += name_len
    t, agent, k = _BODY.unpack_from(mv, off)
    off += _BODY.size
    arrays = []
    for idx in range(k):
        if off + _ARR.size > n:
            raise ProtocolError(f"truncated before array {idx}")
        code, ndim = _ARR.unpack_from(mv, off)
        off += _ARR.size
        if code not in _DTYPES:
            raise ProtocolError(f"array {idx}: unknown dtype code {code}")
        if ndim > 4:
            raise ProtocolError(f"array {idx}: ndim {ndim} > 4")
        if off + 4 * ndim > n:
            raise ProtocolError(f"array {idx}: truncated shape")
        shape = _SHAPES[ndim].unpack_from(mv, off)
        off += 4 * ndim
        dt = _DTYPES[code]
        size = math.prod(shape) * dt.itemsize
        if off + size > n:
            raise ProtocolError(f"array {idx}: shape {shape} needs {size} bytes, {n - off} left")
        arr = np.frombuffer(mv, dtype=dt, count=size // dt.itemsize, offset=off).reshape(shape)
        if code in (2, 3) and not bounded(arr):
            raise ProtocolError(f"array {idx}: non-finite values or |value| > "
                                f"MAX_MAGNITUDE={MAX_MAGNITUDE:g}")
        arrays.append(arr)
        off += size
    if off != n:
        raise ProtocolError(f"{n - off} trailing bytes after {k} arrays")
    return Envelope(type_, t, agent, tuple(arrays))


def bounded(arr: np.ndarray) -> bool:
    """Every element finite and at most ``MAX_MAGNITUDE`` in size (NaN fails the test)."""
    return arr.size == 0 or bool(np.abs(arr).max() <= MAX_MAGNITUDE)


def _need(env: Envelope, idx: int, dtypes: tuple[np.dtype, ...], shape: tuple[int | None, ...]
          ) -> np.ndarray:
    a = env.arrays[idx]
    if a.dtype not in dtypes:
        raise ProtocolError(f"{env.type} array {idx}: dtype {a.dtype}, expected "
                            f"{' or '.join(str(d) for d in dtypes)}")
    if a.ndim != len(shape) or any(s is not None and s != d for s, d in zip(shape, a.shape,
                                                                         strict=True)):
        raise ProtocolError(f"{env.type} array {idx}: shape {a.shape}, expected {shape}")
    return a


def _count(env: Envelope, *allowed: int) -> None:
    if len(env.arrays) not in allowed:
        raise ProtocolError(f"{env.type}: {len(env.arrays)} arrays, expected "
                            f"{' or '.join(map(str, allowed))}")


_F8 = (np.dtype("<f8"),)
_U1 = (np.dtype("<u1"),)

# ------------------------------------------------------------------------------ typed messages


@dataclass(frozen=True)
class ObsField:
    """One named field of the ``obs`` message: an ``AgentObs`` attribute and its wire array."""

    name: str
    """The ``AgentObs`` attribute (and the recorded document's field)."""
    dtype: np.dtype
    shapes: tuple[tuple[int | None, ...], ...]
    """Accepted shapes (None: any size along that axis)."""
    optional: bool = False
    """None in ``AgentObs`` when the world does not serve it (e.g. no camera)."""


OBS_FIELDS = (
    ObsField("position", np.dtype("<f8"), ((2,),)),
    ObsField("velocity", np.dtype("<f8"), ((2,),)),
    ObsField("image", np.dtype("<u1"), ((None, None), (None, None, None)), optional=True),
)
"""The ``obs`` schema: its arrays in this order, one per field. A sensor is added by appending
a field here and to ``AgentObs`` (optional ones after the required ones). An absent optional
field is left out at the end of the message, and sent as an empty array when a later one is
present, so messages written before a field existed still decode (the field is None)."""


def encode_obs(obs: AgentObs) -> bytes:
    values = [getattr(obs, f.name) for f in OBS_FIELDS]
    while values and values[-1] is None and OBS_FIELDS[len(values) - 1].optional:
        values.pop()  # absent trailing optional fields are not sent
    arrays = []
    for f, v in zip(OBS_FIELDS, values, strict=False):
        if v is None and not f.optional:
            raise ProtocolError(f"obs field {f.name!r} is required")
        arrays.append(np.zeros(0, f.dtype) if v is None else np.asarray(v, f.dtype))
    return encode("obs", obs.t, obs.agent, arrays)


_OBS_HEAD = _HEAD.pack(MAGIC, VERSION, len("obs")) + b"obs"
_OBS_STATE = _BODY.size + 2 * (_ARR1.size + 16)
"""Bytes after ``_OBS_HEAD`` of an obs without an image: t, agent, K = 2, two f8 (2,) arrays."""


def decode_obs(buf: bytes | memoryview) -> AgentObs:
    mv = memoryview(buf).cast("B")
    h = len(_OBS_HEAD)
    # the common obs (own state, no image) read in place; anything else: the generic path
    if len(mv) == h + _OBS_STATE and mv[:h] == _OBS_HEAD:
        t, agent, k = _BODY.unpack_from(mv, h)
        a0, a1 = h + _BODY.size, h + _BODY.size + _ARR1.size + 16
        if k == 2 and _ARR1.unpack_from(mv, a0) == _ARR1.unpack_from(mv, a1) == (3, 1, 2):
            r = np.frombuffer(mv, "<f8", 2, a0 + _ARR1.size).copy()
            v = np.frombuffer(mv, "<f8", 2, a1 + _ARR1.size).copy()
            if bounded(r) and bounded(v):
                return AgentObs(t, agent, r, v)
    env = decode(buf, "obs")
    n_required = sum(not f.optional for f in OBS_FIELDS)
    _count(env, *range(n_required, len(OBS_FIELDS) + 1))
    values: dict[str, np.ndarray | None] = {f.name: None for f in OBS_FIELDS}
    for k, (f, a) in enumerate(zip(OBS_FIELDS, env.arrays, strict=False)):
        if f.optional and a.size == 0 and a.ndim == 1:
            continue  # placeholder of an absent field
        if a.dtype != f.dtype or not any(_fits(a.shape, s) for s in f.shapes):
            raise ProtocolError(f"obs array {k} ({f.name}): {a.dtype} {a.shape}, expected "
                                f"{f.dtype} of shape {' or '.join(map(str, f.shapes))}")
        values[f.name] = a.copy()
    return AgentObs(env.t, env.agent, **values)


def _fits(shape: tuple[int, ...], want: tuple[int | None, ...]) -> bool:
    return len(shape) == len(want) and all(w is None or w == d for w, d in zip(want, shape,
                                                                                strict=True))


def encode_inbox(t: int, agent: int, inbox: list[Message]) -> bytes:
    arrays = [np.array([m.sender for m in inbox], "<u4"), np.array([m.t for m in inbox], "<i4")]
    arrays += [_payload(m.payload) for m in inbox]
    return encode("inbox", t, agent, arrays)


def decode_inbox(buf: bytes | memoryview) -> tuple[int, int, list[Message]]:
    t, agent, senders, sent, payloads = decode_inbox_arrays(buf)
    msgs = [Message(s, ts, p) for s, ts, p in zip(senders.tolist(), sent.tolist(), payloads,
                                                  strict=True)]
    return t, agent, msgs


def decode_inbox_arrays(buf: bytes | memoryview
                        ) -> tuple[int, int, np.ndarray, np.ndarray, list[np.ndarray] | np.ndarray]:
    """(t, agent, senders u32 (M,), sent_t i32 (M,), M payloads) of an ``inbox``: what
    ``decode_inbox`` returns, before it is made into ``Message`` s (receivers check the
    arrays at once). The payloads are one (M, P) array (a row per message) when they share a
    dtype and size, the common form, else a list. Same checks and errors as the generic
    decoder, which it falls back to for anything but the common form."""
    fast = _inbox_fast(buf)
    if fast is not None:
        return fast
    env = decode(buf, "inbox")
    if len(env.arrays) < 2:
        raise ProtocolError(f"inbox: {len(env.arrays)} arrays, expected at least 2")
    senders = _need(env, 0, (np.dtype("<u4"),), (None,))
    sent = _need(env, 1, (np.dtype("<i4"),), (len(senders),))
    if len(env.arrays) != 2 + len(senders):
        raise ProtocolError(f"inbox: {len(senders)} senders but {len(env.arrays) - 2} payloads")
    payloads = [_need(env, 2 + k, _FLOATS, (None,)).copy() for k in range(len(senders))]
    return env.t, env.agent, senders.copy(), sent.copy(), payloads


_INBOX_HEAD = _HEAD.pack(MAGIC, VERSION, len("inbox")) + b"inbox"
_ACTION_HEAD = _HEAD.pack(MAGIC, VERSION, len("action")) + b"action"
_OUTBOX_HEAD = _HEAD.pack(MAGIC, VERSION, len("outbox")) + b"outbox"


def inbox_layout(b: bytes | memoryview) -> tuple[int, int, int, int] | None:
    """(t, agent, M, payload record width) of an inbox whose payloads share one record width
    (the fixed parts only: the records themselves are checked by the caller, one inbox here or
    a whole batch in ``batch_codec``); None else."""
    n, off = len(b), len(_INBOX_HEAD) + _BODY.size
    if n < off + 2 * _ARR1.size or b[:len(_INBOX_HEAD)] != _INBOX_HEAD:
        return None
    t, agent, k = _BODY.unpack_from(b, len(_INBOX_HEAD))
    code0, nd0, m = _ARR1.unpack_from(b, off)
    end_sent = off + 2 * _ARR1.size + 8 * m
    if (code0, nd0) != (4, 1) or k != 2 + m or end_sent > n:
        return None
    if _ARR1.unpack_from(b, off + _ARR1.size + 4 * m) != (5, 1, m):
        return None
    rest = n - end_sent
    if m == 0:
        return (t, agent, 0, 0) if rest == 0 else None
    if rest % m:
        return None
    return t, agent, m, rest // m


def _inbox_fast(buf: bytes | memoryview
                ) -> tuple[int, int, np.ndarray, np.ndarray, np.ndarray] | None:
    """The common inbox (payloads of one dtype and size) in O(1) numpy calls instead of a few
    per message; None for anything else, which the generic decoder then checks (and rejects
    with its reason). Payloads are rows of one copied (M, P) array."""
    mv = memoryview(buf).cast("B")
    lay = inbox_layout(mv)
    if lay is None:
        return None
    t, agent, m, width = lay
    off = len(_INBOX_HEAD) + _BODY.size
    senders = np.frombuffer(mv, "<u4", m, off + _ARR1.size).copy()
    sent = np.frombuffer(mv, "<i4", m, off + 2 * _ARR1.size + 4 * m).copy()
    if m == 0:
        return t, agent, senders, sent, np.zeros((0, 0))
    if width < _ARR1.size:
        return None
    end_sent = off + 2 * _ARR1.size + 8 * m
    rest = width * m
    rows = np.frombuffer(mv, np.uint8, rest, end_sent).reshape(m, width)
    code, nd, size = _ARR1.unpack_from(mv, end_sent)
    if code not in (2, 3) or nd != 1 or _ARR1.size + size * _DTYPES[code].itemsize != width:
        return None
    if not (rows[:, :_ARR1.size] == rows[0, :_ARR1.size]).all():
        return None
    pay = np.ascontiguousarray(rows[:, _ARR1.size:]).view(_DTYPES[code])
    if not bounded(pay):
        return None  # the generic decoder says which array
    return t, agent, senders, sent, pay


def encode_inboxes(t: int, n: int, recv: np.ndarray, send: np.ndarray, sent_t: np.ndarray,
                   payloads: Sequence[np.ndarray], which: np.ndarray) -> list[bytes]:
    """Every agent's ``inbox`` of step t at once, byte for byte ``encode_inbox(t, i, ...)``:
    the frames delivered at t, sorted by receiver (``recv``, ``send``, ``sent_t``: (M,) per
    frame, in inbox order), frame m carrying ``payloads[which[m]]`` (each distinct payload is
    serialized once, not once per receiver)."""
    recv = np.asarray(recv, np.int64)
    if len(recv) and (np.diff(recv) < 0).any():
        raise ValueError("encode_inboxes: frames must be sorted by receiver")
    wire = [_payload(p) for p in payloads]
    wire = [q.astype(_FLOATS[q.dtype.itemsize == 8], copy=False) for q in wire]
    blocks = [_ARR1.pack(_CODES[q.dtype], 1, len(q)) + q.tobytes() for q in wire]
    width = len(blocks[0]) if blocks else 0
    bounds = np.searchsorted(recv, np.arange(n + 1)).tolist()
    snd = np.asarray(send).astype("<u4").tobytes()
    sts = np.asarray(sent_t).astype("<i4").tobytes()
    which = np.asarray(which, np.int64)
    spans = list(zip(bounds, bounds[1:], strict=False))
    if all(len(b) == width for b in blocks):  # one size: gather rows instead of joining bytes
        # one opaque record per payload: a gather of records is a memcpy each, not per byte
        table = np.frombuffer(b"".join(blocks), np.dtype((np.void, max(width, 1))))
        body = table[which].tobytes() if len(which) and width else b""
        frame = [body[lo * width:hi * width] for lo, hi in spans]
    else:
        wl = which.tolist()
        frame = [b"".join(blocks[w] for w in wl[lo:hi]) for lo, hi in spans]
    out = []
    for i, (lo, hi) in enumerate(spans):
        m = hi - lo
        out.append(b"".join((_INBOX_HEAD, _BODY.pack(t, i, 2 + m), _ARR1.pack(4, 1, m),
                             snd[4 * lo:4 * hi], _ARR1.pack(5, 1, m), sts[4 * lo:4 * hi],
                             frame[i])))
    return out


def _encode_one(head: bytes, t: int, agent: int, a: np.ndarray) -> bytes:
    """``encode`` of a one-array message whose array is 1-D float, byte for byte."""
    a = a.astype(_FLOATS[a.dtype.itemsize == 8], copy=False)
    return b"".join((head, _BODY.pack(t, agent, 1), _ARR1.pack(_CODES[a.dtype], 1, len(a)),
                     a.tobytes()))


def encode_action(t: int, agent: int, action: np.ndarray) -> bytes:
    return _encode_one(_ACTION_HEAD, t, agent, np.asarray(action, "<f8").reshape(2))


def encode_policy_error(t: int, agent: int) -> bytes:
    """An ``action`` with no array: agent ``agent``'s policy raised at step t, so the world
    applies the fallback now (counted ``policy_error``) instead of waiting for the deadline."""
    return encode("action", t, agent, [])


def decode_action(buf: bytes | memoryview) -> tuple[int, int, np.ndarray | None]:
    """(t, agent, u); u is None for ``encode_policy_error``'s message."""
    fast = _one_array_fast(buf, _ACTION_HEAD, 1)
    if fast is not None and fast[2].dtype == _F8[0] and len(fast[2]) == 2:
        return fast
    env = decode(buf, "action")
    _count(env, 0, 1)
    if not env.arrays:
        return env.t, env.agent, None
    return env.t, env.agent, _need(env, 0, _F8, (2,)).copy()


def encode_outbox(t: int, agent: int, payload: np.ndarray) -> bytes:
    return _encode_one(_OUTBOX_HEAD, t, agent, _payload(payload))


def decode_outbox(buf: bytes | memoryview) -> tuple[int, int, np.ndarray]:
    fast = _one_array_fast(buf, _OUTBOX_HEAD, 1)
    if fast is not None and len(fast[2]) <= MAX_PAYLOAD:
        return fast
    env = decode(buf, "outbox")
    _count(env, 1)
    p = _need(env, 0, _FLOATS, (None,))
    if len(p) > MAX_PAYLOAD:
        raise ProtocolError(f"outbox payload of {len(p)} elements > MAX_PAYLOAD={MAX_PAYLOAD}")
    return env.t, env.agent, p.copy()


def _one_array_fast(buf: bytes | memoryview, head: bytes, k: int
                    ) -> tuple[int, int, np.ndarray] | None:
    """(t, agent, a copy of its one finite float (P,) array) of a well-formed one-array
    message with the type of ``head``; None for anything else (the generic decoder decides)."""
    mv = memoryview(buf).cast("B")
    off = len(head) + _BODY.size
    if len(mv) < off + _ARR1.size or mv[:len(head)] != head:
        return None
    t, agent, got = _BODY.unpack_from(mv, len(head))
    code, nd, size = _ARR1.unpack_from(mv, off)
    if got != k or nd != 1 or code not in (2, 3):
        return None
    dt = _DTYPES[code]
    if off + _ARR1.size + size * dt.itemsize != len(mv):
        return None
    a = np.frombuffer(mv, dt, size, off + _ARR1.size).copy()
    if not bounded(a):
        return None
    return t, agent, a


def encode_state(t: int, positions: np.ndarray, velocities: np.ndarray, applied: np.ndarray,
                 fallback: np.ndarray, cost: float = 0.0, lateness: np.ndarray | None = None
                 ) -> bytes:
    """``lateness`` (N,) steps (real-time mode only; left off otherwise): 0 if agent i's action
    of t was in by the tick, else t minus the step of its last action that was."""
    arrays = [np.asarray(positions, "<f8"), np.asarray(velocities, "<f8"),
              np.asarray(applied, "<f8"), np.asarray(fallback, np.uint8), np.array([cost], "<f8")]
    if lateness is not None:
        arrays.append(np.asarray(lateness, "<u4"))
    return encode("state", t, WORLD, arrays)


def decode_state(buf: bytes
                 ) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """(t, positions, velocities, applied, fallback, cost so far); ``state_lateness`` has the
    optional sixth array."""
    env = decode(buf, "state")
    _count(env, 5, 6)
    n = env.arrays[0].shape[0] if env.arrays[0].ndim == 2 else -1
    if len(env.arrays) == 6:
        _need(env, 5, (np.dtype("<u4"),), (n,))
    return (env.t, _need(env, 0, _F8, (n, 2)), _need(env, 1, _F8, (n, 2)),
            _need(env, 2, _F8, (n, 2)), _need(env, 3, _U1, (n,)).astype(bool),
            float(_need(env, 4, _F8, (1,))[0]))


def state_lateness(buf: bytes) -> np.ndarray | None:
    """The (N,) uint32 lateness of a real-time ``state`` message, None in lockstep."""
    env = decode(buf, "state")
    decode_state(buf)  # validates every array
    return env.arrays[5].copy() if len(env.arrays) == 6 else None


def encode_links(t: int, status: np.ndarray) -> bytes:
    """The dense ``links`` message (older worlds' form; small N and tests)."""
    return encode("links", t, WORLD, [np.asarray(status, np.uint8)])


NO_VALUE = -999.0
"""``link_edges`` detail: the value ns-3 did not report (JSON has no NaN)."""
NS3_REASONS = ("none", "unknown", "unsupported settings", "channel switching", "receiving",
               "transmitting", "sleeping", "powered off", "truncated tx",
               "busy decoding preamble", "preamble detect failure",
               "reception aborted by tx", "L-SIG failure", "HT-SIG failure", "SIG-A failure",
               "SIG-B failure", "U-SIG failure", "EHT-SIG failure",
               "preamble detection packet switch", "frame capture packet switch",
               "OBSS-PD CCA reset", "PPDU too late", "filtered", "DMG header failure",
               "DMG allocation ended", "signal detection aborted by tx")
"""``reason`` codes of ``link_edges`` for a LOST or COLLIDED link: 0 none, 1 + ns-3's
``WifiPhyRxfailureReason`` (the PHY dropped it), or one of ``NS3_MORE_REASONS``."""
NS3_MORE_REASONS = {252: "802.15.4 PHY drop", 253: "not detected", 254: "payload decode failed",
                    255: "MAC drop"}
"""Reasons ns-3's traces give beyond a PHY drop: 802.15.4's PHY drop (no reason given), a frame
that ended on the air with nothing detected at the receiver (too weak), a payload that failed
to decode (SINR too low), the sender's MAC dropping it (queue lifetime, channel access)."""


def ns3_reason(code: int) -> str:
    """The name of a ``link_edges`` reason code."""
    if code in NS3_MORE_REASONS:
        return NS3_MORE_REASONS[code]
    return NS3_REASONS[code] if code < len(NS3_REASONS) else f"reason {code}"


def encode_link_edges(t: int, n: int, receivers: np.ndarray, senders: np.ndarray,
                      codes: np.ndarray,
                      detail: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> bytes:
    """The ``link_edges`` message of step t: per-link codes of a graph on ``n`` agents, links
    sorted by (receiver, sender); NO_LINK entries are left out (they are implicit).
    ``detail`` (rx_dbm, snr_db, reason), per link like ``codes`` (NaN: not reported)."""
    codes = np.asarray(codes, np.uint8)
    keep = codes != LinkStatus.NO_LINK
    arrays = [np.asarray(receivers)[keep].astype("<u4"), np.asarray(senders)[keep].astype("<u4"),
              codes[keep], np.array([n], "<u4")]
    if detail is not None:
        rx, snr, reason = (np.asarray(a)[keep] for a in detail)
        arrays += [np.where(np.isfinite(rx), rx, NO_VALUE).astype("<f4"),
                   np.where(np.isfinite(snr), snr, NO_VALUE).astype("<f4"),
                   reason.astype(np.uint8)]
    return encode("link_edges", t, WORLD, arrays)


def decode_link_detail(buf: bytes) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(rx_dbm f32, snr_db f32 with NaN where not reported, reason u8), per link of a
    ``link_edges`` message that carries the ns-3 detail; None for one that does not."""
    env = decode(buf)
    if env.type != "link_edges" or len(env.arrays) != 7:
        return None
    e = len(env.arrays[0])
    rx = _need(env, 4, (np.dtype("<f4"),), (e,)).astype(np.float32)
    snr = _need(env, 5, (np.dtype("<f4"),), (e,)).astype(np.float32)
    reason = _need(env, 6, _U1, (e,)).copy()
    rx[rx == NO_VALUE] = np.nan
    snr[snr == NO_VALUE] = np.nan
    return rx, snr, reason


def decode_link_edges(buf: bytes) -> tuple[int, int, np.ndarray, np.ndarray, np.ndarray]:
    """(t, n, receivers int64 (E,), senders int64 (E,), codes u8 (E,)) of a ``link_edges``
    message, or of an older dense ``links`` one (its non-NO_LINK entries, row-major)."""
    env = decode(buf)
    if env.type == "links":
        t, status = decode_links(buf)
        recv, send = np.nonzero(status)
        return t, len(status), recv, send, status[recv, send]
    if env.type != "link_edges":
        raise ProtocolError(f"got a {env.type!r} message where 'link_edges' was expected")
    if len(env.arrays) != 7:  # 7: with the ns-3 detail
        _count(env, 4)
    recv = _need(env, 0, (np.dtype("<u4"),), (None,)).astype(np.int64)
    send = _need(env, 1, (np.dtype("<u4"),), (len(recv),)).astype(np.int64)
    codes = _need(env, 2, _U1, (len(recv),))
    n = int(_need(env, 3, (np.dtype("<u4"),), (1,))[0])
    if len(recv) and (max(int(recv.max()), int(send.max())) >= n):
        raise ProtocolError(f"link_edges: agent id >= n={n}")
    keys = recv * n + send
    if (np.diff(keys) <= 0).any() or (recv == send).any():
        raise ProtocolError("link_edges: links not sorted by (receiver, sender), repeated, "
                            "or i == j")
    if codes.max(initial=0) > max(LinkStatus):
        raise ProtocolError(f"link_edges: unknown status code {int(codes.max())}")
    return env.t, n, recv, send, codes.copy()


def decode_links(buf: bytes) -> tuple[int, np.ndarray]:
    """(t, status u8 (N, N)) of a dense ``links`` message, or of a ``link_edges`` one scattered
    into the dense matrix (small N)."""
    env = decode(buf)
    if env.type == "link_edges":
        t, n, recv, send, codes = decode_link_edges(buf)
        status = np.zeros((n, n), np.uint8)
        status[recv, send] = codes
        return t, status
    if env.type != "links":
        raise ProtocolError(f"got a {env.type!r} message where 'links' was expected")
    _count(env, 1)
    n = env.arrays[0].shape[0] if env.arrays[0].ndim == 2 else -1
    status = _need(env, 0, _U1, (n, n))
    if status.max(initial=0) > max(LinkStatus):
        raise ProtocolError(f"links: unknown status code {int(status.max())}")
    return env.t, status


def encode_end(t: int, positions: np.ndarray, velocities: np.ndarray,
               counters: dict[str, int]) -> bytes:
    c = np.array([counters.get(k, 0) for k in COUNTERS], "<u8")
    return encode("end", t, WORLD, [np.asarray(positions, "<f8"), np.asarray(velocities, "<f8"), c])


def decode_end(buf: bytes) -> tuple[int, np.ndarray, np.ndarray, dict[str, int]]:
    env = decode(buf, "end")
    _count(env, 3)
    n = env.arrays[0].shape[0] if env.arrays[0].ndim == 2 else -1
    c = _need(env, 2, (np.dtype("<u8"),), (None,))
    if not COUNTERS_V1 <= len(c) <= len(COUNTERS):
        raise ProtocolError(f"end: {len(c)} counters, expected {COUNTERS_V1} to {len(COUNTERS)}")
    got = dict(zip(COUNTERS, c.tolist(), strict=False))
    return (env.t, _need(env, 0, _F8, (n, 2)), _need(env, 1, _F8, (n, 2)),
            {k: int(got.get(k, 0)) for k in COUNTERS})


def _payload(p: np.ndarray) -> np.ndarray:
    p = np.asarray(p).reshape(-1)
    if p.dtype not in (np.float32, np.float64):
        raise ProtocolError(f"message payload dtype {p.dtype}: use float32 or float64")
    return p


def encode_batch(items: Sequence[bytes], t: int | None = None) -> bytes:
    """A ``batch`` of complete messages (``host/<h>/inbox`` and ``obs``, and each half of an
    ``encode_pair``); t defaults to the first item's. The same envelope as every message
    (``decode`` reads it), built without copying the items into arrays first."""
    sizes = np.array([len(b) for b in items], "<u4")
    if t is None:
        t = _BODY.unpack_from(items[0], _HEAD.size + items[0][5])[0] if items else 0
    head = _HEAD.pack(MAGIC, VERSION, len("batch")) + b"batch"
    return b"".join((head, _BODY.pack(t, WORLD, 2), _ARR1.pack(4, 1, len(items)),
                     sizes.tobytes(), _ARR1.pack(1, 1, int(sizes.sum())), *items))


def encode_pair(first: Sequence[bytes], second: Sequence[bytes], t: int | None = None) -> bytes:
    """The payload of a ``PAIRS`` key: a ``batch`` of exactly two batches, ``first`` (the
    outboxes of a ``reply``) and ``second`` (its actions); t defaults to that of the first item
    of either."""
    if t is None:
        head = first[0] if first else second[0] if second else None
        t = message_head(head)[1] if head is not None else 0
    return encode_batch([encode_batch(first, t), encode_batch(second, t)], t)


def decode_pair(buf: bytes | memoryview) -> tuple[int, list[memoryview], list[memoryview]]:
    """(t, first half's messages, second half's) of an ``encode_pair`` payload, as zero-copy
    views; ProtocolError unless it is a batch of exactly two batches."""
    t, halves = decode_batch(buf)
    if len(halves) != 2:
        raise ProtocolError(f"reply batch of {len(halves)} parts: a reply is two batches, "
                            f"the outboxes, then the actions")
    return t, decode_batch(halves[0])[1], decode_batch(halves[1])[1]


def decode_batch(buf: bytes | memoryview) -> tuple[int, list[memoryview]]:
    """(t, the batch's messages as zero-copy views of ``buf``, each still to be decoded)."""
    env = decode(buf, "batch")
    _count(env, 2)
    sizes = _need(env, 0, (np.dtype("<u4"),), (None,))
    data = _need(env, 1, _U1, (None,))
    if env.agent != WORLD:
        raise ProtocolError(f"batch: agent field {env.agent}, expected {WORLD:#x}")
    ends = np.cumsum(sizes, dtype=np.int64)
    if int(ends[-1] if len(ends) else 0) != len(data):
        raise ProtocolError(f"batch: item sizes sum to {int(ends[-1]) if len(ends) else 0}, "
                            f"data has {len(data)} bytes")
    view = memoryview(data).cast("B")
    bounds = [0, *ends.tolist()]
    return env.t, [view[a:b] for a, b in zip(bounds, bounds[1:], strict=False)]


def message_head(buf: bytes | memoryview) -> tuple[str, int, int]:
    """(type, t, agent) of a message from its envelope alone (no array is read); ProtocolError
    if even that is malformed."""
    mv = memoryview(buf).cast("B")
    if len(mv) < _HEAD.size:
        raise ProtocolError(f"{len(mv)} bytes is shorter than the {_HEAD.size}-byte header")
    magic, version, name_len = _HEAD.unpack_from(mv, 0)
    if magic != MAGIC or version != VERSION or len(mv) < _HEAD.size + name_len + _BODY.size:
        raise ProtocolError("bad magic, version or a truncated header")
    type_ = bytes(mv[_HEAD.size:_HEAD.size + name_len]).decode("ascii", "replace")
    if type_ not in TYPES:
        raise ProtocolError(f"unknown message type {type_!r}")
    t, agent, _ = _BODY.unpack_from(mv, _HEAD.size + name_len)
    return type_, t, agent
