"""Issue 12: hostile Zenoh clients against a real run (router process, world, agent host 0:2).

The attacker is a compromised agent host in this process: it serves agents 2 and 3 honestly
(their policies over its own Zenoh session, ``AgentHost``) and, at each step t, before agent 2's
reply leaves, puts its forgeries on the same session. Zenoh keeps one session's messages in
order, so every forgery for step t reaches the router before the world can close step t (it
waits for agent 2): each count below is exact, with no sleeping and no race.

Each attack runs three times. ``acl`` (a router process with the run's access control: compose,
multi-host) and ``world`` (the world's own router with it: ``vgai swarm``): the attacker holds
host 2:4's credentials and forges at once, which would often beat the genuine message
(``test_forgeries_win_without_access_control`` shows it does); the router refuses every one:
the trajectory equals the in-process rollout and no receiver counts anything. ``open``: no
access control (``vgai swarm --no-secure``); the attacker may watch the victim's own traffic
and forges right after each genuine message: our own checks must count every forgery
(duplicate, stale, rejected) and keep the trajectory exact. A forgery that wins the race with
access control off is believed: docs/RUNTIME.md, "Trust model". The victim host takes and
sends host batches (``host/agents-0-2/...``), so that is what open mode watches; the forgeries
go on the per-agent keys, which every receiver still honours, or in batches of their own.
"""

from __future__ import annotations

import re
import threading
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import zenoh

from vgai_agent.neighbour_state import STATE_LEN
from vgai_world.core.controller import AgentObs, Message
from vgai_world.core.rollout import rollout
from vgai_world.runtime import protocol as P

N, T = 4, 20
VICTIMS, MINE = [0, 1], [2, 3]
"""Agent host 0:2 runs as a process; the attacker serves 2:4 in this process."""
HOSTS = [VICTIMS, MINE]
RUN = "hostile"
FIXTURES = {"acl": "acl_swarm", "world": "world_acl_swarm", "open": "open_swarm",
            "tls": "tls_swarm"}
"""Topologies: a router process with usrpwd access control; the world as the router with it;
no access control; a router process over TLS with mutual authentication (issue 32)."""


@pytest.fixture(params=list(FIXTURES))
def mode(request) -> str:
    return request.param


@pytest.fixture
def run_swarm(request, mode):
    return request.getfixturevalue(FIXTURES[mode])


@pytest.fixture(params=["acl", "world"])
def secure_swarm(request):
    return request.getfixturevalue(FIXTURES[request.param])


def k(i: int, leaf: str) -> str:
    return P.agent_key(RUN, i, leaf)


def hk(leaf: str, ids: list[int] = VICTIMS) -> str:
    """A host's batch key (``obs``, ``inbox``: to it, ``reply``: from it): the victim host's genuine
    messages travel there (open mode watches them), and ``hk(leaf, MINE)`` is the attacker's
    own."""
    return P.host_key(RUN, P.host_name(ids), leaf)


Forge = Callable[[int, dict[str, zenoh.Sample], list[Message]], list[tuple[str, bytes]]]
"""(t, the victim's watched messages of t by key, agent 2's inbox of t) -> what to put."""


class _Gated:
    """Agent 2's policy: before its step t returns (and its reply is put), the attacker forges."""

    def __init__(self, inner, attacker: Attacker) -> None:
        self.inner, self.attacker = inner, attacker

    def reset(self) -> None:
        self.inner.reset()

    def step(self, obs, inbox):
        self.attacker.forge_for(obs.t, inbox)
        return self.inner.step(obs, inbox)


