"""The distributed runtime over real processes and real Zenoh (harness in conftest.py)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
import zenoh

from vgai_agent.local import LocalController
from vgai_world.core.graph import delivered, reachable
from vgai_world.core.rollout import rollout
from vgai_world.runtime import protocol as P
from vgai_world.runtime.protocol import LinkStatus

ROOT = Path(__file__).resolve().parents[2]


class Tap:
    """Decodes every ``<leaf>`` message of a run as seen on the router: on ``agent/*/<leaf>``,
    or inside the host batch that carries it (``host/*/<leaf>``, or the half of a
    ``host/*/reply`` pair; each item is a whole per-agent message)."""

    def __init__(self, session: zenoh.Session, run: str, leaf: str, decode) -> None:
        self.got: list[tuple[int, tuple]] = []
        self.batches = 0
        self.lock = threading.Lock()

        def on(sample: zenoh.Sample) -> None:
            i = P.parse_agent_key(str(sample.key_expr), run, leaf)
            with self.lock:
                self.got.append((i, decode(sample.payload.to_bytes())))

        bkey = next(k for k, leaves in P.BATCH_LEAVES.items() if leaf in leaves)

        def on_batch(sample: zenoh.Sample) -> None:
            host, _ = P.parse_host_key(str(sample.key_expr), run, bkey)
            payload = sample.payload.to_bytes()
            items = (P.decode_pair(payload)[1 + P.PAIRS[bkey].index(leaf)] if bkey in P.PAIRS
                     else P.decode_batch(payload)[1])
            with self.lock:
                self.batches += 1
                for item in items:
                    i = P.message_head(item)[2]
                    assert i in P.host_ids(host), (i, host)
                    self.got.append((i, decode(bytes(item))))
        cb = zenoh.handlers.Callback
        self.subs = [session.declare_subscriber(P.agents_wildcard(run, leaf),
                                                cb(on, indirect=False)),
                     session.declare_subscriber(P.hosts_wildcard(run, bkey),
                                                cb(on_batch, indirect=False))]


def _local(cfg):
    return LocalController(cfg.rho, cfg.potential, cfg.ts)


@pytest.mark.parametrize("vectorize", [True, False])
def test_same_trajectory_as_in_process_rollout(swarm, vectorize):
    """Hosts that step their agents in one vectorized call (the default) and hosts that call
    every agent's policy alone fly the in-process rollout's trajectory."""
    h = swarm.start(run=f"eq{int(vectorize)}", n=5, steps=40, seed=3, hosts=[[0, 1, 2], [3, 4]],
                    agent_args=() if vectorize else ("--no-vectorize",))
    res = h.wait()
    logs = "".join(p.read_text() for p in h.out.glob("agents*.log"))
    assert ("in one vectorized call" in logs) == vectorize and \
        ("one by one" in logs) == (not vectorize), logs[-2000:]
    ref = rollout(h.cfg, _local(h.cfg), seed=3)
    np.testing.assert_allclose(res.traj.positions, ref.positions, rtol=0, atol=1e-9)
    np.testing.assert_allclose(res.traj.actions, ref.actions, rtol=0, atol=1e-9)
    assert (res.traj.adj == ref.adj).all() and (res.traj.reach == ref.reach).all()
    c = res.counters
    assert c["steps"] == 40 and c["late"] == c["absent"] == c["malformed"] == c["stale"] == 0
    assert c["sent"] == 5 * 40 and c["delivered"] == int(ref.adj.sum())


def test_inbox_holds_current_neighbours_messages_of_t_minus_1(swarm):
    tap_in = Tap(swarm.session, "nb", "inbox", P.decode_inbox)
    tap_out = Tap(swarm.session, "nb", "outbox", P.decode_outbox)
    h = swarm.start(run="nb", n=4, steps=25, seed=1)
    res = h.wait()
    sent = {(i, t): p for i, (t, _, p) in tap_out.got}
    assert len(sent) == 4 * 25
    # the hosts (given their ids) take and send batches: the per-agent messages inside them
    # are what the radio relayed and what this checks
    assert tap_in.batches >= 25 and tap_out.batches >= 25
    inboxes = {(i, t): msgs for i, (t, _, msgs) in tap_in.got}
    assert len(inboxes) == 4 * 25
    pos = res.traj.positions
    for (i, t), msgs in inboxes.items():
        senders = [m.sender for m in msgs]
        expect = [] if t == 0 else np.flatnonzero(reachable(pos[t], h.cfg)[i]).tolist()
        assert senders == expect, (i, t)
        for m in msgs:
            assert m.t == t - 1
            np.testing.assert_array_equal(m.payload, sent[(m.sender, t - 1)])
            np.testing.assert_array_equal(m.payload[:2], pos[t - 1, m.sender])


def test_lost_links_are_never_delivered_and_are_counted(swarm):
    tap_in = Tap(swarm.session, "loss", "inbox", P.decode_inbox)
    h = swarm.start(run="loss", n=5, steps=30, seed=2, flock={"loss": 0.3})
    res = h.wait()
    lost = res.status == LinkStatus.LOST
    assert lost.sum() > 0 and res.counters["dropped_loss"] == int(lost.sum())
    for i, (t, _, msgs) in tap_in.got:
        assert not {m.sender for m in msgs} & set(np.flatnonzero(lost[t, i]))
    for t in range(1, 30):
        reach = reachable(res.traj.positions[t], h.cfg)
        expect = delivered(reach, 2, t, 0.3)
        assert (res.traj.adj[t] == expect).all()
        assert (lost[t] == (reach & ~expect)).all()
    ref = rollout(h.cfg, _local(h.cfg), seed=2)  # same seeded drops in-process
    np.testing.assert_allclose(res.traj.positions, ref.positions, rtol=0, atol=1e-9)


def test_byte_budget_caps_what_each_agent_receives(swarm):
    tap_in = Tap(swarm.session, "budget", "inbox", P.decode_inbox)
    h = swarm.start(run="budget", n=5, steps=12, seed=0, budget_bytes=48)  # one (r, v, u) message
    res = h.wait()
    over = res.status == LinkStatus.OVER_BUDGET
    assert over.sum() > 0 and res.counters["dropped_budget"] == int(over.sum())
    assert all(len(msgs) <= 1 for _, (_, _, msgs) in tap_in.got)
    assert ((res.status == LinkStatus.DELIVERED).sum(axis=2) <= 1).all()
    for i, (t, _, msgs) in tap_in.got:
        assert not {m.sender for m in msgs} & set(np.flatnonzero(over[t, i]))
    ref = rollout(h.cfg, _local(h.cfg), seed=0, budget_bytes=48)  # same budget in-process
    assert (res.traj.adj == ref.adj).all()
    np.testing.assert_allclose(res.traj.positions, ref.positions, rtol=0, atol=1e-9)


def test_budget_and_loss_same_links_and_trajectory_in_every_driver(swarm):
    """Distributed run, batched rollout and in-process message bus share one step loop: with a
    byte budget and packet loss they deliver the same links and fly the same trajectory."""
    from vgai_world.core.bus import run_agents

    h = swarm.start(run="budloss", n=6, steps=25, seed=5, budget_bytes=100, flock={"loss": 0.3})
    res = h.wait()
    c = res.counters
    assert c["dropped_budget"] > 0 and c["dropped_loss"] > 0
    ctrl = _local(h.cfg)
    ref = rollout(h.cfg, ctrl, seed=5, budget_bytes=100)
    bus = run_agents(h.cfg, [ctrl.agent_policy(i) for i in range(h.cfg.n)], seed=5,
                     budget_bytes=100)
    assert (bus.status == res.status).all()
    assert bus.counters == {k: c[k] for k in bus.counters}
    for tr in (ref, bus.trajectory):
        assert (tr.adj == res.traj.adj).all() and (tr.reach == res.traj.reach).all()
        np.testing.assert_allclose(res.traj.positions, tr.positions, rtol=0, atol=1e-9)


def test_killed_agent_gets_its_fallback_and_the_run_finishes(swarm):
    steps, kill_at = 150, 10
    killed = threading.Event()
    h = swarm.start(run="kill", n=4, steps=steps, seed=0, fallback="hold", deadline=2.0)

    def on_state(sample: zenoh.Sample) -> None:
        t = P.decode_state(sample.payload.to_bytes())[0]
        if t == kill_at and not killed.is_set():
            os.kill(h.agents[2].pid, signal.SIGKILL)
            killed.set()
    sub = swarm.session.declare_subscriber(P.world_key("kill", "state"),
                                           zenoh.handlers.Callback(on_state, indirect=False))
    res = h.wait(timeout=60)
    sub.undeclare()
    assert killed.is_set() and h.agents[2].wait(timeout=5) == -signal.SIGKILL
    fb = res.fallback
    assert not fb[: kill_at + 1].any() and fb[-1, 2] and not fb[:, [0, 1, 3]].any()
    first = int(np.argmax(fb[:, 2]))
    assert fb[first:, 2].all()
    c = res.counters
    assert c["steps"] == steps and c["late"] + c["absent"] == int(fb.sum()) and c["absent"] > 0
    # hold: agent 2 keeps applying its last action
    held = np.broadcast_to(res.traj.actions[first - 1, 2], (steps - first, 2))
    np.testing.assert_array_equal(res.traj.actions[first:, 2], held)
    assert res.summary["fallback_agents"] == [2]


def test_stalled_agent_is_late_then_catches_up(swarm):
    """SIGSTOP keeps agent 1's liveliness token up while it misses deadlines (late, zero
    fallback); after SIGCONT its backlog arrives stale and it rejoins the lockstep."""
    h = swarm.start(run="stall", n=3, steps=40, seed=1, deadline=0.3, fallback="zero")
    pid = h.agents[1].pid
    done = threading.Event()

    def on_state(sample: zenoh.Sample) -> None:
        t = P.decode_state(sample.payload.to_bytes())[0]
        if t == 5:
            os.kill(pid, signal.SIGSTOP)
        elif t == 8:
            os.kill(pid, signal.SIGCONT)
            done.set()
    sub = swarm.session.declare_subscriber(P.world_key("stall", "state"),
                                           zenoh.handlers.Callback(on_state, indirect=False))
    try:
        res = h.wait(timeout=60)
    finally:
        if h.agents[1].poll() is None:
            os.kill(pid, signal.SIGCONT)
        sub.undeclare()
    assert done.is_set()
    c, fb = res.counters, res.fallback
    assert c["late"] >= 2 and c["absent"] == 0 and c["late"] == int(fb.sum()) and c["stale"] >= 1
    assert res.summary["fallback_agents"] == [1] and not fb[:5].any() and not fb[-10:].any()
    assert (res.traj.actions[fb] == 0).all()


def test_malformed_actions_are_rejected_and_counted(swarm):
    h = swarm.start(run="bad", n=3, steps=30, seed=4)
    key = P.agent_key("bad", 1, "action")
    sent = threading.Event()

    def on_state(sample: zenoh.Sample) -> None:
        t = P.decode_state(sample.payload.to_bytes())[0]
        if t == 0 and not sent.is_set():
            for bad in (b"\x00garbage", P.encode_action(1, 1, np.zeros(2))[:-3],
                        P.encode("action", 1, 1, [np.array([np.nan, 0.0])]),
                        P.encode_action(1, 2, np.zeros(2))):  # agent 2's action on 1's key
                swarm.session.put(key, bad)
            # and on agent 0's inputs: its host rejects them and keeps stepping
            swarm.session.put(P.agent_key("bad", 0, "obs"), b"VGAI\x01")
            swarm.session.put(P.agent_key("bad", 0, "inbox"), P.encode_action(1, 0, np.zeros(2)))
            sent.set()
    sub = swarm.session.declare_subscriber(P.world_key("bad", "state"),
                                           zenoh.handlers.Callback(on_state, indirect=False))
    res = h.wait()
    sub.undeclare()
    assert sent.is_set() and res.counters["malformed"] == 4
    assert not res.fallback.any() and res.counters["steps"] == 30
    ref = rollout(h.cfg, _local(h.cfg), seed=4)
    np.testing.assert_allclose(res.traj.positions, ref.positions, rtol=0, atol=1e-9)
    assert "rejected malformed message" in (h.out / "world.log").read_text()
    assert (h.out / "agents0.log").read_text().count("rejected malformed message") == 2


def test_two_runs_on_the_same_router_do_not_interfere(swarm):
    a = swarm.start(run="runA", n=4, steps=30, seed=5)
    b = swarm.start(run="runB", n=4, steps=30, seed=6, hosts=[[0, 1, 2, 3]])
    ra, rb = a.wait(), b.wait()
    for res, h, seed in ((ra, a, 5), (rb, b, 6)):
        ref = rollout(h.cfg, _local(h.cfg), seed=seed)
        np.testing.assert_allclose(res.traj.positions, ref.positions, rtol=0, atol=1e-9)
        c = res.counters
        assert c["malformed"] == c["stale"] == c["late"] == c["absent"] == 0


def test_agents_claim_their_ids_and_config_from_the_world(swarm):
    h = swarm.start(run="auto", n=3, steps=10, seed=7, hosts=["auto", "auto", "auto"],
                    wait_timeout=15.0)
    res = h.wait()
    ref = rollout(h.cfg, _local(h.cfg), seed=7)
    np.testing.assert_allclose(res.traj.positions, ref.positions, rtol=0, atol=1e-9)


def test_world_times_out_clearly_without_agents(swarm):
    h = swarm.start(run="lonely", n=3, steps=5, agents=False, wait_timeout=1.0)
    h.wait(timeout=30, expect_rc=3)
    log = (h.out / "world.log").read_text()
    assert "agents [0, 1, 2] of run 'lonely' did not appear" in log and "vgai agent" in log


def test_vgai_swarm_command_json_and_record(tmp_path):
    mcap = tmp_path / "run.mcap"
    out = subprocess.run(
        [sys.executable, "-m", "vgai", "swarm", "--n", "4", "--steps", "15", "--seed",
         "1", "--hosts", "2", "--controller", "local", "--check", "--json", "--record", str(mcap)],
        cwd=ROOT, capture_output=True, text=True, timeout=90)
    assert out.returncode == 0, out.stderr[-3000:]
    doc = json.loads(out.stdout)
    assert doc["max_position_diff"] < 1e-9 and doc["counters"]["steps"] == 15
    assert doc["normalized_cost"] > 0 and doc["counters"]["sent"] == 60
    assert mcap.stat().st_size > 0 and "recording finished" in out.stderr


def _random_checkpoint(arch: str, out: Path) -> Path:
    """A ci-preset checkpoint with untrained weights: any weights must pass this test."""
    from vgai_train.checkpoint import untrained_checkpoint

    return untrained_checkpoint(arch, out)


def test_trained_ci_controller_same_trajectory_as_rollout(swarm, ci_run):
    """A controller really trained by `vgai train --preset ci` (tests/conftest.py) runs over
    real messages exactly as in-process."""
    from vgai_agent.registry import make_controller

    h = swarm.start(run="trained", n=5, steps=20, seed=3, hosts=[[0, 1, 2], [3, 4]],
                    controller="dagnn", checkpoint=ci_run, flock={"k_nn": 3})
    res = h.wait(timeout=90)
    ctrl = make_controller("dagnn", h.cfg, checkpoint=ci_run)
    ref = rollout(h.cfg, ctrl, seed=3)
    np.testing.assert_allclose(res.traj.positions, ref.positions, rtol=0, atol=1e-6)
    # the hosts stepped their agents as core.bus.run_batches does with the same groups
    from vgai_world.core.bus import run_batches
    from vgai_world.core.controller import agent_batch

    torch = pytest.importorskip("torch")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as the hosts (node.pin_torch_threads)
    try:
        bus = run_batches(h.cfg, [agent_batch(ctrl, [0, 1, 2]), agent_batch(ctrl, [3, 4])],
                          seed=3)
    finally:
        torch.set_num_threads(threads)
    np.testing.assert_array_equal(res.traj.positions, bus.trajectory.positions)
    assert np.abs(ref.actions).max() > 0.1  # the trained policy acts; this is no zero run
    assert res.counters["late"] == res.counters["absent"] == 0


@pytest.mark.parametrize("arch,budget,loss", [("dagnn", 0, 0.0), ("vis-grnn", 0, 0.0),
                                               ("dagnn", 400, 0.2)])
def test_learned_controller_same_trajectory_as_rollout(swarm, tmp_path, arch, budget, loss):
    from vgai_agent.registry import make_controller
    from vgai_train.checkpoint import make_images

    ckpt = _random_checkpoint(arch, tmp_path / f"ckpt_{arch}")
    h = swarm.start(run=f"l{arch.replace('-', '')}{budget}", n=4, steps=15, seed=2,
                    hosts=[[0, 1], [2, 3]], controller=arch, checkpoint=ckpt,
                    budget_bytes=budget, flock={"k_nn": 3, "loss": loss})
    res = h.wait(timeout=90)
    ctrl = make_controller(arch, h.cfg, checkpoint=ckpt)
    images = make_images(ctrl, h.cfg) if ctrl.needs_images else None
    ref = rollout(h.cfg, ctrl, seed=2, images=images, budget_bytes=budget)
    assert (res.traj.adj == ref.adj).all()
    if budget:
        assert res.counters["dropped_budget"] > 0 and res.counters["dropped_loss"] > 0
    # float32 networks: the per-agent and batched forms sum in different orders
    np.testing.assert_allclose(res.traj.positions, ref.positions, rtol=0, atol=1e-6)
    assert res.counters["late"] == res.counters["absent"] == 0
