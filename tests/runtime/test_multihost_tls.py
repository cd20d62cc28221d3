"""Issue 32: a multi-host run over TLS (``vgai secure init --tls``) in the network-namespace lab
(``vgai_world.runtime.netlab``): the router, the world and two agent hosts each in its own
namespace, a wiretap on every link of the router's. With usrpwd over tcp/ (today's multi-host
setup) the run's key expressions and user names cross the wire in the clear; over tls/ none of
them does, and the run still flies the in-process trajectory."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vgai_agent.registry import make_controller
from vgai_world.core.config import FlockConfig
from vgai_world.core.rollout import Trajectory, rollout
from vgai_world.runtime import netlab

ROOT = Path(__file__).resolve().parents[2]
WHY = netlab.unavailable()
pytestmark = pytest.mark.skipif(WHY is not None, reason=f"no network namespaces here: {WHY}")


def _vgai(*argv: str) -> list[str]:
    return [sys.executable, "-m", "vgai", *argv]


@pytest.mark.parametrize("wire", ["tcp", "tls"])
def test_a_multihost_run_over_tls_is_encrypted_on_the_wire(tmp_path, wire):
    n, steps, seed = 6, 20, 3
    run = f"wiretap{wire}"  # the plaintext to look for: in every key expression of the run
    out, secrets = tmp_path / "world", tmp_path / "secrets"
    cfg = ["--n", str(n), "--steps", str(steps), "--seed", str(seed)]
    # --no-shared-memory: the namespaces share /dev/shm, so payloads would bypass the links
    shm = "--no-shared-memory"
    with netlab.NetLab(["world", "hosta", "hostb"], prefix=f"vgaiwire{wire}") as lab:
        w, a, b = (lab.hosts[h] for h in ("world", "hosta", "hostb"))
        names = [f"--router-host={h.router_address}" for h in lab.hosts.values()]
        init = subprocess.run(_vgai("secure", "init", "--run", run, "--host", "0:3", "--host",
                                    "3:6", "--out", str(secrets),
                                    *(["--tls", *names] if wire == "tls" else [])),
                              cwd=ROOT, capture_output=True, text=True, timeout=60)
        assert init.returncode == 0, init.stderr
        tap = lab.capture("router", tmp_path / "wire.cap")
        ready = tmp_path / "router.ready"
        router = lab.popen("router", _vgai(
            "router", "--acl", str(secrets / "router" / "zenoh.json5"), "--ready-file",
            str(ready), shm, *sum((["--listen", f"{wire}/{h.router_address}:7447"]
                                   for h in lab.hosts.values()), [])), cwd=ROOT)
        _wait(ready, router)

        def ep(h: netlab.LabHost) -> str:
            return f"{wire}/{h.router_address}:{netlab.ROUTER_PORT}"
        world = lab.popen("world", _vgai(
            "world", "--run", run, "--connect", ep(w), "--credentials",
            str(secrets / "world" / "credentials"), "--controller", "local", "--out", str(out),
            "--wait-timeout", "120", shm, *cfg),
            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        hosts = [lab.popen(h.name, _vgai(
            "agent", "--run", run, "--ids", ids, "--connect", ep(h), "--credentials",
            str(secrets / user / "credentials"), "--controller", "local", "--quiet",
            "--connect-timeout", "60", shm, *cfg), cwd=ROOT)
            for h, ids, user in ((a, "0:3", "agents-0-3"), (b, "3:6", "agents-3-6"))]
        _, err = world.communicate(timeout=240)
        assert world.returncode == 0, err[-3000:]
        for p in hosts:
            assert p.wait(timeout=60) == 0
        assert router.poll() is None  # it served the whole run
        tap.terminate()
        tap.wait(timeout=30)
    frames = netlab.read_capture(tmp_path / "wire.cap")
    wire_bytes = b"".join(frames)
    # the tap saw the run: every action and outbox of 20 steps crossed it
    assert len(frames) > steps * 2 and len(wire_bytes) > steps * n * 2 * 64, len(wire_bytes)
    plain = [run.encode(), b"vgai/@v1", b"agents-0-3", b"world/config"]
    seen = {p.decode(): p in wire_bytes for p in plain}
    if wire == "tcp":
        # usrpwd authenticates but does not encrypt: keys and user names in the clear
        assert all(seen.values()), seen
    else:
        # nothing of the run in the clear, not even the certificates' names (TLS 1.3 encrypts
        # them); what crossed was TLS: handshake and application-data records
        assert not any(seen.values()), seen
        assert b"\x16\x03" in wire_bytes and b"\x17\x03\x03" in wire_bytes
    traj, wcfg = Trajectory.load(out / "trajectory.npz")
    assert wcfg == FlockConfig(n=n, steps=steps, seed=seed)
    ref = rollout(wcfg, make_controller("local", wcfg), seed=seed)
    np.testing.assert_allclose(traj.positions, ref.positions, rtol=0, atol=1e-12)


def _wait(path: Path, proc: subprocess.Popen, timeout: float = 60.0) -> None:
    import time

    t_end = time.monotonic() + timeout
    while not path.exists():
        assert proc.poll() is None, f"the router exited {proc.returncode}"
        assert time.monotonic() < t_end, "the router did not listen in time"
        time.sleep(0.05)  # until it listens
