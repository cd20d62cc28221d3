"""Two-node torchrun across network namespaces: two `torchrun` launchers, each in its own
network namespace of a `runtime.netlab` lab (they reach each other only over their veth link),
meet through a c10d rendezvous and train one model with gloo, following one process's loss
curve. Skipped where network namespaces are unavailable (no root, no iproute2), with the
reason."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import pytest

from vgai_world.runtime import netlab

ROOT = Path(__file__).resolve().parents[2]
SMALL = ["--arch", "grnn", "--preset", "ci", "--updates", "30", "--log-every", "10", "--no-eval"]
WHY = netlab.unavailable()
pytestmark = pytest.mark.skipif(WHY is not None, reason=f"no network namespaces: {WHY}")


def _losses(out: Path) -> list[float]:
    with open(out / "curve.csv") as f:
        return [float(r["loss"]) for r in csv.DictReader(f)]


def test_two_nodes_train_one_model_over_a_rendezvous(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    one = tmp_path / "one"
    r = subprocess.run([sys.executable, "-m", "vgai", "train", *SMALL, "--out", str(one)],
                       cwd=ROOT, capture_output=True, text=True, timeout=600, env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    two = tmp_path / "two"  # the nodes share this machine's disk, as a cluster shares a volume
    with netlab.NetLab(["node1"], prefix=f"vgaiddp{os.getpid() % 100000}") as lab:
        h = lab.hosts["node1"]
        head, port = h.router_address, 29500  # node 0 lives in the lab's router namespace

        def launcher(addr: str, is_host: int) -> list[str]:
            return [sys.executable, "-m", "torch.distributed.run", "--nnodes", "2",
                    "--nproc-per-node", "1", "--rdzv-backend", "c10d", "--rdzv-endpoint",
                    f"{head}:{port}", "--rdzv-id", "vgai-two-nodes", "--rdzv-conf",
                    f"is_host={is_host}", "--local-addr", addr, "-m", "vgai", "train", *SMALL,
                    "--out", str(two)]

        logs = [open(tmp_path / f"node{k}.log", "wb") for k in (0, 1)]
        try:
            node0 = lab.popen("router", launcher(head, 1), cwd=ROOT, stdout=logs[0],
                              stderr=subprocess.STDOUT,
                              env={**env, "GLOO_SOCKET_IFNAME": "veth1r"})
            node1 = lab.popen("node1", launcher(h.address, 0), cwd=ROOT, stdout=logs[1],
                              stderr=subprocess.STDOUT,
                              env={**env, "GLOO_SOCKET_IFNAME": h.veth})
            rc = [node0.wait(timeout=900), node1.wait(timeout=300)]
        finally:
            for f in logs:
                f.close()
        assert rc == [0, 0], [(tmp_path / f"node{k}.log").read_text()[-1500:] for k in (0, 1)]
    assert _losses(two) == pytest.approx(_losses(one), rel=1e-5)
