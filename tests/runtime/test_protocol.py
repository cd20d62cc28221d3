"""Wire contract: keys, round trips of every message type, strict rejection of malformed input."""

from __future__ import annotations

import numpy as np
import pytest

from vgai_world.core.controller import AgentObs, Message
from vgai_world.runtime import protocol as P


def test_key_layout():
    assert P.agent_key("r1", 3, "obs") == "vgai/@v1/r1/agent/3/obs"
    assert P.world_key("r1", "end") == "vgai/@v1/r1/world/end"
    assert P.agents_wildcard("r1", "action") == "vgai/@v1/r1/agent/*/action"
    assert P.parse_agent_key("vgai/@v1/r1/agent/12/action", "r1", "action") == 12
    for bad in ("vgai/@v1/r2/agent/1/action", "vgai/@v1/r1/agent/x/action",
                "vgai/@v1/r1/agent/01/action", "vgai/@v1/r1/agent/1/outbox"):
        with pytest.raises(P.ProtocolError):
            P.parse_agent_key(bad, "r1", "action")
    for run in ("", "a/b", "a*", "x" * 65, "a b"):
        with pytest.raises(P.ProtocolError):
            P.check_run(run)
    with pytest.raises(P.ProtocolError):
        P.agent_key("r", 0, "secret")


def test_obs_round_trip_with_and_without_image():
    img = np.arange(2 * 3 * 8 * 3, dtype=np.uint8).reshape(2 * 3, 8, 3)[:, :, :]
    for image in (None, img, img[..., 0]):
        obs = AgentObs(7, 2, np.array([1.5, -2.0]), np.array([0.1, 0.2]), image)
        back = P.decode_obs(P.encode_obs(obs))
        assert (back.t, back.agent) == (7, 2)
        np.testing.assert_array_equal(back.position, obs.position)
        np.testing.assert_array_equal(back.velocity, obs.velocity)
        if image is None:
            assert back.image is None
        else:
            assert back.image.dtype == np.uint8
            np.testing.assert_array_equal(back.image, image)


def test_inbox_action_outbox_round_trip():
    msgs = [Message(1, 4, np.arange(6, dtype=np.float64)),
            Message(3, 4, np.arange(5, dtype=np.float32))]
    t, agent, back = P.decode_inbox(P.encode_inbox(5, 0, msgs))
    assert (t, agent) == (5, 0)
    assert [(m.sender, m.t, m.payload.dtype) for m in back] == [
        (1, 4, np.float64), (3, 4, np.float32)]
    np.testing.assert_array_equal(back[1].payload, msgs[1].payload)
    assert P.decode_inbox(P.encode_inbox(0, 2, []))[2] == []
    t, agent, u = P.decode_action(P.encode_action(9, 4, np.array([3.0, -30.0])))
    assert (t, agent) == (9, 4) and u.tolist() == [3.0, -30.0]
    t, agent, p = P.decode_outbox(P.encode_outbox(9, 4, np.ones(6, np.float32)))
    assert p.dtype == np.float32 and len(p) == 6


def test_world_messages_round_trip():
    rng = np.random.default_rng(0)
    r, v, u = rng.normal(size=(3, 5, 2))
    t, r2, v2, u2, fb, cost = P.decode_state(
        P.encode_state(3, r, v, u, np.array([0, 1, 0, 0, 1]), cost=12.5))
    assert t == 3 and fb.tolist() == [False, True, False, False, True] and cost == 12.5
    np.testing.assert_array_equal(r2, r)
    status = rng.integers(0, 5, size=(5, 5)).astype(np.uint8)
    assert (P.decode_links(P.encode_links(3, status))[1] == status).all()
    counters = {k: i for i, k in enumerate(P.COUNTERS)}
    t, r3, _, c = P.decode_end(P.encode_end(10, r, v, counters))
    assert t == 10 and c == counters


