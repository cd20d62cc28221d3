"""Wire contract: keys, round trips of every message type, strict rejection of malformed input."""

from __future__ import annotations

import numpy as np
import pytest

from vgai_world.core.constants import T_S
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


# ------------------------------------------------------------------ issue 14: batches, fast paths
def _generic(type_: str, buf: bytes) -> P.Envelope:
    return P.decode(buf, type_)


def test_host_names_round_trip_and_bad_names_are_refused():
    for ids in ([0, 1], [3], [1, 5, 7], list(range(250, 500))):
        assert list(P.host_ids(P.host_name(ids))) == ids
    assert P.host_name(range(0, 250)) == "agents-0-250" and P.host_name([3]) == "agents-3"
    assert P.host_key("r1", "agents-0-2", "obs") == "vgai/@v1/r1/host/agents-0-2/obs"
    assert P.parse_host_key("vgai/@v1/r1/host/agents-0-2/reply", "r1", "reply") == (
        "agents-0-2", "reply")
    with pytest.raises(P.ProtocolError):  # replies travel as one pair: no per-leaf keys
        P.host_key("r1", "agents-0-2", "action")
    for bad in ("agents", "agents-5-5", "agents-5-6", "agents-01", "agents-3_1", "agents-1_2",
                "x-1-2", "agents-1_1", "agents--1"):
        with pytest.raises(P.ProtocolError):
            P.host_ids(bad)
    for key in ("vgai/@v1/r1/host/agents-0-2/secret", "vgai/@v1/r2/host/agents-0-2/obs",
                "vgai/@v1/r1/host/agents/obs", "vgai/@v1/r1/host/agents-0-2/obs/x"):
        with pytest.raises(P.ProtocolError):
            P.parse_host_key(key, "r1")


def test_batch_carries_whole_messages_and_is_checked():
    items = [P.encode_action(4, i, np.array([i, -i])) for i in range(5)]
    buf = P.encode_batch(items)
    assert P.decode(buf).type == "batch"  # the ordinary envelope
    t, got = P.decode_batch(buf)
    assert t == 4 and [bytes(g) for g in got] == items
    assert [P.message_head(g) for g in got] == [("action", 4, i) for i in range(5)]
    assert P.decode_batch(P.encode_batch([])) == (0, [])
    sizes = np.array([len(b) for b in items], "<u4")
    sizes[0] += 1  # sizes that do not add up to the data
    bad = P.encode("batch", 4, P.WORLD, [sizes, np.frombuffer(b"".join(items), np.uint8)])
    with pytest.raises(P.ProtocolError, match="sum to"):
        P.decode_batch(bad)
    sizes[0] -= 1
    with pytest.raises(P.ProtocolError, match="agent field"):  # a batch is no agent's message
        P.decode_batch(P.encode("batch", 4, 3, [sizes, np.frombuffer(b"".join(items),
                                                                     np.uint8)]))


def test_a_pair_is_two_batches_and_anything_else_is_refused():
    outboxes = [P.encode_outbox(7, i, np.full(3, i, np.float32)) for i in (2, 3)]
    actions = [P.encode_action(7, i, np.array([i, 0.0])) for i in (2, 3)]
    t, first, second = P.decode_pair(P.encode_pair(outboxes, actions))
    assert t == 7 and [bytes(b) for b in first] == outboxes and \
        [bytes(b) for b in second] == actions
    assert P.decode_pair(P.encode_pair([], actions[:1]))[:2] == (7, [])  # t from either half
    for parts in ([], [P.encode_batch(outboxes)], [P.encode_batch(outboxes)] * 3):
        with pytest.raises(P.ProtocolError, match="a reply is two batches"):
            P.decode_pair(P.encode_batch(parts, 7))
    with pytest.raises(P.ProtocolError):  # a half that is no batch
        P.decode_pair(P.encode_batch([outboxes[0], P.encode_batch(actions)], 7))


def _inbox_fixtures(rng):
    same = [Message(int(j), 4, rng.random(6)) for j in (0, 2, 5)]
    f32 = [Message(int(j), 3, rng.random(4).astype(np.float32)) for j in (1, 9)]
    mixed = [Message(1, 3, rng.random(6)), Message(2, 2, rng.random(4).astype(np.float32))]
    return [[], same, f32, mixed, same[:1]]


