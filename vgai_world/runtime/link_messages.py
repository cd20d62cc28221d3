"""The ``world/links`` messages: ``link_edges`` (per-link status codes, with the ns-3 backend's
per-link detail) and the older dense ``links`` (schemas in ``protocol``'s docstring, the wire
contract), and the names of ns-3's drop reasons."""

from __future__ import annotations

import numpy as np

from vgai_world.core.links.codes import LinkStatus
from vgai_world.runtime.envelope import _U1, WORLD, ProtocolError, _count, _need, decode, encode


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
