"""Issue 12: faults, spoofing and user errors (each test fails on the main before the issue)."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh

from vgai_world.runtime import protocol as P
from vgai_world.runtime.transport import Endpoints, free_port, open_session

ROOT = Path(__file__).resolve().parents[2]


def vgai(*argv: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "vgai", *argv], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout)


def _wait_token(session: zenoh.Session, key: str, timeout: float = 60.0) -> None:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if any(r.ok is not None for r in session.liveliness().get(key, timeout=1.0)):
            return
    raise AssertionError(f"no liveliness token on {key} within {timeout} s")


# ------------------------------------------------------------------------------------ faults
def test_swarm_survives_a_dead_host_and_reports_it(tmp_path):
    port = free_port()
    run = "deadhost"
    secrets = tmp_path / "secrets"
    p = subprocess.Popen([sys.executable, "-m", "vgai", "swarm", "--n", "4", "--hosts", "2",
                          "--controller", "local", "--steps", "120", "--port", str(port),
                          "--run", run, "--json", "--deadline", "2", "--out",
                          str(tmp_path / "o"), "--secrets", str(secrets)], cwd=ROOT,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    killed = threading.Event()
    creds = secrets / "recorder" / "credentials"  # an observer: it may watch the run
    t_end = time.monotonic() + 60
    while not creds.exists() and p.poll() is None and time.monotonic() < t_end:
        time.sleep(0.05)  # poll for the swarm's credentials until the deadline
    sess = open_session(Endpoints(mode="client", connect=[f"tcp/127.0.0.1:{port}"],
                                  connect_timeout=60, credentials=creds))

    def on_state(sample: zenoh.Sample) -> None:
        if P.decode_state(sample.payload.to_bytes())[0] == 10 and not killed.is_set():
            killed.set()
            for pid in _children(p.pid):
                if "2:4" in Path(f"/proc/{pid}/cmdline").read_text(errors="replace"):
                    subprocess.run(["kill", "-9", str(pid)], check=False)
    sub = sess.declare_subscriber(P.world_key(run, "state"),
                                  zenoh.handlers.Callback(on_state, indirect=False))
    out, err = p.communicate(timeout=180)
    sub.undeclare()
    sess.close()
    assert killed.is_set() and p.returncode == 0, err[-3000:]
    doc = json.loads(out)
    assert doc["counters"]["steps"] == 120 and doc["counters"]["absent"] > 0
    assert [h["ids"] for h in doc["dead_hosts"]] == ["2:4"]
    assert (tmp_path / "o" / "summary.json").is_file()


def _children(pid: int) -> list[int]:
    kids = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        kids += [int(k) for k in (task / "children").read_text().split()]
    return kids


def test_stray_liveliness_id_is_not_counted_as_present(swarm):
    token = swarm.session.liveliness().declare_token(P.agent_key("stray", 8, "alive"))
    h = swarm.start(run="stray", n=3, steps=5, hosts=[[0, 1]], wait_timeout=4.0)
    h.wait(timeout=60, expect_rc=3)
    token.undeclare()
    log = (h.out / "world.log").read_text()
    assert "agents [2] of run 'stray' did not appear" in log and "agent 8, outside" in log


def test_second_host_for_an_id_and_second_world_are_refused(swarm, tmp_path):
    h = swarm.start(run="dup", n=3, steps=20, hosts=[[0, 1]], wait_timeout=60.0)
    _wait_token(swarm.session, P.agent_key("dup", 1, "alive"))
    cfg = str(h.out / "config.json")
    dup = vgai("agent", "--run", "dup", "--ids", "1", "--config", cfg, "--connect",
               swarm.endpoint, "--world-timeout", "30")
    assert dup.returncode == 2 and "already served by another host" in dup.stderr, dup.stderr
    w2 = vgai("world", "--run", "dup", "--config", cfg, "--connect", swarm.endpoint)
    assert w2.returncode == 2 and "another world already runs run 'dup'" in w2.stderr, w2.stderr
    other_n = tmp_path / "n4.json"
    other_n.write_text(json.dumps(dict(json.loads(Path(cfg).read_text()), n=4)))
    bad = vgai("agent", "--run", "dup", "--ids", "2", "--config", str(other_n), "--connect",
               swarm.endpoint, "--world-timeout", "30")
    assert bad.returncode == 2 and "differs from the world's" in bad.stderr and "n (here 4" \
        in bad.stderr, bad.stderr
    swarm._spawn(["agent", "--run", "dup", "--ids", "2", "--config", cfg, "--connect",
                  swarm.endpoint], h.out / "agents_last.log")
    res = h.wait(timeout=90)
    assert res.counters["steps"] == 20 and res.counters["duplicate"] == 0


def test_recorder_finishes_its_file_when_the_world_is_killed(swarm, tmp_path):
    """SIGKILL the world at step 5: the recorder notices its token go, finishes the MCAP (a
    complete file, not a truncated one) and exits by itself; so do the agent hosts."""
    import os
    import signal

    from vgai_world.recording import load_run

    mcap = tmp_path / "killed.mcap"
    rec = swarm._spawn(["record", "--run", "wk", "--connect", swarm.endpoint, "--out",
                        str(mcap)], tmp_path / "rec.log")
    _wait_token(swarm.session, P.recorder_key("wk"))
    killed = threading.Event()
    h = None

    def on_state(sample: zenoh.Sample) -> None:
        if P.decode_state(sample.payload.to_bytes())[0] == 5 and not killed.is_set():
            killed.set()
            os.kill(h.world.pid, signal.SIGKILL)
    sub = swarm.session.declare_subscriber(P.world_key("wk", "state"),
                                           zenoh.handlers.Callback(on_state, indirect=False))
    h = swarm.start(run="wk", n=3, steps=400, hosts=[[0, 1, 2]], wait_recorder=True)
    assert h.world.wait(timeout=120) == -signal.SIGKILL and killed.is_set()
    assert rec.wait(timeout=30) == 0, (tmp_path / "rec.log").read_text()[-2000:]
    assert "world left before its end message" in (tmp_path / "rec.log").read_text()
    assert h.agents[0].wait(timeout=30) == 1  # "world left": not a finished run
    sub.undeclare()
    data = load_run(mcap)
    assert not data.recording.truncated and data.end is None
    assert 6 <= len(data.steps) < 400


@pytest.mark.parametrize("cmd", [["agent", "--ids", "0", "--n", "4"], ["record"],
                                 ["world", "--n", "4"]])
def test_connecting_to_nothing_is_one_line_exit_2_at_once(cmd):
    t0 = time.monotonic()
    out = vgai(*cmd, "--run", "r", "--connect", f"tcp/127.0.0.1:{free_port()}", timeout=60)
    took = time.monotonic() - t0
    assert out.returncode == 2 and took < 15, (took, out.stderr[-2000:])
    lines = [ln for ln in out.stderr.splitlines() if ln.startswith("vgai ")]
    assert len(lines) == 1 and "nothing listens on tcp/127.0.0.1:" in lines[0], out.stderr
    assert "Traceback" not in out.stderr and ".rs:" not in out.stderr


def test_a_policy_exception_is_policy_error_not_late(swarm):
    """Agent 1's policy raises at step 3 (a real world process; the hosts in this process):
    the world applies the fallback at once, counted policy_error, and never waits out the
    30 s deadline."""
    from vgai_agent.local import LocalController
    from vgai_agent.node import AgentHost

    class Raising:
        def __init__(self, inner) -> None:
            self.inner = inner

        def reset(self) -> None:
            self.inner.reset()

        def step(self, obs, inbox):
            if obs.t == 3:
                raise RuntimeError("injected policy failure")
            return self.inner.step(obs, inbox)

    h = swarm.start(run="perr", n=4, steps=10, agents=False, deadline=30.0)
    ctrl = LocalController(h.cfg.rho)
    policies = {i: ctrl.agent_policy(i) for i in range(4)}
    policies[1] = Raising(policies[1])
    host = AgentHost(swarm.session, "perr", policies, n=4, steps=10,
                     payload_nbytes=ctrl.payload_nbytes)
    with host:
        t0 = time.monotonic()
        host.serve(world_timeout=60)
        took = time.monotonic() - t0
    res = h.wait(timeout=60)
    c = res.counters
    assert c["policy_error"] == 1 and c["late"] == c["absent"] == 0, c
    assert host.counters["policy_error"] == 1 and res.fallback[3, 1] and res.fallback.sum() == 1
    assert took < 30, f"the world waited for the deadline ({took:.1f} s)"


def test_swarm_check_fails_beyond_atol():
    out = vgai("swarm", "--n", "4", "--steps", "30", "--hosts", "2", "--controller", "local",
               "--check", "--deadline", "0.0005", timeout=180)
    assert out.returncode == 1 and "FAIL" in out.stdout, out.stdout + out.stderr[-2000:]
    ok = vgai("swarm", "--n", "3", "--steps", "10", "--hosts", "1", "--controller", "local",
              "--check", timeout=180)
    assert ok.returncode == 0 and "PASS" in ok.stdout, ok.stderr[-2000:]
    # the summary shows every counter hostile or broken peers move, zeros included
    assert "refused: duplicate 0  rejected 0  stray 0  policy error 0" in ok.stdout, ok.stdout


# ------------------------------------------------------------------------------ user errors
@pytest.mark.parametrize("argv, why", [
    (["swarm", "--port", "99999"], "--port 99999"),
    (["swarm", "--n", "100000"], "GiB"),
    (["swarm", "--controller", "nope"], "unknown controller 'nope'"),
    (["swarm", "--record", "/proc/nope/run.mcap"], "--record"),
    (["swarm", "--out", "/proc/version"], "not a directory"),
    (["world", "--out", "/proc/version"], "not a directory"),
    (["world", "--listen", "notanendpoint"], "tcp/HOST:PORT"),
    (["world", "--listen", "tcp/10.254.254.254:7447"], "not an address of this machine"),
    (["record", "--run", "r", "--out", "/proc/nope/x.mcap"], "--out"),
    (["eval", "--controller", "local", "--steps", "100000000000"], "GiB"),
    (["eval", "--controller", "local", "--link-model", "pathloss.exponent=nan"],
     "pathloss.exponent='nan': use a number"),
    (["eval", "--controller", "local", "--link-model", "delay.enabled=no"],  # not "on"
     "delay.enabled='no': use true or false"),
    (["eval", "--controller", "local", "--seeds", "1000", "--save", "/proc/nope"],
     "--save /proc/nope: cannot write in"),
    (["swarm", "--atol", "-1"], "--atol: '-1': use a finite number >= 0"),
    (["train", "--arch", "dagnn", "--preset", "ci", "--out", "/proc/nope"],
     "--out /proc/nope: cannot write in"),
    (["experiment", "V", "--rows", "grnn", "--out", "/proc/nope"],
     "--out /proc/nope: cannot write in"),
    (["plot", "--controller", "local", "--seed", "1000", "--out", "/proc/nope/x.png"],
     "cannot write in"),
])
def test_user_errors_are_one_line_exit_2(argv, why):
    out = vgai(*argv, timeout=60)
    assert out.returncode == 2, out.stderr[-2000:]
    assert why in out.stderr and "Traceback" not in out.stderr, out.stderr[-2000:]


def test_damaged_checkpoints_are_config_errors(tmp_path):
    pytest.importorskip("torch")
    from vgai_agent.learned import load_checkpoint
    from vgai_train.checkpoint import untrained_checkpoint
    from vgai_world.core.config import ConfigError

    good = untrained_checkpoint("dagnn", tmp_path / "ck")
    weights = (good / "model.pt").read_bytes()
    for name, data in (("truncated", weights[: len(weights) // 2]), ("empty", b""),
                       ("random", np.random.default_rng(0).bytes(4096))):
        (good / "model.pt").write_bytes(data)
        with pytest.raises(ConfigError, match="not a readable weights file"):
            load_checkpoint(good)
        assert "weights_only=False" not in str(name)
    other = untrained_checkpoint("grnn", tmp_path / "ck2")
    (good / "model.pt").write_bytes((other / "model.pt").read_bytes())
    with pytest.raises(ConfigError, match="another architecture"):
        load_checkpoint(good)
    meta = json.loads((good / "config.json").read_text())
    (good / "config.json").write_text(json.dumps(dict(meta, train=dict(meta["train"], bogus=1))))
    with pytest.raises(ConfigError, match="unknown train keys"):
        load_checkpoint(good)
    (good / "config.json").write_text("{not json")
    with pytest.raises(ConfigError, match="not a valid vgai train config"):
        load_checkpoint(good)


def test_outputs_are_kept_not_overwritten(tmp_path):
    from vgai_world.runtime.paths import keep_old

    f = tmp_path / "summary.json"
    f.write_text("old")
    kept = keep_old(f)
    assert kept is not None and kept.read_text() == "old" and not f.exists()


# -------------------------------------------------------------------------------- recording
def test_flipped_byte_in_first_chunk_loses_only_that_chunk(tmp_path):
    from vgai_world.recording.reader import read_recording
    from vgai_world.recording.writer import RunWriter

    path = tmp_path / "run.mcap"
    with RunWriter(path, "r", 0.01, chunk_size=2048, compression="none") as w:
        for t in range(60):
            w.write(P.world_key("r", "state"),
                    P.encode_state(t, np.zeros((4, 2)), np.zeros((4, 2)), np.zeros((4, 2)),
                                   np.zeros(4, bool)), 0)
    from mcap.reader import SeekingReader

    with open(path, "rb") as f:
        first = sorted(SeekingReader(f).get_summary().chunk_indexes,
                       key=lambda c: c.chunk_start_offset)[0]
    data = bytearray(path.read_bytes())
    data[first.chunk_start_offset + first.chunk_length // 2] ^= 0xFF  # inside chunk 1's records
    path.write_bytes(bytes(data))
    rec, msgs = read_recording(path)
    steps = sorted(json.loads(m.data)["t"] for m in msgs if m.topic.endswith("world/state"))
    assert rec.lost and steps and steps[-1] == 59 and 0 not in steps, (rec.problem, steps[:5])
    assert len(steps) < 60


# ------------------------------------------------------------------------ defence in depth
class _Counting:
    def __init__(self) -> None:
        self.steps: list[int] = []

    def reset(self) -> None:
        self.steps.clear()

    def step(self, obs, inbox):
        self.steps.append(obs.t)
        return np.zeros(2), np.zeros(4)


def test_agent_rejects_future_and_duplicate_inputs_without_stepping():
    from vgai_agent.node import AgentHost
    from vgai_world.core.controller import AgentObs, Message

    ep = f"tcp/127.0.0.1:{free_port()}"
    router = open_session(Endpoints(mode="router", listen=[ep]))
    hostile = open_session(Endpoints(mode="client", connect=[ep]))
    policy = _Counting()
    host = AgentHost(router, "dd", {0: policy}, n=3, payload_nbytes=32)
    with host:
        threading.Thread(target=host.serve, kwargs={"world_timeout": 60}, daemon=True).start()
        obs = lambda t: P.encode_obs(AgentObs(t, 0, np.zeros(2), np.zeros(2)))  # noqa: E731
        put = hostile.put
        put(P.agent_key("dd", 0, "obs"), obs(50))  # far future: rejected
        put(P.agent_key("dd", 0, "inbox"), P.encode_inbox(50, 0, []))
        put(P.agent_key("dd", 0, "obs"), obs(1))  # next+1: held, must not run before step 0
        put(P.agent_key("dd", 0, "inbox"), P.encode_inbox(1, 0, []))
        bad = [Message(1, 0, np.zeros(2))]  # 2-element payload: not this controller's
        put(P.agent_key("dd", 0, "inbox"), P.encode_inbox(0, 0, bad))
        put(P.agent_key("dd", 0, "inbox"), P.encode_inbox(0, 0, [Message(0, -1, np.zeros(4))]))
        put(P.agent_key("dd", 0, "obs"), obs(0))
        put(P.agent_key("dd", 0, "inbox"), P.encode_inbox(0, 0, []))
        put(P.agent_key("dd", 0, "obs"), obs(0))  # duplicate of step 0
        t_end = time.monotonic() + 30
        while len(policy.steps) < 2 and time.monotonic() < t_end:
            time.sleep(0.05)  # poll the policy's record (the host runs it on its thread)
        host._halt("test over")
    hostile.close()
    router.close()
    assert policy.steps == [0, 1]
    c = host.counters
    assert c["rejected"] == 2 and c["malformed"] == 2 and c["duplicate"] + c["stale"] >= 1
