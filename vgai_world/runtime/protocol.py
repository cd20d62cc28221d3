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

``<run>`` matches ``[A-Za-z0-9_-]{1,64}``; ``<i>`` is the decimal agent index. An agent host
subscribes to its agents' ``obs`` and ``inbox`` keys only and publishes only their ``action`` and
``outbox``: the radio is the only path between agents.

``world/config`` is the one JSON payload: ``{"type": "config", "version": 1, "flock": {...},
"runtime": {...}, "controller": name, "checkpoint": path or null}``. Every other payload is one
self-describing little-endian message (never pickle)::

    header  "<4sBB"  magic b"VGAI", version (1), length L of the type name
            L bytes  type name, ASCII ("obs", "inbox", "action", "outbox", "state", "links",
                     "end", "link_edges")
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
    links   status u8 (N, N); status[i, j] for the message j -> i (the dense form worlds
            published before ``link_edges``; still decoded: ``decode_link_edges`` and
            ``decode_links`` read both)
    end     positions f64 (N, 2), velocities f64 (N, 2) at t = T, counters u64 (len COUNTERS,)

Decoding is strict: a wrong magic, version, type, dtype, shape, non-finite float, truncated or
trailing byte raises ``ProtocolError`` with the reason; receivers log it, count it as malformed
and carry on. docs/RUNTIME.md has the step protocol and timing built on this.
"""

from __future__ import annotations

import math
import re
import struct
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
AGENT_LEAVES = ("alive", "obs", "inbox", "action", "outbox")
WORLD_LEAVES = ("alive", "config", "ids", "state", "links", "end")
TYPES = ("obs", "inbox", "action", "outbox", "state", "links", "end", "link_edges")
LINK_TYPES = ("link_edges", "links")
"""Message types of the ``world/links`` key: the sparse one worlds publish, the older dense one."""
COUNTERS = ("steps", "sent", "delivered", "dropped_loss", "dropped_budget", "late", "absent",
            "malformed", "stale", "published_obs", "published_inbox", "published_state",
            "published_links", "received_action", "received_outbox",
            "dropped_collided", "sender_down", "receiver_down", "in_flight", "delivered_late",
            "dropped_stale", "overruns", "duplicate", "policy_error", "stray", "rejected")
"""Runtime counters, in the order the ``end`` message carries them (see docs/RUNTIME.md). New
counters are only ever appended: an ``end`` message with only a prefix of them (an older world
or recording) decodes, the missing ones read 0."""
COUNTERS_V1 = 15
"""Number of counters the first ``end`` messages carried (the shortest prefix accepted)."""

_RUN_RE = re.compile(r"^[A-Za-z0-9_-]{1,64}$")
_HEAD = struct.Struct("<4sBB")
_BODY = struct.Struct("<iIH")
_ARR = struct.Struct("<BB")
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
        # a finite sum proves every element finite; only a non-finite sum needs the full check
        if code in (2, 3) and not math.isfinite(arr.sum()) and not np.isfinite(arr).all():
            raise ProtocolError(f"array {idx}: non-finite values")
        arrays.append(arr)
        off += size
    if off != n:
        raise ProtocolError(f"{n - off} trailing bytes after {k} arrays")
    return Envelope(type_, t, agent, tuple(arrays))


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


def decode_obs(buf: bytes) -> AgentObs:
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


def decode_inbox(buf: bytes) -> tuple[int, int, list[Message]]:
    env = decode(buf, "inbox")
    if len(env.arrays) < 2:
        raise ProtocolError(f"inbox: {len(env.arrays)} arrays, expected at least 2")
    senders = _need(env, 0, (np.dtype("<u4"),), (None,))
    sent = _need(env, 1, (np.dtype("<i4"),), (len(senders),))
    if len(env.arrays) != 2 + len(senders):
        raise ProtocolError(f"inbox: {len(senders)} senders but {len(env.arrays) - 2} payloads")
    msgs = [Message(int(s), int(ts), _need(env, 2 + k, _FLOATS, (None,)).copy())
            for k, (s, ts) in enumerate(zip(senders, sent, strict=True))]
    return env.t, env.agent, msgs


def encode_action(t: int, agent: int, action: np.ndarray) -> bytes:
    return encode("action", t, agent, [np.asarray(action, "<f8").reshape(2)])


def encode_policy_error(t: int, agent: int) -> bytes:
    """An ``action`` with no array: agent ``agent``'s policy raised at step t, so the world
    applies the fallback now (counted ``policy_error``) instead of waiting for the deadline."""
    return encode("action", t, agent, [])


def decode_action(buf: bytes) -> tuple[int, int, np.ndarray | None]:
    """(t, agent, u); u is None for ``encode_policy_error``'s message."""
    env = decode(buf, "action")
    _count(env, 0, 1)
    if not env.arrays:
        return env.t, env.agent, None
    return env.t, env.agent, _need(env, 0, _F8, (2,)).copy()


def encode_outbox(t: int, agent: int, payload: np.ndarray) -> bytes:
    return encode("outbox", t, agent, [_payload(payload)])


def decode_outbox(buf: bytes) -> tuple[int, int, np.ndarray]:
    env = decode(buf, "outbox")
    _count(env, 1)
    p = _need(env, 0, _FLOATS, (None,))
    if len(p) > MAX_PAYLOAD:
        raise ProtocolError(f"outbox payload of {len(p)} elements > MAX_PAYLOAD={MAX_PAYLOAD}")
    return env.t, env.agent, p.copy()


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


def encode_link_edges(t: int, n: int, receivers: np.ndarray, senders: np.ndarray,
                      codes: np.ndarray) -> bytes:
    """The ``link_edges`` message of step t: per-link codes of a graph on ``n`` agents, links
    sorted by (receiver, sender); NO_LINK entries are left out (they are implicit)."""
    codes = np.asarray(codes, np.uint8)
    keep = codes != LinkStatus.NO_LINK
    return encode("link_edges", t, WORLD, [np.asarray(receivers)[keep].astype("<u4"),
                                           np.asarray(senders)[keep].astype("<u4"),
                                           codes[keep], np.array([n], "<u4")])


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