class Attacker:
    """Host 2:4, compromised (module docstring). ``watch``: keys of the victim's genuine
    messages to wait for at each step before forging (open mode; remote samples only)."""

    def __init__(self, swarm, mode: str, forge: Forge, watch: tuple[str, ...] = (),
                 controller: str = "local", checkpoint: Path | None = None,
                 tamper: Callable | None = None) -> None:
        from vgai_agent.node import AgentHost
        from vgai_agent.registry import make_controller
        from vgai_world.core.config import FlockConfig

        self.session = swarm.client(None if mode == "open" else "agents-2-4")
        self.forge, self.watch = forge, watch
        self.sent = 0
        self._seen: dict[int, dict[str, zenoh.Sample]] = {}
        self._cv = threading.Condition()
        self._subs = [self.session.declare_subscriber(
            key, zenoh.handlers.Callback(self._on, indirect=False),
            allowed_origin=zenoh.Locality.REMOTE) for key in watch]
        cfg = FlockConfig(n=N, steps=T, seed=0)
        ctrl = make_controller(controller, cfg, checkpoint=checkpoint)
        ctrl.reset(N)
        policies = {i: ctrl.agent_policy(i) for i in MINE}
        if tamper is not None:  # agent 2's own replies, changed by its compromised host
            policies[MINE[0]] = tamper(policies[MINE[0]])
        policies[MINE[0]] = _Gated(policies[MINE[0]], self)
        self.host = AgentHost(self.session, RUN, policies, n=N, steps=T,
                              payload_nbytes=int(getattr(ctrl, "payload_nbytes", 0)))
        self.host.__enter__()
        self._thread = threading.Thread(target=self.host.serve, kwargs={"world_timeout": 60},
                                        daemon=True)
        self._thread.start()

    def _on(self, sample: zenoh.Sample) -> None:
        t = P.decode(sample.payload.to_bytes()).t
        with self._cv:
            self._seen.setdefault(t, {}).setdefault(str(sample.key_expr), sample)
            self._cv.notify_all()

    def forge_for(self, t: int, inbox: list[Message]) -> None:
        with self._cv:
            ok = self._cv.wait_for(lambda: len(self._seen.get(t, {})) == len(self.watch), 30)
            seen = self._seen.get(t, {})
        assert ok, f"the victim's messages of step {t} never came"
        for key, payload in self.forge(t, seen, inbox):
            self.session.put(key, payload, timestamp=self.session.new_timestamp())
            self.sent += 1

    def close(self) -> dict[str, int]:
        """Stop serving; this host's counters."""
        self._thread.join(timeout=30)
        self.host.__exit__(None, None, None)
        return dict(self.host.counters)


def run(swarm, mode: str, forge: Forge, watch: tuple[str, ...] = (), atol: float = 1e-12,
        controller: str = "local", checkpoint: Path | None = None, tamper=None,
        setup: Callable[[Attacker], object] | None = None, strict: bool = True,
        record: Path | None = None, **extra):
    """The world (and with ``record`` a ``vgai record`` process, which the world waits for),
    then the attacker (host 2:4; ``setup`` is run on it), then host 0:2; wait. ``strict``:
    assert every step ran with every action in time and the trajectory is the in-process
    rollout's. (result, victim host's counters, attacker)."""
    from vgai_agent.registry import make_controller

    swarm.prepare(RUN, HOSTS)
    if record is not None:
        extra["wait_recorder"] = True
    h = swarm.start(run=RUN, n=N, steps=T, hosts=[VICTIMS], controller=controller,
                    checkpoint=checkpoint, agents=False, **extra)
    rec = None
    if record is not None:
        rec = swarm._spawn(["record", "--run", RUN, "--connect", swarm.endpoint, "--out",
                            str(record), *swarm._credentials("recorder")], h.out / "rec.log")
    a = Attacker(swarm, mode, forge, watch, controller, checkpoint, tamper)
    if setup is not None:
        setup(a)
    swarm.start_hosts(h, [VICTIMS], controller, checkpoint)
    res = h.wait(timeout=120)
    a.close()
    if rec is not None:
        assert rec.wait(timeout=60) == 0, (h.out / "rec.log").read_text()[-2000:]
    log = h.out / "agents0.log"
    assert "world finished after 20 steps" in log.read_text()
    ref = rollout(h.cfg, make_controller(controller, h.cfg, checkpoint=checkpoint), seed=0)
    if strict:
        c = res.counters
        assert c["steps"] == T and c["late"] == c["absent"] == c["policy_error"] == 0, c
        assert c["received_action"] == c["received_outbox"] == N * T, c
        np.testing.assert_allclose(res.traj.positions, ref.positions, rtol=0, atol=atol)
    res.reference = ref
    return res, host_counters(log), a


def host_counters(log: Path) -> dict[str, int]:
    """A host's counters from its stop line ("agents 0,1 stop: ... (40 steps; malformed 0,
    stale 0, ...)")."""
    m = re.search(r" stop: .*\(\d+ steps; (.*)\)\s*$", log.read_text(), re.M)
    assert m, f"no stop line in {log}:\n{log.read_text()[-2000:]}"
    return {kv.rsplit(" ", 1)[0]: int(kv.rsplit(" ", 1)[1]) for kv in m.group(1).split(", ")}


def untouched(res, victim: dict[str, int]) -> None:
    """Nothing forged reached the world or the victim's host (access control on)."""
    c = res.counters
    assert c["duplicate"] == c["stale"] == c["malformed"] == c["rejected"] == 0, c
    assert not any(victim.values()), victim