def test_fast_decoders_equal_the_generic_ones_and_keep_their_errors():
    rng = np.random.default_rng(1)
    for inbox in _inbox_fixtures(rng):
        buf = P.encode_inbox(5, 3, inbox)
        env = _generic("inbox", buf)
        t, agent, msgs = P.decode_inbox(buf)
        assert (t, agent) == (env.t, env.agent) == (5, 3)
        assert [(m.sender, m.t) for m in msgs] == [(m.sender, m.t) for m in inbox]
        for m, ref in zip(msgs, inbox, strict=True):
            assert m.payload.dtype == ref.payload.dtype
            np.testing.assert_array_equal(m.payload, ref.payload)
        assert P.decode_inbox(memoryview(buf)) is not None
    nan = P.encode("inbox", 5, 3, [np.array([1, 2], "<u4"), np.array([0, 0], "<i4"),
                                   np.array([1.0, np.nan]), np.array([1.0, 2.0])])
    with pytest.raises(P.ProtocolError, match="non-finite"):
        P.decode_inbox(nan)
    good = P.encode_inbox(5, 3, _inbox_fixtures(rng)[1])
    for bad in (good[:-1], good + b"\0", good[:30]):
        with pytest.raises(P.ProtocolError):
            P.decode_inbox(bad)
    a = P.encode_action(2, 1, np.array([0.5, -1.0]))
    assert a == P.encode("action", 2, 1, [np.array([0.5, -1.0])])
    o = P.encode_outbox(2, 1, np.arange(3, dtype=np.float32))
    assert o == P.encode("outbox", 2, 1, [np.arange(3, dtype=np.float32)])
    assert P.decode_action(a)[2].tolist() == [0.5, -1.0]
    assert P.decode_outbox(o)[2].dtype == np.float32
    for buf, fn in ((a, P.decode_action), (o, P.decode_outbox)):
        for bad in (buf[:-1], buf + b"\0"):
            with pytest.raises(P.ProtocolError):
                fn(bad)
    with pytest.raises(P.ProtocolError, match="non-finite"):
        P.decode_action(P.encode("action", 2, 1, [np.array([np.inf, 0.0])]))
    with pytest.raises(P.ProtocolError, match="non-finite"):
        P.decode_obs(P.encode_obs(AgentObs(1, 1, np.array([np.nan, 0.0]), np.zeros(2))))


def test_encode_inboxes_is_encode_inbox_for_every_agent():
    """Every agent's inbox at once is byte for byte the per-agent encoder's, with one payload
    size (the gather path) and several (the join path), and from a real relay with delays."""
    from vgai_world.core.config import FlockConfig
    from vgai_world.core.init import sample_initial_state
    from vgai_world.core.links.model import LinkModelConfig
    from vgai_world.core.radio import Radio

    rng = np.random.default_rng(2)
    n, m = 7, 30
    recv = np.sort(rng.integers(0, n, m))
    send, sent_t = rng.integers(0, n, m), rng.integers(0, 5, m)
    for pays in ([rng.random(6) for _ in range(n)],
                 [rng.random(6).astype(np.float32) if j % 2 else rng.random(3) for j in range(n)]):
        ref = [P.encode_inbox(5, i, [Message(int(send[k]), int(sent_t[k]), pays[send[k]])
                                     for k in range(m) if recv[k] == i]) for i in range(n)]
        assert P.encode_inboxes(5, n, recv, send, sent_t, pays, send) == ref
    with pytest.raises(ValueError, match="sorted"):
        P.encode_inboxes(5, n, recv[::-1], send, sent_t, pays, send)
    links = LinkModelConfig.from_dict({"delay": {"enabled": True, "jitter": "uniform",
                                                 "inbox": "all"}})
    cfg = FlockConfig(n=12, steps=10, seed=0, link_model=links)
    radio, pos = Radio(cfg, 0), sample_initial_state(cfg, 0).positions
    seen = 0
    for t in range(10):
        relay = radio.relay(t, pos)
        recv, send, sent_t, pays, which = relay.frames()
        assert P.encode_inboxes(t, cfg.n, recv, send, sent_t, pays, which) == [
            P.encode_inbox(t, i, relay.inboxes[i]) for i in range(cfg.n)]
        seen += len(recv)
        for j in range(cfg.n):
            radio.submit(j, t, rng.random(6))
    assert seen > 0


def test_inbox_arrays_read_as_the_messages_and_give_the_same_neighbour_states():
    from vgai_agent.neighbour_state import neighbour_states
    from vgai_world.core.controller import Inbox

    rng = np.random.default_rng(3)
    msgs = [Message(j, 4, rng.random(6)) for j in (1, 4, 6)]
    t, agent, senders, sent, pay = P.decode_inbox_arrays(P.encode_inbox(5, 0, msgs))
    assert isinstance(pay, np.ndarray) and pay.shape == (3, 6)
    box = Inbox(senders.tolist(), sent.tolist(), pay, pay)
    assert len(box) == 3 and [m.sender for m in box] == [1, 4, 6] and box[1].t == 4
    np.testing.assert_array_equal(box[2].payload, msgs[2].payload)
    for a, b in zip(neighbour_states(box, T_S), neighbour_states(msgs, T_S), strict=True):
        assert a.tobytes() == b.tobytes()  # bit for bit: the local controller's input
    with pytest.raises(ValueError):
        Inbox([1], [0, 1], [np.zeros(6)])


