"""The typed messages on the envelope: each message type's encoder and decoder (obs, inbox,
action, outbox, state, end, batch and pair) with their shape checks and fast paths, and
``COUNTERS``, the runtime counters an ``end`` carries (schemas in ``protocol``'s docstring, the
wire contract). The links messages are in ``link_messages``."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from vgai_world.core.controller import AgentObs, Message
from vgai_world.runtime.envelope import (
    _ARR1,
    _BODY,
    _CODES,
    _DTYPES,
    _F8,
    _FLOATS,
    _HEAD,
    _U1,
    MAGIC,
    VERSION,
    WORLD,
    ProtocolError,
    _count,
    _need,
    bounded,
    decode,
    encode,
    message_head,
)

MAX_PAYLOAD = 1 << 16
"""Largest outbox payload, in elements."""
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
