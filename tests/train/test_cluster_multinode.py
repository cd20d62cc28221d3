"""A two-node Ray cluster across network namespaces: `ray start --head` in one namespace of a
`runtime.netlab` lab, `ray start --address` in another (they reach each other only over their
veth link); tasks land on both nodes, and `vgai eval --ray-address` there gives the serial
numbers. Skipped where network namespaces are unavailable (no root, no iproute2), with the
reason."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from vgai_world.runtime import netlab

ROOT = Path(__file__).resolve().parents[2]
WHY = netlab.unavailable()
pytestmark = [pytest.mark.skipif(WHY is not None, reason=f"no network namespaces: {WHY}")]
ray = pytest.importorskip("ray", reason="Ray is not installed (the [cluster] extra)")
RAY = str(Path(sys.executable).with_name("ray"))
EVAL = ["eval", "--controller", "centralized,local,dagnn-disk", "--n", "8", "--steps", "30",
        "--seeds", "0:4", "--json"]

WAIT_PORT = """
import socket, sys, time
host, port, t_end = sys.argv[1], int(sys.argv[2]), time.monotonic() + 60
while True:
    try:
        socket.create_connection((host, port), timeout=1).close()
        break
    except OSError:
        if time.monotonic() > t_end:
            sys.exit(f"{host}:{port} did not listen within 60 s")
        time.sleep(0.1)  # poll a port with a deadline
"""

NODES = """
import sys, time
import ray
from vgai_train.cluster import Cluster, run_tasks
ray.init(address=sys.argv[1])
t_end = time.monotonic() + 60
while len([n for n in ray.nodes() if n["Alive"]]) < 2:
    if time.monotonic() > t_end:
        sys.exit("the second node did not join within 60 s")
    time.sleep(0.2)  # poll the cluster's membership with a deadline
ray.shutdown()

def where(i):
    import time
    import ray
    time.sleep(0.3)  # long enough that one node cannot take every task first
    return ray.util.get_node_ip_address()

print(sorted(set(run_tasks(where, list(range(8)), Cluster(address=sys.argv[1]), "where",
                           progress=False))))
"""


def test_two_node_ray_cluster_runs_tasks_on_both_and_eval_matches_serial(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT), RAY_USAGE_STATS_ENABLED="0")
    serial = subprocess.run([sys.executable, "-m", "vgai", *EVAL], cwd=ROOT, env=env,
                            capture_output=True, text=True, timeout=600)
    assert serial.returncode == 0, serial.stderr[-2000:]
    with netlab.NetLab(["node1"], prefix=f"vgairay{os.getpid() % 100000}") as lab:
        h = lab.hosts["node1"]
        head = f"{h.router_address}:6379"
        logs = [open(tmp_path / f"ray{k}.log", "wb") for k in (0, 1)]
        try:
            lab.popen("router", [RAY, "start", "--head", "--block", "--port=6379",
                                 f"--node-ip-address={h.router_address}", "--num-cpus=1",
                                 "--include-dashboard=false", "--disable-usage-stats"],
                      stdout=logs[0], stderr=subprocess.STDOUT, env=env)
            wait = lab.run("node1", [sys.executable, "-c", WAIT_PORT, h.router_address, "6379"],
                           capture_output=True, text=True, env=env, timeout=120)
            assert wait.returncode == 0, wait.stderr
            lab.popen("node1", [RAY, "start", "--block", f"--address={head}",
                                f"--node-ip-address={h.address}", "--num-cpus=1",
                                "--disable-usage-stats"],
                      stdout=logs[1], stderr=subprocess.STDOUT, env=env)
            nodes = lab.run("router", [sys.executable, "-c", NODES, head], cwd=ROOT,
                            capture_output=True, text=True, env=env, timeout=300)
            assert nodes.returncode == 0, nodes.stderr[-2000:]
            assert json.loads(nodes.stdout.strip().splitlines()[-1].replace("'", '"')) == \
                sorted([h.router_address, h.address])
            on_cluster = lab.run("router", [sys.executable, "-m", "vgai", *EVAL,
                                            "--ray-address", head], cwd=ROOT,
                                 capture_output=True, text=True, env=env, timeout=600)
        finally:
            for f in logs:
                f.close()
    assert on_cluster.returncode == 0, on_cluster.stderr[-2000:]
    assert json.loads(on_cluster.stdout) == json.loads(serial.stdout)
