"""Several hosts: the router, the world and two agent hosts each in its own Linux network
namespace (``vgai_world.runtime.netlab``), joined only through the Zenoh router, fly the same
trajectory as the in-process rollout."""

from __future__ import annotations

import errno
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
