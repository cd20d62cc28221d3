"""Sweeps on Ray (vgai_train.cluster): the same numbers as the serial path bit for bit, in input
order whatever the completion order, and a task whose worker dies is retried, not lost."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from vgai_train.cluster import Cluster, cluster_from_args, run_tasks
from vgai_world.core.config import ConfigError

ROOT = Path(__file__).resolve().parents[2]
ray = pytest.importorskip("ray", reason="Ray is not installed (the [cluster] extra)")


def _vgai(*argv: str, timeout: float = 600) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "vgai", *argv], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout, env=env)


def test_eval_on_two_workers_is_the_serial_eval_bit_for_bit():
    argv = ["eval", "--controller", "centralized,local,vis-grnn-disk", "--n", "6", "--steps",
            "40", "--seeds", "3,0,2,1", "--json"]
    serial, parallel = _vgai(*argv), _vgai(*argv, "--workers", "2")
    assert serial.returncode == 0, serial.stderr[-2000:]
    assert parallel.returncode == 0, parallel.stderr[-2000:]
    a, b = json.loads(serial.stdout), json.loads(parallel.stdout)
    assert a == b  # every per-seed cost, in the order of --seeds
    assert [r["seed"] for r in a["controllers"]["vis-grnn-disk"]["per_seed"]] == [3, 0, 2, 1]


def _dies_once(job: tuple[str, int]) -> tuple[int, int]:
    """Item k: k squared; item 1's first attempt kills its worker process outright."""
    marker, k = Path(job[0]), job[1]
    if k == 1 and not marker.exists():
        marker.write_text("died once")
        os._exit(1)
    return k * k, os.getpid()


def test_a_task_whose_worker_dies_is_retried(tmp_path):
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])  # workers lack tests/
    marker = tmp_path / "died"
    out = run_tasks(_dies_once, [(str(marker), k) for k in range(6)], Cluster(workers=2),
                    "retry", progress=False)
    assert marker.exists()  # the worker did die
    assert [v for v, _ in out] == [k * k for k in range(6)]  # and nothing was lost, in order
    assert os.getpid() not in {pid for _, pid in out}  # they ran in workers


def test_serial_without_a_flag_and_clear_errors_for_bad_flags(monkeypatch):
    from argparse import Namespace

    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    assert not cluster_from_args(Namespace(workers=None, ray_address=None)).enabled
    assert run_tasks(abs, [-1, 2, -3], Cluster(), "serial", progress=False) == [1, 2, 3]
    monkeypatch.setenv("RAY_ADDRESS", "10.0.0.1:6379")
    assert cluster_from_args(Namespace(workers=None, ray_address=None)).address == \
        "10.0.0.1:6379"
    assert cluster_from_args(Namespace(workers=2, ray_address=None)) == Cluster(workers=2)
    with pytest.raises(ConfigError, match="give one of them"):
        cluster_from_args(Namespace(workers=2, ray_address="h:1"))
    with pytest.raises(ConfigError, match="at least 1"):
        cluster_from_args(Namespace(workers=0, ray_address=None))


def test_experiment_cells_train_as_tasks_and_give_the_serial_table(tmp_path):
    argv = ["experiment", "II", "--columns", "1,2", "--rows", "grnn", "--comm", "disk",
            "--budget", "4", "--seeds", "1000:1002"]
    serial = _vgai(*argv, "--out", str(tmp_path / "s"))
    assert serial.returncode == 0, serial.stderr[-2000:]
    parallel = _vgai(*argv, "--out", str(tmp_path / "p"), "--workers", "2")
    assert parallel.returncode == 0, parallel.stderr[-2000:]
    a = json.loads((tmp_path / "s" / "paper" / "table-II.json").read_text())
    b = json.loads((tmp_path / "p" / "paper" / "table-II.json").read_text())

    def scores(doc: dict) -> dict:
        return {(c["comm"], c["value"], c["row"]): c["ours"] for c in doc["cells"]}

    assert scores(a) == scores(b) and len([v for v in scores(a).values() if v]) == 2
    assert "train 2 cells" in parallel.stderr  # one wave of two tasks
    again = _vgai(*argv, "--out", str(tmp_path / "p"), "--workers", "2")  # resumed: all done
    assert again.returncode == 0 and "train " not in again.stderr.replace("trained", "")
