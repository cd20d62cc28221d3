"""A host batch's common messages encoded or decoded all at once (numpy over the batch).

The per-message codecs of ``protocol`` stay the contract: every function here gives, item for
item, exactly what they give (the same bytes out; the same values in, and the same verdict), and
only for the common, fixed-layout form; anything else is ``None`` for that item, and the
caller decodes it alone with the per-message decoder, which then says what is wrong. Why: at
N = 1000 a host of 250 agents spent ~60 us per agent and step on Python calls decoding and
checking one obs and one inbox (~15 ms a step per host); over the whole batch it is a few numpy
calls (tests/runtime/test_protocol.py compares both codecs on valid and damaged batches).

- ``encode_obs_states``: own-state observations (no image) of many agents, byte for byte
  ``protocol.encode_obs``.
- ``decode_obs_states``: the inverse over a batch's items: ``AgentObs`` where an item is the
  common obs (its 63 bytes, two f8 (2,) arrays within ``protocol.MAX_MAGNITUDE``), else None.
- ``decode_inboxes``: inboxes whose payloads share one dtype and size across the whole batch
  (what the radio relays for one controller), each as ``protocol.decode_inbox_arrays`` returns
  it, with the receiver's checks of ``check_inboxes`` done over the batch.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence

import numpy as np

from vgai_world.core.controller import AgentObs
from vgai_world.runtime import envelope as E  # the wire layouts the fast paths share
from vgai_world.runtime import messages as M
from vgai_world.runtime import protocol as P

_OBS = np.dtype([("head", "V9"), ("t", "<i4"), ("agent", "<u4"), ("k", "<u2"),
                 ("a0", "V6"), ("r", "<f8", (2,)), ("a1", "V6"), ("v", "<f8", (2,))])
"""The common obs (own state, no image) as one packed record: 63 bytes."""
_OBS_HEAD = np.frombuffer(M._OBS_HEAD, "V9")[0]
_F8_2 = np.frombuffer(E._ARR1.pack(3, 1, 2), "V6")[0]
_INBOX_FIXED = len(M._INBOX_HEAD) + E._BODY.size
_ARR1 = E._ARR1


def encode_obs_states(t: int, agents: Sequence[int] | np.ndarray, positions: np.ndarray,
                      velocities: np.ndarray) -> list[bytes]:
    """``protocol.encode_obs(AgentObs(t, i, positions[k], velocities[k]))`` for agent
    ``agents[k]``, every k, in O(1) numpy calls."""
    k = len(agents)
    rec = np.empty(k, _OBS)
    rec["head"], rec["t"], rec["agent"], rec["k"] = _OBS_HEAD, t, agents, 2
    rec["a0"], rec["a1"] = _F8_2, _F8_2
    rec["r"], rec["v"] = np.asarray(positions).reshape(k, 2), np.asarray(velocities).reshape(k, 2)
    raw, size = rec.tobytes(), _OBS.itemsize
    return [raw[j * size:(j + 1) * size] for j in range(k)]


def decode_obs_states(items: Sequence[bytes | memoryview]) -> list[AgentObs | None]:
    """``protocol.decode_obs`` of every item that is a common obs, else None there."""
    out: list[AgentObs | None] = [None] * len(items)
    size = _OBS.itemsize
    same = [j for j, b in enumerate(items) if len(b) == size]
    if not same:
        return out
    rec = np.frombuffer(b"".join(items[j] for j in same), _OBS)
    ok = ((rec["head"] == _OBS_HEAD) & (rec["k"] == 2) & (rec["a0"] == _F8_2)
          & (rec["a1"] == _F8_2)
          & (np.abs(rec["r"]) <= P.MAX_MAGNITUDE).all(axis=1)
          & (np.abs(rec["v"]) <= P.MAX_MAGNITUDE).all(axis=1))
    r, v = rec["r"].copy(), rec["v"].copy()
    ts, ags = rec["t"].tolist(), rec["agent"].tolist()
    for row in np.flatnonzero(ok).tolist():
        out[same[row]] = AgentObs(ts[row], ags[row], r[row], v[row])
    return out


def decode_inboxes(items: Sequence[bytes | memoryview], n: int | None = None
                   ) -> list[tuple[int, int, list[int], list[int], np.ndarray] | None]:
    """``protocol.decode_inbox_arrays`` of every item of a batch, over the batch at once:
    (t, agent, senders, sent_t (as lists), (M, P) payloads) where an item is an inbox of the
    common form
    whose payloads are float32 or float64 of the one size and dtype shared by every message of
    the batch, all finite, and which passes ``check_inboxes`` (distinct ascending senders in
    0..n-1 other than the receiver, each sent before t); None for every other item (the caller
    decodes and checks it alone, for the verdict and its reason)."""
    out: list = [None] * len(items)
    lay = [P.inbox_layout(b) for b in items]
    widths = {x[3] for x in lay if x is not None and x[2]}
    if len(widths) > 1:
        return out  # several payload sizes in one batch: not the common form
    width = widths.pop() if widths else 0
    good = [j for j, x in enumerate(lay) if x is not None and (x[2] == 0 or x[3] == width)]
    if not good or (width and width < _ARR1.size):
        return out
    m = np.array([lay[j][2] for j in good], np.int64)
    t = np.array([lay[j][0] for j in good], np.int64)
    agent = np.array([lay[j][1] for j in good], np.int64)
    total = int(m.sum())
    starts = np.concatenate([[0], np.cumsum(m)[:-1]]).astype(np.int64)  # first message of each
    owner = np.repeat(np.arange(len(good)), m)  # item of each message
    # each item's senders, steps and payload records are contiguous: join the slices
    f = _INBOX_FIXED + _ARR1.size
    views = [memoryview(items[j]).cast("B") for j in good]
    ms = m.tolist()
    senders = np.frombuffer(b"".join(v[f:f + 4 * k] for v, k in zip(views, ms, strict=True)),
                            "<u4").astype(np.int64)
    sent = np.frombuffer(b"".join(v[f + _ARR1.size + 4 * k:f + _ARR1.size + 8 * k]
                                  for v, k in zip(views, ms, strict=True)), "<i4").astype(np.int64)
    records = np.frombuffer(b"".join(v[f + _ARR1.size + 8 * k:] for v, k in zip(views, ms,
                                                                                strict=True)),
                            np.uint8).reshape(total, width)
    bad = np.zeros(len(good), bool)
    pay: np.ndarray = np.zeros((0, 0))
    if total:
        head = bytes(records[0, :_ARR1.size])
        code, nd, length = struct.unpack("<BBI", head)
        if code not in (2, 3) or nd != 1 or _ARR1.size + length * E._DTYPES[code].itemsize != width:
            return out
        pay = np.ascontiguousarray(records[:, _ARR1.size:]).view(E._DTYPES[code])
        per_msg_bad = ((records[:, :_ARR1.size] != records[0, :_ARR1.size]).any(axis=1)
                       | ~(np.abs(pay) <= P.MAX_MAGNITUDE).all(axis=1)
                       | (senders == agent[owner]) | (sent >= t[owner])
                       | ((senders >= n) if n is not None else False))
        # ascending within an item: each message after an item's first must follow its sender
        follows = np.ones(total, bool)
        follows[1:] = senders[1:] > senders[:-1]
        follows[starts[m > 0]] = True
        per_msg_bad |= ~follows
        bad = np.bincount(owner, weights=per_msg_bad, minlength=len(good)) > 0
    s_list, t_list, lo_list = senders.tolist(), sent.tolist(), starts.tolist()
    for k, j in enumerate(good):
        if bad[k]:
            continue
        lo, hi = lo_list[k], lo_list[k] + lay[j][2]
        out[j] = (lay[j][0], lay[j][1], s_list[lo:hi], t_list[lo:hi],
                  pay[lo:hi] if hi > lo else np.zeros((0, 0)))
    return out


def _one_array(head: bytes, code: int, size: int) -> np.dtype:
    """A one-array message (``action``, ``outbox``) of ``size`` values as one packed record."""
    return np.dtype([("head", f"V{len(head)}"), ("t", "<i4"), ("agent", "<u4"), ("k", "<u2"),
                     ("a", "V6"), ("x", E._DTYPES[code], (size,))])


def _encode_one_arrays(head: bytes, t: Sequence[int], agents: Sequence[int],
                       values: np.ndarray) -> list[bytes]:
    values = np.asarray(values)
    if values.dtype not in E._FLOATS:
        raise P.ProtocolError(f"message payload dtype {values.dtype}: use float32 or float64")
    k, size = values.shape
    code = E._CODES[values.dtype.newbyteorder("<")]
    dt = _one_array(head, code, size)
    rec = np.empty(k, dt)
    rec["head"] = np.frombuffer(head, f"V{len(head)}")[0]
    rec["t"], rec["agent"], rec["k"] = t, agents, 1
    rec["a"] = np.frombuffer(_ARR1.pack(code, 1, size), "V6")[0]
    rec["x"] = values
    raw, width = rec.tobytes(), dt.itemsize
    return [raw[j * width:(j + 1) * width] for j in range(k)]


def encode_actions(t: Sequence[int], agents: Sequence[int], u: np.ndarray) -> list[bytes]:
    """``protocol.encode_action(t[k], agents[k], u[k])`` for every k: u (K, 2)."""
    return _encode_one_arrays(M._ACTION_HEAD, t, agents,
                              np.asarray(u, "<f8").reshape(len(agents), 2))


def encode_outboxes(t: Sequence[int], agents: Sequence[int], payloads: np.ndarray
                    ) -> list[bytes]:
    """``protocol.encode_outbox(t[k], agents[k], payloads[k])`` for every k: payloads (K, P)
    float32 or float64 (one size and dtype for all)."""
    return _encode_one_arrays(M._OUTBOX_HEAD, t, agents, np.asarray(payloads))


def _decode_one_arrays(items: Sequence[bytes | memoryview], head: bytes, size: int | None
                       ) -> list[tuple[int, int, np.ndarray] | None]:
    """(t, agent, a copy of its array) of every item that is a one-array message with ``head``
    of one float dtype and length (``size``, or that of the first item) shared by the batch,
    finite; None for every other item."""
    out: list[tuple[int, int, np.ndarray] | None] = [None] * len(items)
    fixed = len(head) + E._BODY.size
    # the layout of the batch: that of its first item whose array header fits its length (a
    # damaged item only costs itself the per-message path)
    for b in items:
        if len(b) < fixed + _ARR1.size:
            continue
        code, nd, length = _ARR1.unpack_from(b, fixed)
        if code in (2, 3) and nd == 1 and (size is None or length == size) and \
                len(b) == fixed + _ARR1.size + length * E._DTYPES[code].itemsize:
            break
    else:
        return out
    dt = _one_array(head, code, length)
    same = [j for j, b in enumerate(items) if len(b) == dt.itemsize]
    if not same:
        return out
    rec = np.frombuffer(b"".join(items[j] for j in same), dt)
    ok = ((rec["head"] == np.frombuffer(head, f"V{len(head)}")[0]) & (rec["k"] == 1)
          & (rec["a"] == np.frombuffer(_ARR1.pack(code, 1, length), "V6")[0])
          & (np.abs(rec["x"].reshape(len(rec), length)) <= P.MAX_MAGNITUDE).all(axis=1))
    x = rec["x"].reshape(len(rec), length).copy()
    ts, ags = rec["t"].tolist(), rec["agent"].tolist()
    for row in np.flatnonzero(ok).tolist():
        out[same[row]] = (ts[row], ags[row], x[row])
    return out


def decode_actions(items: Sequence[bytes | memoryview]
                   ) -> list[tuple[int, int, np.ndarray] | None]:
    """``protocol.decode_action`` of every item that is an action with its (2,) f8 array
    (a policy-error action, which has none, is None here: decode it alone)."""
    got = _decode_one_arrays(items, M._ACTION_HEAD, 2)
    return [g if g is None or g[2].dtype == np.float64 else None for g in got]


def decode_outboxes(items: Sequence[bytes | memoryview]
                    ) -> list[tuple[int, int, np.ndarray] | None]:
    """``protocol.decode_outbox`` of every item that is an outbox of the batch's one float
    dtype and size (at most ``protocol.MAX_PAYLOAD``)."""
    got = _decode_one_arrays(items, M._OUTBOX_HEAD, None)
    return [g if g is None or len(g[2]) <= P.MAX_PAYLOAD else None for g in got]