def test_host_routes_follow_the_hosts_tokens():
    from types import SimpleNamespace

    import zenoh

    from vgai_world.runtime.host_routes import HostRoutes

    r = HostRoutes("r1", 6)

    def token(name: str, kind) -> None:
        r.on_alive(SimpleNamespace(key_expr=P.host_key("r1", name, "alive"), kind=kind))
    assert r.routes() == ({}, list(range(6)))
    token("agents-0-3", zenoh.SampleKind.PUT)
    token("agents-2-5", zenoh.SampleKind.PUT)  # overlaps: id 2 goes to the first name
    token("agents-4-9", zenoh.SampleKind.PUT)  # ids beyond n: ignored
    assert r.routes() == ({"agents-0-3": [0, 1, 2], "agents-2-5": [3, 4]}, [5])
    token("agents-0-3", zenoh.SampleKind.DELETE)
    assert r.routes() == ({"agents-2-5": [2, 3, 4]}, [0, 1, 5])


def _reference_inbox(buf: bytes, n: int):
    """What an agent host does with one inbox alone: decode, then the radio checks of
    ``StepGate.check_inbox`` (distinct ascending senders in 0..n-1, not itself, sent before
    t); None where either raises."""
    try:
        t, agent, senders, sent, pay = P.decode_inbox_arrays(buf)
    except P.ProtocolError:
        return None
    s = senders.astype(np.int64)
    if not ((np.diff(s) > 0).all() and not (s == agent).any() and (sent < t).all()
            and not (s >= n).any()):
        return None
    return t, agent, s.tolist(), sent.tolist(), pay


def test_batch_codecs_equal_the_per_message_codecs_on_good_and_damaged_batches():
    """``batch_codec`` over a whole batch: the same bytes out as the per-message encoders, and
    in: an item is either what the per-message decoder (+ the host's inbox checks) gives, or
    None, and None whenever that path rejects it; so a receiver that decodes every None alone
    takes each item exactly as before, whatever the damage."""
    from vgai_world.runtime import batch_codec as BC

    rng = np.random.default_rng(3)
    n, t = 40, 7
    agents = [2, 5, 6, 9, 11, 30]
    r, v = rng.normal(size=(6, 2)), rng.normal(size=(6, 2))
    obs = BC.encode_obs_states(t, agents, r, v)
    assert obs == [P.encode_obs(AgentObs(t, i, r[k], v[k])) for k, i in enumerate(agents)]
    u = rng.normal(size=(6, 2))
    assert BC.encode_actions([t] * 6, agents, u) == [P.encode_action(t, i, u[k])
                                                     for k, i in enumerate(agents)]
    for dt in (np.float32, np.float64):
        pay = rng.normal(size=(6, 10)).astype(dt)
        assert BC.encode_outboxes([t] * 6, agents, pay) == [
            P.encode_outbox(t, i, pay[k]) for k, i in enumerate(agents)]

    def inbox(i: int, m: int, width: int = 8, dt=np.float64) -> bytes:
        senders = sorted(rng.choice([j for j in range(n) if j != i], m, replace=False))
        return P.encode_inbox(t, i, [Message(int(j), t - 1, rng.normal(size=width).astype(dt))
                                     for j in senders])

    def damage(b: bytes) -> bytes:
        b = bytearray(b)
        how = rng.integers(5)
        if how == 0 and len(b) > 30:
            b[rng.integers(len(b))] ^= 1 << int(rng.integers(8))  # a flipped bit anywhere
        elif how == 1:
            b = b[:-int(rng.integers(1, 5))]  # truncated
        elif how == 2:
            b += b"\0"  # a trailing byte
        elif how == 3 and len(b) > 60:
            # a non-finite value, or a finite one past MAX_MAGNITUDE (a liar's 1e30)
            b[-8:] = np.array([np.nan if rng.random() < 0.5 else 1e30]).tobytes()
        else:
            b[rng.integers(len(b))] = int(rng.integers(256))
        return bytes(b)

    def same(a, b) -> bool:
        return all(np.array_equal(x, y) and np.asarray(x).dtype == np.asarray(y).dtype
                   if isinstance(x, np.ndarray) else x == y for x, y in zip(a, b, strict=True))

    for trial in range(300):
        boxes = [inbox(i, int(rng.integers(0, 6))) for i in agents]
        if trial % 7 == 0:  # a sender repeated, the receiver itself, a future step
            boxes[1] = P.encode_inbox(t, 5, [Message(3, 0, np.zeros(8)), Message(3, 1,
                                                                                np.zeros(8))])
            boxes[2] = P.encode_inbox(t, 6, [Message(6, 0, np.zeros(8))])
            boxes[3] = P.encode_inbox(t, 9, [Message(1, t, np.zeros(8))])
        if trial % 11 == 0:
            boxes[4] = inbox(11, 3, width=5)  # another payload size in the batch
        if trial % 13 == 0:
            boxes[0] = inbox(2, 2, dt=np.float32)
        items = [damage(b) if rng.random() < 0.3 else b for b in boxes]
        for got, b in zip(BC.decode_inboxes(items, n), items, strict=True):
            ref = _reference_inbox(b, n)
            if got is not None:
                assert ref is not None and same(got, ref), trial
        o_items = [damage(b) if rng.random() < 0.3 else b for b in obs]
        for got, b in zip(BC.decode_obs_states(o_items), o_items, strict=True):
            try:
                ref = P.decode_obs(b)
            except P.ProtocolError:
                ref = None
            if got is not None:
                assert ref is not None and (got.t, got.agent) == (ref.t, ref.agent)
                assert np.array_equal(got.position, ref.position) and ref.image is None
        for enc, dec, ref_dec in ((BC.encode_actions([t] * 6, agents, u), BC.decode_actions,
                                   P.decode_action),
                                  (BC.encode_outboxes([t] * 6, agents, u), BC.decode_outboxes,
                                   P.decode_outbox)):
            its = [damage(b) if rng.random() < 0.3 else b for b in enc]
            for got, b in zip(dec(its), its, strict=True):
                try:
                    ref = ref_dec(b)
                except P.ProtocolError:
                    ref = None
                if got is not None:
                    assert ref is not None and same(got, ref), trial
    # and the common form is taken whole: nothing left to the per-message path
    boxes = [inbox(i, 4) for i in agents]
    assert all(g is not None for g in BC.decode_inboxes(boxes, n))
    assert all(g is not None for g in BC.decode_obs_states(obs))