def _router_up(swarm) -> None:
    """The run's router listening (in ``world`` mode the world's: started without hosts; the
    fixture's teardown stops it)."""
    swarm.prepare(RUN, HOSTS)
    if swarm.world_router:
        swarm.start(run=RUN, n=N, steps=T, hosts=HOSTS, agents=False, wait_timeout=120.0)


# ------------------------------------------------------------------------------------ attacks
def test_outsiders_are_refused_at_connect(secure_swarm, tmp_path):
    """No credentials, a wrong password, a world-readable credentials file: no session."""
    from vgai_world.core.config import ConfigError
    from vgai_world.runtime.transport import Endpoints, open_session

    _router_up(secure_swarm)
    ep = secure_swarm.endpoint
    secure_swarm.client("recorder", connect_timeout=60)  # the router is up: valid ones connect
    with pytest.raises(ConnectionError, match="needs --credentials"):
        open_session(Endpoints(mode="client", connect=[ep], connect_timeout=2.0))
    user = secure_swarm.secrets.credentials["world"].read_text().split(":")[0]
    wrong = tmp_path / "wrong"
    wrong.write_text(f"{user}:not-the-password\n")
    wrong.chmod(0o600)
    with pytest.raises(ConnectionError, match="a wrong password is refused"):
        open_session(Endpoints(mode="client", connect=[ep], connect_timeout=2.0,
                               credentials=wrong))
    wrong.chmod(0o644)
    with pytest.raises(ConfigError, match="chmod 600"):
        Endpoints(mode="client", connect=[ep], credentials=wrong)


def test_the_recorder_puts_nothing(run_swarm, mode):
    """The recorder (an observer) puts an action, an outbox, an observation and an end, then
    queries ``world/config`` (which it may) on the same session and priority: the query is a
    fence, it reaches the watcher after anything put before it. With access control none of
    the puts arrives; without, every one does (the same path: the first result is the
    router's doing)."""
    _router_up(run_swarm)
    watcher = run_swarm.client("world", connect_timeout=60)
    got: list[str] = []
    fenced = threading.Event()
    cfg_key = P.world_key(RUN, "config")

    def on_query(q: zenoh.Query) -> None:
        fenced.set()
        q.reply(cfg_key, b"{}")
    decls = [watcher.declare_subscriber(f"{P.run_root(RUN)}/**", zenoh.handlers.Callback(
                 lambda s: got.append(str(s.key_expr)), indirect=False)),
             watcher.declare_queryable(cfg_key, zenoh.handlers.Callback(on_query,
                                                                        indirect=False))]
    rec = run_swarm.client("recorder")
    forged = {k(0, "action"): P.encode_action(0, 0, np.ones(2)),
              k(0, "outbox"): P.encode_outbox(0, 0, np.ones(4)),
              k(1, "obs"): P.encode_obs(AgentObs(0, 1, np.ones(2), np.ones(2))),
              P.world_key(RUN, "end"): P.encode_end(T, np.zeros((N, 2)), np.zeros((N, 2)), {})}
    pubs = {key: rec.declare_publisher(key) for key in forged}
    # a session puts only once it knows a subscriber matches: wait until it does, so that
    # every put below leaves the recorder (and with access control stops at the router)
    matching = dict.fromkeys(forged, False)
    cv = threading.Condition()

    def on_match(key: str):
        def cb(status: zenoh.MatchingStatus) -> None:
            with cv:
                matching[key] = status.matching
                cv.notify_all()
        return cb
    decls += [pub.declare_matching_listener(zenoh.handlers.Callback(on_match(key),
                                                                    indirect=False))
              for key, pub in pubs.items()]
    with cv:
        for key, pub in pubs.items():
            matching[key] = matching[key] or pub.matching_status
        assert cv.wait_for(lambda: all(matching.values()), 30), matching
    for key, payload in forged.items():
        pubs[key].put(payload)
    list(rec.get(cfg_key, target=zenoh.QueryTarget.ALL, timeout=10.0))
    assert fenced.wait(30), "the recorder's query never reached the watcher"
    assert sorted(got) == ([] if mode != "open" else sorted(forged)), got
    for d in [*decls, *pubs.values()]:
        d.undeclare()


