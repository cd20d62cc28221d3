"""Several hosts: the router, the world and two agent hosts each in its own Linux network
namespace (``vgai_world.runtime.netlab``), joined only through the Zenoh router, fly the same
trajectory as the in-process rollout."""

from __future__ import annotations

import errno
import os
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


def test_world_and_agent_hosts_in_separate_namespaces_match_the_rollout(tmp_path):
    n, steps, seed = 6, 25, 4
    run, out = "multihost", tmp_path / "world"
    cfg = ["--n", str(n), "--steps", str(steps), "--seed", str(seed)]
    with netlab.NetLab(["world", "hosta", "hostb"]) as lab:
        w, a, b = (lab.hosts[h] for h in ("world", "hosta", "hostb"))
        # the hosts cannot reach each other: only their own link to the router exists
        assert _connect_errno(lab, "hosta", w.address) == errno.ENETUNREACH
        assert _connect_errno(lab, "hosta", a.router_address) == errno.ECONNREFUSED  # its link
        router = lab.popen("router", _vgai("router", *sum((["--listen", e]
                                                           for e in lab.router_listen), [])),
                           cwd=ROOT)
        world = lab.popen("world", _vgai("world", "--run", run, "--connect", w.router_endpoint,
                                          "--controller", "local", "--out", str(out),
                                          "--wait-timeout", "120", *cfg),
                          cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                          text=True)
        hosts = [lab.popen(h.name, _vgai("agent", "--run", run, "--ids", ids, "--connect",
                                         h.router_endpoint, "--controller", "local", "--quiet",
                                         *cfg), cwd=ROOT)
                 for h, ids in ((a, "0:3"), (b, "3:6"))]
        _, err = world.communicate(timeout=240)
        assert world.returncode == 0, err[-3000:]
        for p in hosts:
            assert p.wait(timeout=60) == 0
        sent_a, recv_a = lab.link_bytes("hosta")
        assert router.poll() is None  # it served the whole run
    traj, wcfg = Trajectory.load(out / "trajectory.npz")
    assert wcfg == FlockConfig(n=n, steps=steps, seed=seed)
    ref = rollout(wcfg, make_controller("local", wcfg), seed=seed)
    np.testing.assert_allclose(traj.positions, ref.positions, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(traj.adj, ref.adj)
    # everything agent host A did went over its link: at least its agents' actions and outboxes
    assert sent_a > 3 * steps * 2 * 64 and recv_a > sent_a


_PUBLISH = """
import sys, time
from vgai_world.runtime.transport import Endpoints, open_session
ep = Endpoints(mode="client", connect=[sys.argv[1]], shared_memory=sys.argv[2] == "on")
with open_session(ep) as s:
    got = []
    s.declare_subscriber("bench/echo", lambda x: got.append(1))
    pub = s.declare_publisher("bench/big")
    t_end = time.time() + 20
    while not pub.matching_status.matching and time.time() < t_end:
        time.sleep(0.05)  # until the echo's subscriber is known here
    for k in range(40):
        pub.put(bytes([k % 256]) * 16384)
        time.sleep(0.02)
    t_end = time.time() + 20
    while len(got) < 40 and time.time() < t_end:
        time.sleep(0.05)
    print(len(got))
"""
_ECHO = """
import sys, time
from vgai_world.runtime.transport import Endpoints, open_session
ep = Endpoints(mode="client", connect=[sys.argv[1]], shared_memory=sys.argv[2] == "on")
with open_session(ep) as s:
    pub = s.declare_publisher("bench/echo")
    s.declare_subscriber("bench/big", lambda x: pub.put(b"ok" if len(x.payload.to_bytes())
                                                       == 16384 else b"bad"))
    time.sleep(120)  # stopped when the lab closes
"""


@pytest.mark.parametrize("shm", ["off", "on"])
def test_without_shared_memory_every_byte_crosses_the_link(tmp_path, shm):
    """Why ``--no-shared-memory`` (bench/perf/multihost.py's default): Zenoh (>= 1.2) moves
    payloads of >= 3 KB between sessions of one machine through /dev/shm, which the lab's
    namespaces share, so they would pass a host's link uncounted; off, 40 x 16 KB all cross it."""
    with netlab.NetLab(["world", "hosta"], prefix=f"vgaishm{shm}") as lab:
        flag = "--shared-memory" if shm == "on" else "--no-shared-memory"
        lab.popen("router", _vgai("router", *sum((["--listen", e] for e in lab.router_listen),
                                                 []), flag), cwd=ROOT)
        before = lab.link_bytes("hosta")[0]
        lab.popen("world", [sys.executable, "-c", _ECHO, lab.hosts["world"].router_endpoint,
                            shm], cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})
        pub = lab.run("hosta", [sys.executable, "-c", _PUBLISH,
                                lab.hosts["hosta"].router_endpoint, shm], cwd=ROOT,
                      capture_output=True, text=True, timeout=60,
                      env={**os.environ, "PYTHONPATH": str(ROOT)})
        assert pub.stdout.strip() == "40", pub.stderr[-2000:]  # every payload arrived whole
        sent = lab.link_bytes("hosta")[0] - before
    if shm == "off":
        assert sent > 40 * 16384
    else:
        assert sent < 40 * 16384 / 4  # the payloads went around the link


def _connect_errno(lab: netlab.NetLab, where: str, address: str, port: int = 7447) -> int:
    """errno of a TCP connect from inside host ``where`` (0: connected)."""
    r = lab.run(where, [sys.executable, "-c", "import socket; s = socket.socket(); "
                        f"s.settimeout(5); print(s.connect_ex(('{address}', {port})))"],
                capture_output=True, text=True, timeout=30)
    return int(r.stdout.strip())


def test_lab_refuses_bad_host_names():
    with pytest.raises(ValueError, match="distinct"):
        netlab.NetLab(["a", "a"])
    with pytest.raises(ValueError, match="router"):
        netlab.NetLab(["router"])


def test_lab_removes_its_namespaces(tmp_path):
    with netlab.NetLab(["x"], prefix=f"vgaiclean{np.random.randint(1e6)}") as lab:
        names = {lab.router_ns, lab.hosts["x"].netns}
        listed = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
        assert all(nm in listed for nm in names)
        # the host reaches the router's address on its link (refused: nothing listens yet)
        assert _connect_errno(lab, "x", lab.hosts["x"].router_address) == errno.ECONNREFUSED
    listed = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
    assert not any(nm in listed for nm in names)
