"""Issue 32, finding 2, against compose as ``vgai compose`` writes it: one agent host's
credentials steer nobody else.

Compose's agent replicas used to share one ``agents`` identity (``vgai secure init
--claim-ids``) that could act for every agent; holding it, an attacker (a) had the world apply
forged actions for every replica's agents, (b) claimed every id under made-up claimant names,
so that every replica died and no run happened, and (c) declared every agent's liveliness
token, so that every replica refused to start while the world ran with every action late.

Here the compose file's own services run as real processes over real Zenoh (the file for N = 4
on 2 hosts: credentials, a ``vgai router --acl`` with the config they wrote, recorder, world,
host ``agents-2-4``), and the attacker is host ``agents-0-2``'s container, compromised: in this
process, with that host's credentials file, it serves its own agents 0 and 1 honestly (so the
run can be compared with the in-process rollout) and tries all three against host 2:4 before
and during the run: (c) tokens for agents 2 and 3 and for host ``agents-2-4`` before that host
starts; (b) a claim of every id under made-up names (a world-credentialed query, the control,
shows the allocator answering right then); (a) actions u = [9, 9] for agents 2 and 3 at every
step t, put before agent 0's own reply of t leaves, so the world cannot close step t before
they reach the router. Each is refused there: the trajectory equals the in-process rollout,
every action arrived in time, and no forged message reached the world (no duplicate, stale or
malformed). That a forgery which does reach the world wins or is counted is
tests/robust/test_hostile.py's (``open`` mode).
"""

from __future__ import annotations

import signal
import threading

import numpy as np
import zenoh
from compose_harness import ComposeRun, agent_hosts, compose_text
from swarm_harness import RunResult

from vgai.commands.compose_cmd import render
from vgai_agent.node import AgentHost
from vgai_agent.registry import make_controller
from vgai_world.core.config import FlockConfig
from vgai_world.core.rollout import rollout
from vgai_world.runtime import protocol as P
from vgai_world.runtime.id_claim import ids_key
from vgai_world.runtime.transport import Endpoints, open_session

N, H, T, RUN = 4, 2, 20, "composeattack"
MINE, VICTIMS = [0, 1], [2, 3]
"""Host agents-0-2 is the attacker's; agents-2-4 runs as the compose file says."""


class _Forging:
    """Agent 0's policy: before its step t returns (and its reply is put), ``forge(t)``."""

    def __init__(self, inner, forge) -> None:
        self.inner, self.forge = inner, forge

    def reset(self) -> None:
        self.inner.reset()

    def step(self, obs, inbox):
        self.forge(obs.t)
        return self.inner.step(obs, inbox)


def _world_up(session: zenoh.Session) -> None:
    """Wait for the world's liveliness token (every host may watch it)."""
    up = threading.Event()
    sub = session.liveliness().declare_subscriber(
        P.world_key(RUN, "alive"), zenoh.handlers.Callback(
            lambda s: up.set() if s.kind == zenoh.SampleKind.PUT else None, indirect=False),
        history=True)
    try:
        assert up.wait(60), "the world never came up"
    finally:
        sub.undeclare()


def test_one_compose_host_can_forge_claim_or_squat_for_no_other(tmp_path):
    c = ComposeRun(tmp_path, {"VGAI_STEPS": str(T), "VGAI_RUN": RUN, "VGAI_CONTROLLER": "local"},
                   render(compose_text(), N, H))
    assert agent_hosts(c.services) == ["agents-0-2", "agents-2-4"]
    sessions: list[zenoh.Session] = []

    def client(service_or_user: str) -> zenoh.Session:
        creds = (c.credentials(service_or_user) if service_or_user in c.services
                 else c.secrets / service_or_user / "credentials")
        s = open_session(Endpoints(mode="client", connect=[c.endpoint], credentials=creds,
                                   connect_timeout=60))
        sessions.append(s)
        return s

    host = None
    try:
        world = c.up_to_world()
        me = client("agents-0-2")  # the compromised host's own credentials
        _world_up(me)
        # (c) squat the other host's agents' tokens and its host token
        squat = [me.liveliness().declare_token(P.agent_key(RUN, i, "alive")) for i in VICTIMS]
        squat.append(me.liveliness().declare_token(P.host_key(RUN, "agents-2-4", "alive")))
        # (b) claim every id under made-up names; the world's own query shows the allocator
        # answers at this moment (it hands out one id that nobody uses: hosts never claim)
        control = list(client("world").get(f"{ids_key(RUN)}?claimant=control", timeout=10))
        assert any(r.ok is not None for r in control), "the allocator did not answer the world"
        claims = [r for k in range(N)
                  for r in me.get(f"{ids_key(RUN)}?claimant=made-up-{k}", timeout=3)]
        assert not any(r.ok is not None for r in claims), "a host claimed an id"
        # (a) forge the other host's actions at every step, timed to win
        sent = []

        def forge(t: int) -> None:
            for i in VICTIMS:
                me.put(P.agent_key(RUN, i, "action"), P.encode_action(t, i, np.full(2, 9.0)),
                       timestamp=me.new_timestamp())
                sent.append((t, i))
        cfg = FlockConfig(n=N, steps=T, seed=0)
        ctrl = make_controller("local", cfg)
        ctrl.reset(N)
        policies = {i: ctrl.agent_policy(i) for i in MINE}
        policies[MINE[0]] = _Forging(policies[MINE[0]], forge)
        host = AgentHost(me, RUN, policies, n=N, steps=T,
                         payload_nbytes=int(getattr(ctrl, "payload_nbytes", 0)))
        host.__enter__()
        serving = threading.Thread(target=host.serve, kwargs={"world_timeout": 60}, daemon=True)
        serving.start()
        victim = c.start("agents-2-4")  # after the squat: it must start all the same
        assert world.wait(timeout=180) == 0, c.log("world")[-3000:]
        serving.join(timeout=30)
        assert len(sent) == len(VICTIMS) * T
        assert "world finished after 20 steps" in c.log("agents-2-4"), c.log("agents-2-4")
        victim.send_signal(signal.SIGTERM)
        assert victim.wait(timeout=30) == 0 and "Traceback" not in c.log("agents-2-4")
        for tok in squat:
            tok.undeclare()
    finally:
        if host is not None:
            host.__exit__(None, None, None)
        for s in sessions:
            s.close()
        c.close()
    res = RunResult.load(tmp_path / "recordings" / RUN / "world")
    k = res.counters
    assert k["steps"] == T and k["late"] == k["absent"] == k["policy_error"] == 0, k
    assert k["received_action"] == k["received_outbox"] == N * T, k
    assert k["duplicate"] == k["stale"] == k["malformed"] == k["rejected"] == 0, k
    ref = rollout(cfg, make_controller("local", cfg), seed=0)
    np.testing.assert_allclose(res.traj.positions, ref.positions, rtol=0, atol=1e-12)