def test_action_as_another_agent(run_swarm, mode):
    """(a) Host 2:4 puts actions (u = [9, 9]) on agent 0's key; with access control it also
    declares agent 0's liveliness token (the genuine host would refuse to start next to it).
    Open mode: either of each pair may come first (``one_of_each_pair_dropped``); the forgery
    is well formed, so the second is always a ``duplicate``."""
    secure = mode != "open"
    tokens: list = []

    def setup(a: Attacker) -> None:
        if secure:
            tokens.append(a.session.liveliness().declare_token(k(0, "alive")))

    res, victim, a = run(run_swarm, mode, lambda t, _s, _i: [
        (k(0, "action"), P.encode_action(t, 0, np.full(2, 9.0)))],
        watch=() if secure else (hk("reply"),), setup=setup, strict=secure)
    assert a.sent == T
    if secure:
        tokens[0].undeclare()
        untouched(res, victim)
    else:
        one_of_each_pair_dropped(res, a)
        assert res.counters["duplicate"] == T, res.counters


def test_outbox_as_another_agent(run_swarm, mode):
    """(b) Host 2:4 puts 2-element outboxes (the controller sends 6) as agent 0, and relays
    the messages of agents 0 and 1 it heard (sent at t - 1) as their outboxes of t (a replay;
    open mode: agent 0's only, once its genuine outbox of t is in). (Its own agents' keys are
    its own: what a host puts for the agents it serves is believed, whatever the access
    control.)"""
    secure = mode != "open"
    relayed: list[int] = []

    def forge(t: int, _seen, inbox: list[Message]) -> list[tuple[str, bytes]]:
        out = [(k(0, "outbox"), P.encode_outbox(t, 0, np.array([7.0, 7.0])))]
        for m in inbox:
            if m.sender in (VICTIMS if secure else [0]):
                out.append((k(m.sender, "outbox"), P.encode_outbox(t, m.sender, m.payload)))
                relayed.append(m.sender)
        return out

    res, victim, a = run(run_swarm, mode, forge, watch=() if secure else (hk("reply"),),
                         strict=secure)
    assert a.sent == T + len(relayed) and relayed
    if secure:
        untouched(res, victim)
    else:
        one_of_each_pair_dropped(res, a)


def test_batch_as_another_host(run_swarm, mode):
    """(a') Host 2:4 puts a batch of actions (u = [9, 9]) for agent 0 on host 0:2's batch key:
    with access control refused at the router; open: every one a ``duplicate`` (after the
    genuine batch)."""
    secure = mode != "open"
    res, victim, a = run(run_swarm, mode, lambda t, _s, _i: [
        (hk("reply"), P.encode_pair([], [P.encode_action(t, 0, np.full(2, 9.0))]))],
        watch=() if secure else (hk("reply"),), strict=secure)
    assert a.sent == T
    if secure:
        untouched(res, victim)
    else:
        one_of_each_pair_dropped(res, a)


def one_of_each_pair_dropped(res, a: Attacker) -> None:
    """Open mode, a forgery put as soon as the genuine message it copies is seen: nothing
    orders the two at the world. The router fans the genuine one out to the world and to the
    attacker on separate links, so on a loaded machine the forgery can reach the world first
    and win (measured: ~1 run in 10-15 at load 10). What holds in either order is that the
    world takes the first of each (t, agent) pair and drops the other: a forgery that comes
    second is a ``duplicate``; one that comes first is taken (or dropped as ``malformed`` if
    its shape is wrong) and the genuine one is the ``duplicate``. Only access control stops
    the forgery (the secure modes)."""
    c = res.counters
    assert c["steps"] == T and c["stale"] == 0, c
    assert c["duplicate"] + c["malformed"] == a.sent, c


def test_own_batch_for_another_agent(run_swarm, mode):
    """Host 2:4 puts, on its own batch key (which access control lets it put on), an action
    for agent 0, which it does not serve: the world drops that item alone (``malformed``) in
    every mode, before agent 0's genuine action, and the trajectory is the rollout's."""
    res, victim, a = run(run_swarm, mode, lambda t, _s, _i: [
        (hk("reply", MINE), P.encode_pair([], [P.encode_action(t, 0, np.full(2, 9.0))]))])
    assert a.sent == T
    c = res.counters
    assert c["malformed"] == T and c["duplicate"] == c["stale"] == 0, c
    assert not any(victim.values()), victim


def test_obs_and_inbox_straight_to_an_agent(run_swarm, mode):
    """(c) Host 2:4 puts agent 0's observation (moved 5 m) and an inbox holding a message of
    agent 3 that the radio never delivered (past the radio: whether or not 3 is in range)."""
    secure = mode != "open"

    def forge(t: int, _seen, _inbox) -> list[tuple[str, bytes]]:
        return [(k(0, "obs"), P.encode_obs(AgentObs(t, 0, np.full(2, 5.0), np.zeros(2)))),
                (k(0, "inbox"), P.encode_inbox(t, 0, [Message(3, t - 1, np.zeros(STATE_LEN))]))]

    res, victim, a = run(run_swarm, mode, forge,
                         watch=() if secure else (hk("obs"), hk("inbox")))
    assert a.sent == 2 * T
    if secure:
        untouched(res, victim)
    else:  # each after the genuine one: a duplicate if agent 0 had not run t yet, else stale
        assert victim["duplicate"] + victim["stale"] == 2 * T, victim