def test_a_flood_of_rejections_logs_a_few_lines_and_one_summary_per_step(caplog):
    """1000 malformed messages on one key and 1000 second actions of one agent in a step: each
    is counted, the log gets 3 lines per (sender, reason) and, at the next step, one summary."""
    import logging

    from vgai_world.runtime.lockstep import Lockstep

    ls = Lockstep("flood", 4)
    ls.begin(0)
    ls._store((ls.actions, "action", [(1, 0, np.zeros(2), "a")]))
    with caplog.at_level(logging.INFO, logger="vgai_world.runtime.lockstep"):
        for _ in range(1000):
            ls.malformed(P.agent_key("flood", 2, "action"), "bad length")
            ls._store((ls.actions, "action", [(1, 0, np.zeros(2), "b")]))
        ls.begin(1)
    lines = [r.getMessage() for r in caplog.records]
    assert ls.counters["malformed"] == 1000 and ls.counters["duplicate"] == 1000
    assert sum("rejected malformed" in m for m in lines) == 3
    assert sum("rejected message from agent 1" in m for m in lines) == 3
    (summary,) = [m for m in lines if "not logged" in m]
    assert summary.startswith("before step 1: 1994 more rejected messages not logged")
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="vgai_world.runtime.lockstep"):
        ls.malformed(P.agent_key("flood", 2, "action"), "bad length")  # a new step: logged again
        ls.begin(2)
    assert [r.getMessage() for r in caplog.records] == [
        "rejected malformed message on vgai/@v1/flood/agent/2/action: bad length"]


def test_huge_finite_values_are_malformed_on_every_path():
    """1e30 is finite but past MAX_MAGNITUDE: the generic decoders and the batch fast paths
    refuse it alike (a lie that a GNN would sum into its neighbours costs only its message)."""
    from vgai_world.runtime import batch_codec as BC

    big = np.array([1e30, 0.0])
    for buf, decode in ((P.encode_action(3, 1, big), P.decode_action),
                        (P.encode_outbox(3, 1, np.full(8, -1e300)), P.decode_outbox),
                        (P.encode_obs(AgentObs(3, 1, big, np.zeros(2))), P.decode_obs),
                        (P.encode_inbox(3, 1, [Message(2, 2, np.full(8, 1e7))]),
                         P.decode_inbox)):
        with pytest.raises(P.ProtocolError, match="MAX_MAGNITUDE"):
            decode(buf)
    ok = P.encode_outbox(3, 2, np.full(8, 0.5))
    assert BC.decode_outboxes([P.encode_outbox(3, 1, np.full(8, 1e30)), ok])[0] is None
    assert BC.decode_outboxes([ok])[0] is not None
    assert BC.decode_actions([P.encode_action(3, 1, big)])[0] is None
    edge = np.full(2, P.MAX_MAGNITUDE)  # the bound itself passes
    assert np.array_equal(P.decode_action(P.encode_action(3, 1, edge))[2], edge)
