"""Message quantization: what an agent puts on the air in fewer bytes (issue 15's remedy for a
radio whose capacity per step is short).

A learned controller's outbox is a float vector (float64 state + registers for the
perfect-state models, float32 features for the vision ones). Quantized, it travels as a plain
``uint8`` byte string, which every driver carries unchanged (the in-process radio, the bus and
the wire protocol, whose dtype codes have uint8 but no float16), so the radio's byte budget and
the shared medium's airtime see the quantized size:

- ``fp16``: each value as IEEE half precision (2 bytes); relative error <= 2^-11, overflow past
  65504 becomes inf.
- ``int8``: one float32 scale s = max|x| / 127 (4 bytes), then each value as round(x / s) in
  int8 (1 byte); absolute error <= s / 2, i.e. relative to the message's largest entry. A
  per-message scale is the simplest scheme that needs no agreement between agents beforehand.
  Non-finite entries: NaN is sent as 0 and +-inf as +-127 s (the scale is taken over the
  finite values), so one bad value does not wipe out the message.
- ``none``: unchanged.

``QuantizedAgent`` wraps any ``AgentPolicy``: it encodes the outbox and decodes every inbox
message back to float64 before the policy sees it, so the policy is unaware of the scheme.
Every agent of a run must use the same scheme (the decoder cannot tell them apart).
"""

from __future__ import annotations

import numpy as np

from vgai_world.core.controller import AgentObs, AgentPolicy, Message

SCHEMES = ("none", "fp16", "int8")
_SCALE = np.dtype("<f4")


def nbytes(values: int, scheme: str) -> int:
    """Bytes on the air of a ``values``-long message under ``scheme`` (``none``: float64)."""
    check(scheme)
    return {"none": 8 * values, "fp16": 2 * values, "int8": _SCALE.itemsize + values}[scheme]


def check(scheme: str) -> str:
    if scheme not in SCHEMES:
        raise ValueError(f"quantization {scheme!r}: use one of {', '.join(SCHEMES)}")
    return scheme


def encode(payload: np.ndarray, scheme: str) -> np.ndarray:
    """The bytes (uint8, 1-D) of ``payload`` under ``scheme``; ``none`` returns it as it is."""
    check(scheme)
    x = np.asarray(payload).reshape(-1)
    if scheme == "none":
        return x
    x = x.astype(np.float64)
    if scheme == "fp16":
        return x.astype("<f2").view(np.uint8)
    finite = np.isfinite(x)
    top = float(np.max(np.abs(x[finite]))) if finite.any() else 0.0
    scale = np.array([top / 127.0], _SCALE)
    s = float(scale[0])
    q = np.zeros(x.shape, np.int8) if s == 0.0 else \
        np.clip(np.rint(np.nan_to_num(x, nan=0.0, posinf=127 * s, neginf=-127 * s) / s),
                -127, 127).astype(np.int8)
    return np.concatenate([scale.view(np.uint8), q.view(np.uint8)])


def decode(data: np.ndarray, scheme: str) -> np.ndarray:
    """The float64 values of a message ``encode`` made under ``scheme``."""
    check(scheme)
    a = np.asarray(data).reshape(-1)
    if scheme == "none":
        return a.astype(np.float64)
    if a.dtype != np.uint8:
        raise ValueError(f"{scheme} message: expected uint8 bytes, got {a.dtype}")
    if scheme == "fp16":
        if a.size % 2:
            raise ValueError(f"fp16 message of {a.size} bytes: not a whole number of halves")
        return a.view("<f2").astype(np.float64)
    if a.size < _SCALE.itemsize:
        raise ValueError(f"int8 message of {a.size} bytes: shorter than its scale")
    s = float(a[:_SCALE.itemsize].view(_SCALE)[0])
    return a[_SCALE.itemsize:].view(np.int8).astype(np.float64) * s


class QuantizedAgent:
    """An ``AgentPolicy`` whose outbox goes on the air quantized (``scheme``) and whose inbox is
    widened back to float64 before ``inner`` sees it."""

    def __init__(self, inner: AgentPolicy, scheme: str) -> None:
        self.inner, self.scheme = inner, check(scheme)

    def reset(self) -> None:
        self.inner.reset()

    def step(self, obs: AgentObs, inbox: list[Message]) -> tuple[np.ndarray, np.ndarray]:
        wide = [Message(m.sender, m.t, decode(m.payload, self.scheme)) for m in inbox]
        u, payload = self.inner.step(obs, wide)
        return u, encode(payload, self.scheme)
