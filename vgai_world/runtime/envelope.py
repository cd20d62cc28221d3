"""The binary envelope of every payload but ``world/config``: one self-describing little-endian
message (magic, version, type name, t, agent, typed arrays), its strict encode and decode, the
array checks every message decoder shares, and ``ProtocolError``. The layout is stated once, in
``protocol``'s docstring (the wire contract)."""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

import numpy as np

VERSION = 1
MAGIC = b"VGAI"
WORLD = 0xFFFFFFFF
"""Agent field of world-wide messages (state, links, end)."""
MAX_MAGNITUDE = 1e6
"""Largest |value| of any float on the wire. Nothing vgai sends comes near it (positions and
velocities are metres and m/s, actions are saturated at 30, the learned messages are
LayerNorm'd features or tanh-bounded hidden states), while a liar's 1e30 or 1e300 would still
be a finite number that a GNN sums into its neighbours' features: such a message is malformed,
so it costs no more than losing it."""
TYPES = ("obs", "inbox", "action", "outbox", "state", "links", "end", "link_edges", "batch")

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