def test_header_is_self_describing():
    buf = P.encode_action(1, 2, np.zeros(2))
    assert buf[:4] == b"VGAI" and buf[4] == P.VERSION and buf[6:6 + buf[5]] == b"action"
    assert len(buf) == 6 + 6 + 10 + 2 + 4 + 16  # header, name, body, array header, shape, data


GOOD = P.encode_action(1, 2, np.array([1.0, 2.0]))


@pytest.mark.parametrize("buf, why", [
    (b"", "shorter"),
    (b"XXXX" + GOOD[4:], "magic"),
    (GOOD[:4] + bytes([9]) + GOOD[5:], "version"),
    (GOOD[:-1], "needs"),
    (GOOD + b"\0", "trailing"),
    (P.encode("action", 1, 2, [np.array([np.nan, 0.0])]), "non-finite"),
    (P.encode("action", 1, 2, [np.zeros(3)]), "shape"),
    (P.encode("action", 1, 2, [np.zeros(2, np.float32)]), "dtype"),
    (P.encode("action", 1, 2, [np.zeros(2), np.zeros(2)]), "arrays"),
    (P.encode_outbox(1, 2, np.zeros(2)), "where 'action' was expected"),
    (GOOD[:6] + b"xction" + GOOD[12:], "unknown message type"),
    (b"\xff" * 40, "magic"),
])
def test_malformed_action_rejected_with_reason(buf, why):
    with pytest.raises(P.ProtocolError, match=why):
        P.decode_action(buf)


def test_malformed_inbox_and_obs():
    with pytest.raises(P.ProtocolError, match="payloads"):
        P.decode_inbox(P.encode("inbox", 1, 0, [np.array([1], "<u4"), np.array([0], "<i4")]))
    with pytest.raises(P.ProtocolError, match="image"):
        P.decode_obs(P.encode("obs", 1, 0, [np.zeros(2), np.zeros(2), np.zeros((2, 2))]))
    with pytest.raises(P.ProtocolError, match="dtype"):
        P.encode_outbox(0, 0, np.zeros(3, np.int64))


def test_random_bytes_never_escape_as_other_errors():
    rng = np.random.default_rng(1)
    good = P.encode_inbox(3, 1, [Message(0, 2, np.ones(6))])
    rejected = 0
    for _ in range(500):
        buf = bytearray(good)
        for k in rng.integers(0, len(buf), size=rng.integers(1, 4)):
            buf[k] = rng.integers(0, 256)
        cut = bytes(buf[: rng.integers(0, len(buf) + 1)])
        for data in (bytes(buf), cut):
            try:  # anything but ProtocolError escaping fails the test
                P.decode_inbox(data)
            except P.ProtocolError:
                rejected += 1
    assert rejected > 500  # most corrupted or cut buffers are caught, not decoded as garbage


def test_obs_fields_are_named_and_keep_the_documented_wire_order():
    """``obs`` carries one array per ``OBS_FIELDS`` entry, in order: the bytes equal the
    positional layout recordings hold, and an absent optional field decodes as None."""
    pos, vel = np.array([1.0, 2.0]), np.array([-0.5, 0.25])
    img = np.arange(24, dtype=np.uint8).reshape(2, 12)
    assert [f.name for f in P.OBS_FIELDS] == ["position", "velocity", "image"]
    with_img = P.encode_obs(AgentObs(3, 1, pos, vel, img))
    assert with_img == P.encode("obs", 3, 1, [pos, vel, img])
    without = P.encode_obs(AgentObs(3, 1, pos, vel))
    assert without == P.encode("obs", 3, 1, [pos, vel])
    back = P.decode_obs(with_img)
    np.testing.assert_array_equal(back.image, img)
    np.testing.assert_array_equal(back.velocity, vel)
    assert P.decode_obs(without).image is None
    placeholder = P.encode("obs", 3, 1, [pos, vel, np.zeros(0, np.uint8)])
    assert P.decode_obs(placeholder).image is None
    with pytest.raises(P.ProtocolError, match="image"):
        P.decode_obs(P.encode("obs", 3, 1, [pos, vel, np.zeros((2, 2), np.float64)]))