def test_future_step_observation_to_a_recurrent_agent(run_swarm, mode, tmp_path):
    """(d) A GRNN (hidden state carried across steps) is sent observations and inboxes of
    future steps. With access control the attacker sends step t + 1's while agent 2 acts at t,
    i.e. before the world can have sent it: held, it would be run instead of the world's; and
    one 50 steps ahead (beyond the hold window, node.AHEAD) in every mode."""
    pytest.importorskip("torch")
    from vgai_train.checkpoint import untrained_checkpoint

    ckpt = untrained_checkpoint("grnn", tmp_path / "grnn")
    secure = mode != "open"

    def forge(t: int, _seen, _inbox) -> list[tuple[str, bytes]]:
        out = []
        for u in ([t + 1, t + 50] if secure else [t + 50]):
            out += [(k(0, "obs"), P.encode_obs(AgentObs(u, 0, np.full(2, 3.0), np.ones(2)))),
                    (k(0, "inbox"), P.encode_inbox(u, 0, []))]
        return out

    res, victim, a = run(run_swarm, mode, forge, watch=() if secure else (hk("obs"),),
                         atol=1e-6, controller="grnn", checkpoint=ckpt)
    if secure:
        assert a.sent == 4 * T
        untouched(res, victim)
    else:
        assert a.sent == 2 * T and victim["rejected"] == 2 * T, victim


def test_fake_world_end(run_swarm, mode, tmp_path):
    """(e) At step 5 host 2:4 puts two ``world/end``: one after 6 steps, one after T (the
    run's length) before any host was given step T - 1. Without access control the hosts
    reject both (counted ``rejected``) and go on, and so does the recorder (it records them
    but stops only at the world's): its file has every step and the genuine end."""
    from vgai_world.recording import load_run

    end = lambda t: P.encode_end(t, np.zeros((N, 2)), np.zeros((N, 2)), {})  # noqa: E731
    key = P.world_key(RUN, "end")
    mcap = tmp_path / "run.mcap"
    res, victim, a = run(run_swarm, mode, lambda t, _s, _i: [(key, end(6)), (key, end(T))]
                         if t == 5 else [], record=mcap)
    assert a.sent == 2
    data = load_run(mcap)
    assert len(data.steps) == T and data.end is not None and not data.recording.truncated
    if mode != "open":
        untouched(res, victim)
    else:
        assert victim["rejected"] == 2, victim


def test_a_hosts_own_bad_outbox_costs_only_its_own_messages(world_acl_swarm):
    """What access control cannot stop: host 2:4 puts 2-element outboxes on its own agent 2's
    key (its to put). The radio relays them; every receiver drops agent 2's message alone
    (counted malformed) and runs the step on the rest, so nobody falls back (before, the
    whole inbox was rejected: the neighbours never ran that step again)."""
    class Short:
        def __init__(self, inner) -> None:
            self.inner = inner

        def reset(self) -> None:
            self.inner.reset()

        def step(self, obs, inbox):
            u, _ = self.inner.step(obs, inbox)
            return u, np.zeros(2)

    res, victim, a = run(world_acl_swarm, "world", lambda t, _s, _i: [], tamper=Short,
                         strict=False)
    c = res.counters
    assert c["steps"] == T and c["late"] == c["absent"] == 0 and c["sent"] == N * T, c
    assert victim["malformed"] > 0, victim
    assert victim["stale"] == victim["duplicate"] == victim["rejected"] == 0, victim


def test_forgeries_win_without_access_control(open_swarm):
    """Why the router must refuse them: the secure modes' next-step observation and inbox,
    sent while agent 2 acts at t (so before the world can send step t + 1's), with no access
    control. Agent 0 runs step t + 1 on them; the world's arrive second (counted duplicate or
    stale) and the trajectory is not the rollout's."""
    res, victim, a = run(open_swarm, "open", lambda t, _s, _i: [
        (k(0, "obs"), P.encode_obs(AgentObs(t + 1, 0, np.full(2, 3.0), np.ones(2)))),
        (k(0, "inbox"), P.encode_inbox(t + 1, 0, []))], strict=False, deadline=0.5)
    assert victim["duplicate"] + victim["stale"] == 2 * (T - 1), victim
    assert np.abs(res.traj.positions - res.reference.positions).max() > 0.1
